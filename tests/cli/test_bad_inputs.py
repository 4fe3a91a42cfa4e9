"""Bad input: every malformed file in tests/bad_inputs/ is refused cleanly by every command.

"Cleanly" means: exit status 2, exactly one line on stderr naming the file and the offending key,
no traceback, nothing on stdout, and no file written (neither the output paths given on the
command line nor anything in the working directory or HOME). Commands that take a connection
string get a loopback URL to nowhere: bad input must fail before any connection attempt, so a
command that tries to connect runs into the timeout and fails the test.

The CLI cases run as subprocesses (a traceback or a hang can only be seen from outside), a few at
a time in a thread pool, once per module; each parametrised test then checks its own result.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from usv_guidance.cli import build_parser
from usv_guidance.config import load_config
from usv_guidance.errors import ConfigError
from usv_guidance.mavlink.endpoint import free_udp_port
from usv_guidance.scenario import load_scenario
from usv_guidance.schema import load_yaml

CORPUS = Path(__file__).resolve().parents[1] / "data" / "bad_inputs"
GOOD = Path(__file__).resolve().parents[1] / "data" / "good_scenario.yaml"

# file -> the key the error must name ("" when the whole file is bad: it must name the file).
# Prefix s_ = scenario, m_ = mission (the scenario format with goals), c_ = config.
EXPECT: dict[str, str] = {
    "s_missing_start.yaml": "start",
    "s_missing_goal.yaml": "goal",
    "s_start_wrong_type.yaml": "start",
    "s_goal_nan.yaml": "goal[0]",
    "s_goal_inf.yaml": "goal[1]",
    "s_radius_negative.yaml": "obstacles[0].radius",
    "s_radius_string.yaml": "obstacles[0].radius",
    "s_radius_nan.yaml": "obstacles[0].radius",
    "s_polygon_two_points.yaml": "obstacles[0].polygon",
    "s_polygon_self_intersecting.yaml": "obstacles[1].polygon",
    "s_start_inside_circle.yaml": "start",
    "s_goal_inside_polygon.yaml": "goal",
    "s_unknown_top_key.yaml": "obstacle",
    "s_unknown_obstacle_key.yaml": "obstacles[1].height",
    "s_unknown_planner_override.yaml": "planner.no_such_planner_key",
    "s_planner_override_not_mapping.yaml": "planner",
    "s_planner_override_wrong_type.yaml": "planner.pso.particles",
    "s_planner_override_out_of_range.yaml": "planner.pso.particles",
    "s_planner_override_nan.yaml": "planner.apf.k_att",
    "s_planner_override_unknown_nested.yaml": "planner.pso.partcles",
    "s_yaml_unclosed_bracket.yaml": "",
    "s_yaml_bad_indent.yaml": "",
    "s_yaml_alias_bomb.yaml": "obstacles[0].radius",
    "s_binary.yaml": "",
    "s_empty.yaml": "",
    "s_comments_only.yaml": "",
    "s_top_level_list.yaml": "",
    "s_obstacles_mapping.yaml": "obstacles",
    "s_obstacle_is_list.yaml": "obstacles[0]",
    "s_start_3d.yaml": "start",
    "s_polygon_vertex_3d.yaml": "obstacles[0].polygon[1]",
    "s_absurd_goal.yaml": "goal",
    "s_absurd_origin.yaml": "origin.lat",
    "s_origin_unknown_key.yaml": "origin.height",
    "s_goal_and_goals.yaml": "goals",
    "s_duplicate_key.yaml": "",
    "s_non_utf8.yaml": "",
    "s_directory.yaml": "",
    "s_python_tag.yaml": "",
    "s_bool_coordinate.yaml": "start[0]",
    "s_name_not_string.yaml": "name",
    "s_vessel_missing_speed.yaml": "vessels[0].speed_m_s",
    "s_vessel_unknown_key.yaml": "vessels[1].heading",
    "s_vessel_latlon_without_origin.yaml": "vessels[0].start",
    "s_vessels_mapping.yaml": "vessels",
    "s_vessel_speed_in_knots.yaml": "vessels[0].speed_m_s",
    "s_vessel_duplicate_name.yaml": "vessels[1].name",
    "s_chart_not_json.yaml": "charts[0]",
    "s_chart_line_feature.yaml": "charts[0]",
    "s_chart_bowtie.yaml": "charts[0]",
    "s_chart_lat_out_of_range.yaml": "charts[0]",
    "s_chart_no_origin.yaml": "charts",
    "s_goal_latlon_no_origin.yaml": "goal",
    "m_goals_empty.yaml": "goals",
    "m_goals_point_3d.yaml": "goals[1]",
    "m_goals_mapping.yaml": "goals",
    "m_goal_inside_obstacle.yaml": "goals[1]",
    "c_unknown_section.yaml": "planer",
    "c_unknown_planner_key.yaml": "planner.no_such_planner_key",
    "c_unknown_service_key.yaml": "service.no_such_service_key",
    "c_unknown_sim_key.yaml": "sim.no_such_sim_key",
    "c_section_list.yaml": "planner",
    "c_top_level_list.yaml": "",
    "c_wrong_type.yaml": "planner.step_m",
    "c_nan.yaml": "planner.apf.rho0_m",
    "c_inf.yaml": "planner.goal_tolerance_m",
    "c_out_of_range.yaml": "planner.trap.severe_enclosure",
    "c_bool_for_int.yaml": "planner.pso.iterations",
    "c_service_sysid_out_of_range.yaml": "service.autopilot_sysid",
    "c_service_bad_choice.yaml": "service.setpoint_frame",
    "c_service_cruise_over_max.yaml": "service",
    "c_service_geofence_3d.yaml": "service.geofence_polygon_ned[0]",
    "c_service_geofence_two_points.yaml": "service",
    "c_colregs_unknown_key.yaml": "colregs.min_cpa",
    "c_colregs_min_cpa_zero.yaml": "colregs.min_cpa_m",
    "c_yaml_syntax.yaml": "",
    "c_empty.yaml": "",
    "c_binary.yaml": "",
}

# Words the one-line reason must contain, where the key alone does not say what is wrong.
REASON: dict[str, str] = {
    "s_duplicate_key.yaml": "duplicate key 'goal'",
    "s_python_tag.yaml": "python/object",
    "s_binary.yaml": "binary",
    "s_non_utf8.yaml": "UTF-8",
    "s_directory.yaml": "directory",
    "s_empty.yaml": "empty",
    "s_comments_only.yaml": "empty",
    "s_polygon_self_intersecting.yaml": "self-intersecting",
    "s_yaml_unclosed_bracket.yaml": "line 2",
    "s_yaml_bad_indent.yaml": "line 5",
    "s_chart_not_json.yaml": "not_json.geojson: not a JSON file",
    "s_chart_line_feature.yaml": "features[1].geometry.coordinates: an open coastline way needs "
                                 "the bounds",
    "s_chart_bowtie.yaml": "features[0].geometry.coordinates: invalid polygon: self-intersection",
    "s_chart_lat_out_of_range.yaml": "out of range",
    "s_chart_no_origin.yaml": "needs origin",
    "s_goal_latlon_no_origin.yaml": "needs origin",
    "c_service_cruise_over_max.yaml": "cruise_speed_m_s",
    "c_service_geofence_two_points.yaml": "geofence_polygon_ned",
    "s_vessel_latlon_without_origin.yaml": "origin",
    "s_vessel_speed_in_knots.yaml": "speed <= 100",
    "s_vessel_duplicate_name.yaml": "duplicate vessel name",
}

FILE_OUTPUT_OPTIONS = ("--json", "--events", "--truth", "--plot", "--tlog", "--csv", "--log")
CLI_TIMEOUT_S = 30.0
COMMANDS = ("plan", "sim", "replay", "run", "mission start")


def _kind(name: str) -> str:
    return "config" if name.startswith("c_") else "scenario"


def test_corpus_matches_table() -> None:
    on_disk = {p.name for p in CORPUS.iterdir()}
    assert on_disk == set(EXPECT), "every corpus file needs an expectation, and vice versa"
    assert len(EXPECT) >= 25


# ------------------------------------------------------------------------------ the loaders
def _load(path: Path) -> object:
    if _kind(path.name) == "config":
        return load_config(path)
    return load_scenario(path)


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_loader_rejects(name: str) -> None:
    path = CORPUS / name
    with pytest.raises(ConfigError) as info:
        _load(path)
    err = info.value
    assert err.source == str(path)
    assert err.key == EXPECT[name]
    assert "\n" not in str(err) and len(str(err)) < 1000
    assert REASON.get(name, "") in err.reason


def test_good_inputs_still_load(tmp_path: Path) -> None:
    """The strict loader must not reject what good files legitimately use."""
    packaged = Path(__file__).resolve().parents[2] / "usv_guidance" / "data" / "scenarios"
    for path in [GOOD, *sorted(packaged.glob("*.yaml"))]:
        load_scenario(path)
    # merge keys and anchors are plain YAML features: allowed, and a merged key is no duplicate
    anchors = tmp_path / "anchors.yaml"
    anchors.write_text("base: &b {a: 1, b: 2}\nother:\n  <<: *b\n  b: 3\n")
    assert load_yaml(anchors) == {"base": {"a": 1, "b": 2}, "other": {"a": 1, "b": 3}}


# ------------------------------------------------------------------------------ the commands
@dataclass(frozen=True)
class _Case:
    command: str
    name: str
    via: str = "fork"  # "fork": the fork runner; "exec": a fresh interpreter


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _command_parser(command: str) -> argparse.ArgumentParser | None:
    parser: argparse.ArgumentParser | None = build_parser()
    for word in command.split():
        parser = _subparsers(parser).get(word) if parser is not None else None
    return parser


def _argv(command: str, parser: argparse.ArgumentParser, path: Path, out_dir: Path) -> list[str]:
    """The command line that feeds ``path`` to ``command``, with every file output redirected."""
    options = {s: a for a in parser._actions for s in a.option_strings}
    positionals = [
        a
        for a in parser._actions
        if not a.option_strings and not isinstance(a, argparse._SubParsersAction)
    ]
    argv = command.split()
    config = _kind(path.name) == "config"
    if config:
        argv += ["--config", str(path)]
    if not config and command == "run" and "--mission" in options:
        argv += ["--mission", str(path)]
    elif positionals:  # the scenario or mission file; a bad config comes with a good one
        argv.append(str(GOOD if config else path))
        positionals = positionals[1:]
    assert not positionals, f"{command}: unexpected positionals {[a.dest for a in positionals]}"
    for opt in FILE_OUTPUT_OPTIONS:
        if opt in options:
            argv += [opt, str(out_dir / f"out{opt.replace('-', '_')}")]
    if "--connect" in options:
        argv += ["--connect", f"udpin:127.0.0.1:{free_udp_port()}"]
    if command == "sim":  # loopback only, should a file ever be accepted by mistake
        if "--master" in options:
            argv += ["--master", f"udpin:127.0.0.1:{free_udp_port()}"]
        if "--out" in options:
            argv += ["--out", f"udpout:127.0.0.1:{free_udp_port()}"]
    return argv


# The cases also run as genuine ``python -m usv_guidance.cli`` processes (the rest go through
# the fork runner, which is the same code path at a fraction of the start-up cost).
EXEC_SUBSET = (
    "s_empty.yaml",
    "s_yaml_alias_bomb.yaml",
    "s_unknown_planner_override.yaml",
    "s_directory.yaml",
    "c_nan.yaml",
)
FORKRUN = Path(__file__).resolve().parent / "_forkrun.py"


def _cases() -> list[_Case]:
    cases = [_Case(c, n) for c in COMMANDS for n in sorted(EXPECT)]
    return cases + [_Case(c, n, "exec") for c in COMMANDS for n in EXEC_SUBSET]


@dataclass
class _Result:
    argv: list[str]
    returncode: int | None = None
    stdout: str = ""
    stderr: str = ""
    leftovers: list[str] = field(default_factory=list)


@dataclass
class _Prepared:
    case: _Case
    argv: list[str]
    work: Path
    env: dict[str, str]


def _prepare(case: _Case, root: Path) -> _Prepared | str:
    """The case's command line and its own empty directory; a str is a reason to skip."""
    parser = _command_parser(case.command)
    if parser is None:
        return f"command {case.command!r} is not registered in the CLI yet"
    options = {s for a in parser._actions for s in a.option_strings}
    if _kind(case.name) == "config" and "--config" not in options:
        return f"{case.command} takes no --config"
    work = root / f"{case.via}-{case.command.replace(' ', '_')}-{case.name}"
    (work / "home").mkdir(parents=True)
    # scenario files are also given as missions; a corpus file must be rejected either way
    argv = _argv(case.command, parser, CORPUS / case.name, work / "outputs")
    # HOME is watched too (a default log directory would be there); matplotlib's font cache
    # is not output, so it goes elsewhere
    env = {
        "HOME": str(work / "home"),
        "MPLCONFIGDIR": str(root / "mplconfig"),
        "PYTHONDONTWRITEBYTECODE": "1",
    }
    return _Prepared(case, argv, work, env)


