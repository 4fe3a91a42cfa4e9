"""``usv-guidance install-service``: the systemd unit a crew installs on a companion computer
(issue 20 item 5): it runs ``usv-guidance run``, restarts it unless the config is bad, and
points config and logs at the platform's places through variables ``run`` itself reads."""

from __future__ import annotations

import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

from usv_guidance.cli import build_parser, main
from usv_guidance.cli.install_service import UNIT_NAME, default_paths


def unit(path: Path) -> dict[str, list[str]]:
    """key -> values (systemd allows repeated keys: Environment=, ExecStartPre=)."""
    out: dict[str, list[str]] = {}
    for line in path.read_text().splitlines():
        if "=" in line and not line.startswith(("#", "[")):
            k, v = line.split("=", 1)
            out.setdefault(k, []).append(v)
    return out


def test_the_unit_runs_the_service_and_restarts_it_unless_its_config_is_bad(tmp_path, capsys):
    logs, cfg = tmp_path / "logs", tmp_path / "etc" / "config.yaml"
    assert main(["install-service", "--connect", "/dev/ttyAMA0,921600", "--unit-dir",
                 str(tmp_path), "--config", str(cfg), "--log-dir", str(logs)]) == 0
    out = capsys.readouterr().out
    assert "systemctl daemon-reload" in out and f"enable --now {UNIT_NAME}" in out
    u = unit(tmp_path / UNIT_NAME)
    argv = shlex.split(u["ExecStart"][0])
    assert Path(argv[0]).name == "usv-guidance" and Path(argv[0]).exists()
    args = build_parser().parse_args(argv[1:])  # a command line the real parser takes
    assert args.command == "run" and args.connect == "/dev/ttyAMA0,921600"
    assert u["Restart"] == ["always"] and u["RestartPreventExitStatus"] == ["2"]
    assert u["KillSignal"] == ["SIGTERM"]
    env = dict(v.split("=", 1) for v in u["Environment"])
    assert env["USV_GUIDANCE_CONFIG"] == str(cfg) and env["USV_GUIDANCE_LOG_DIR"] == str(logs)
    assert any("-mtime" in v and str(logs) in v for v in u["ExecStartPre"])  # old runs pruned


def test_run_takes_config_and_log_dir_from_the_units_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("USV_GUIDANCE_CONFIG", str(tmp_path / "c.yaml"))
    monkeypatch.setenv("USV_GUIDANCE_LOG_DIR", str(tmp_path / "logs"))
    args = build_parser().parse_args(["run", "--connect", "udpin:0.0.0.0:14551"])
    assert args.config == tmp_path / "c.yaml" and args.log_dir == tmp_path / "logs"
    monkeypatch.delenv("USV_GUIDANCE_CONFIG")
    monkeypatch.delenv("USV_GUIDANCE_LOG_DIR")
    args = build_parser().parse_args(["run", "--connect", "udpin:0.0.0.0:14551"])
    assert args.config is None and args.log_dir == Path("logs")


def test_a_user_unit_follows_the_xdg_directories(tmp_path):
    env = {"HOME": str(tmp_path), "XDG_STATE_HOME": str(tmp_path / "state")}
    p = default_paths(True, env)
    assert p["unit_dir"] == tmp_path / ".config" / "systemd" / "user"
    assert p["config"] == tmp_path / ".config" / "usv-guidance" / "config.yaml"
    assert p["log_dir"] == tmp_path / "state" / "usv-guidance"
    assert default_paths(False)["log_dir"] == Path("/var/log/usv-guidance")


@pytest.mark.parametrize(("argv", "flag"), [
    (["--connect", "serial:/dev/x"], "--connect"),
    (["--connect", "tcp:127.0.0.1:5760", "--keep-days", "0"], "--keep-days"),
])
def test_bad_input_is_one_line_and_exit_2(argv, flag, tmp_path, capsys):
    assert main(["install-service", *argv, "--unit-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0]
    assert not (tmp_path / UNIT_NAME).exists()


def test_systemd_accepts_the_unit(tmp_path):
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed here: the unit is checked by key only")
    assert main(["install-service", "--connect", "udpin:0.0.0.0:14551", "--unit-dir",
                 str(tmp_path), "--log-dir", str(tmp_path / "logs")]) == 0
    r = subprocess.run([analyze, "verify", "--man=no", str(tmp_path / UNIT_NAME)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
