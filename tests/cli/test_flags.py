"""The library names its parameters in a ConfigError; each command names its own flags."""

from __future__ import annotations

from pathlib import Path

import pytest

from usv_guidance.api.companion import session
from usv_guidance.cli import main
from usv_guidance.errors import ConfigError
from usv_guidance.sim.config import SimConfig
from usv_guidance.sim.server import MockSitl

GOOD = str(Path(__file__).resolve().parents[1] / "data" / "good_scenario.yaml")
LOOP = "udpin:127.0.0.1:0"


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"speedup": -1.0}, "speedup"),
    ({"instance": 201}, "instance"),
    ({"endpoints": []}, "endpoints"),
    ({"endpoints": [LOOP, "bogus:1:2"]}, "endpoints[1]"),
    ({"endpoints": ["flight.tlog"]}, "endpoints[0]"),
    ({"signing_key": b"short"}, "signing_key"),
    ({"truth_path": "truth.txt"}, "truth_path"),
])
def test_mock_sitl_names_its_parameter(kwargs, key, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as info:
        MockSitl(None, SimConfig(), **{"endpoints": [LOOP], **kwargs})
    assert (info.value.source, info.value.key) == ("<sim>", key)
    assert "--" not in str(info.value)


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"connect": "bogus:1:2"}, "connect"),
    ({"connect": "flight.tlog", "backend": "mavsdk"}, "connect"),
    ({"planner": "nope"}, "planner"),
    ({"backend": "nope"}, "backend"),
])
def test_session_names_its_parameter(kwargs, key) -> None:
    with pytest.raises(ConfigError) as info:
        session(**kwargs)
    assert (info.value.source, info.value.key) == ("<api>", key)


def test_session_log_dir_that_is_a_file(tmp_path) -> None:
    afile = tmp_path / "logs"
    afile.write_text("")
    with pytest.raises(ConfigError) as info:
        session(log_dir=afile)
    assert (info.value.source, info.value.key) == ("<api>", "log_dir")
    assert str(afile) in info.value.reason


@pytest.mark.parametrize(("extra", "flag"), [
    (["--speedup", "-1"], "--speedup"),
    (["--instance", "201"], "--instance"),
    (["--truth", "truth.txt"], "--truth"),
    (["--loss", "2"], "--loss"),
    (["--outage", "5"], "--outage"),
    (["--reboot-at", "-1"], "--reboot-at"),
    (["--master", "bogus:1:2"], "--master"),
    (["--master", LOOP, "--out", "udpout:127.0.0.1:1", "--out", "flight.tlog"], "--out"),
])
def test_sim_command_names_the_flag(extra, flag, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["sim", GOOD, "--duration", "1", *extra]
    if "--master" not in extra:
        argv += ["--master", LOOP]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("usv-guidance sim: error: <cli>: ") and "\n" not in err
    assert f"<cli>: {flag}: " in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("extra", "flag"), [
    (["--connect", "bogus:1:2"], "--connect"),
    (["--connect", "flight.tlog", "--backend", "mavsdk"], "--connect"),
    (["--connect", LOOP, "--log-dir", "afile"], "--log-dir"),
])
def test_run_command_names_the_flag(extra, flag, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    Path("afile").write_text("")
    assert main(["run", "--mission", GOOD, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("usv-guidance run: error: <cli>: ") and "\n" not in err
    assert f"<cli>: {flag}: " in err
    assert [p.name for p in tmp_path.iterdir()] == ["afile"]


def test_backend_names_stay_and_help_says_what_pymavlink_is(capsys) -> None:
    from usv_guidance.api.companion import BACKENDS
    from usv_guidance.guidance.backends import backend_class
    from usv_guidance.guidance.backends.codec import CodecBackend

    assert BACKENDS == ("pymavlink", "mavsdk")  # the user-facing names
    assert backend_class("pymavlink") is CodecBackend and CodecBackend.name == "pymavlink"
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "this package's own codec over pymavlink's dialect and parser" in text


def test_verbose_is_taken_anywhere_on_the_command_line(tmp_path) -> None:
    from usv_guidance.cli import _verbosity, main

    assert _verbosity(["run", "--connect", "x", "-v"]) == (["run", "--connect", "x"], 1)
    assert _verbosity(["-v", "plan", "s.yaml", "-vv", "--verbose"]) == (["plan", "s.yaml"], 4)
    assert _verbosity(["plan", "--", "-v"]) == (["plan", "--", "-v"], 0)  # after --: an operand
    scenario = Path(__file__).resolve().parents[2] / "configs" / "scenarios" / "collinear.yaml"
    # after the command it was an argparse error (exit 2: unrecognized arguments)
    assert main(["plan", str(scenario), "-v", "--json", str(tmp_path / "out.json")]) == 0