def _exec(p: _Prepared) -> _Result:
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "usv_guidance.cli", *p.argv],
            cwd=p.work,
            env={**os.environ, **p.env},
            capture_output=True,
            text=True,
            timeout=CLI_TIMEOUT_S,
            stdin=subprocess.DEVNULL,
        )
        return _Result(p.argv, proc.returncode, proc.stdout, proc.stderr)
    except subprocess.TimeoutExpired as exc:
        return _Result(p.argv, None, str(exc.stdout or ""), str(exc.stderr or ""))


def _forkrun(batch: list[_Prepared]) -> list[_Result]:
    if not batch:
        return []
    cases = [
        {"argv": p.argv, "cwd": str(p.work), "env": p.env, "timeout_s": CLI_TIMEOUT_S / 3}
        for p in batch
    ]
    proc = subprocess.run(
        [sys.executable, str(FORKRUN)],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        timeout=60 + CLI_TIMEOUT_S * len(batch) / 3,
        check=True,
    )
    out = json.loads(proc.stdout)
    return [
        _Result(p.argv, r["returncode"], r["stdout"], r["stderr"])
        for p, r in zip(batch, out, strict=True)
    ]


@pytest.fixture(scope="module")
def cli_results(tmp_path_factory: pytest.TempPathFactory) -> dict[_Case, _Result | str]:
    root = tmp_path_factory.mktemp("bad_inputs_cli")
    prepared = {c: _prepare(c, root) for c in _cases()}
    runnable = [p for p in prepared.values() if isinstance(p, _Prepared)]
    forked = [p for p in runnable if p.case.via == "fork"]
    execs = [p for p in runnable if p.case.via == "exec"]
    with ThreadPoolExecutor(max_workers=2) as pool:  # two cores
        halves = [pool.submit(_forkrun, forked[i::2]) for i in range(2)]
        exec_results = list(pool.map(_exec, execs))
        fork_results = [r for h in halves for r in h.result()]
    results: dict[_Case, _Result | str] = {c: p for c, p in prepared.items() if isinstance(p, str)}
    order = [p for i in range(2) for p in forked[i::2]] + execs
    for p, r in zip(order, fork_results + exec_results, strict=True):
        r.leftovers = sorted(
            str(f.relative_to(p.work)) for f in p.work.rglob("*") if f.name != "home"
        )
        results[p.case] = r
    return results


@pytest.mark.parametrize(
    "case", _cases(), ids=lambda c: f"{c.via}-{c.command.replace(' ', '_')}-{c.name}"
)
def test_command_rejects(case: _Case, cli_results: dict[_Case, _Result | str]) -> None:
    result = cli_results[case]
    if isinstance(result, str):
        pytest.skip(result)
    shown = f"argv={result.argv}\nstdout={result.stdout!r}\nstderr={result.stderr!r}"
    assert result.returncode is not None, f"no exit before the deadline (it went on)\n{shown}"
    assert "Traceback" not in result.stderr, shown
    assert result.returncode == 2, shown
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, shown
    assert str(CORPUS / case.name) in lines[0], shown
    if EXPECT[case.name]:
        assert f": {EXPECT[case.name]}:" in lines[0], shown
    assert REASON.get(case.name, "") in lines[0], shown
    assert result.stdout == "", shown
    assert result.leftovers == [], f"files written: {result.leftovers}\n{shown}"
