"""The part registry and the typed results, on the results committed under docs/bench: every
goal carries its own explanation, the goal names a part declares are the ones it judges, and
the saved JSON reads back and saves again unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from usv_guidance.bench import report
from usv_guidance.bench.parts import PARTS
from usv_guidance.cli import build_parser

SAVED = Path(__file__).resolve().parents[2] / "docs" / "bench"


@pytest.fixture(scope="module")
def saved() -> dict:
    parts = report.load_parts(SAVED)
    assert set(parts) == set(PARTS)  # every part has results committed
    return parts


def test_every_goal_has_its_explanation(saved: dict) -> None:
    goals = report.goals(saved)
    assert len(goals) == sum(len(p.results.GOALS) for p in PARTS.values())
    for g in goals:
        assert g.met is not None, g.name
        assert len(g.why().strip()) > 20, f"no explanation for {g.name!r}"


def test_a_missed_goal_is_explained_in_the_closing_note(saved: dict, tmp_path: Path) -> None:
    bench = tmp_path / "bench"
    for name, part in saved.items():
        report.save_part(bench, name, part["data"], part["meta"])
    text = report.write_report(tmp_path / "b.md", bench).read_text()
    closing = text.split("## Closing note", 1)[1]
    missed = [g for g in report.goals(saved) if g.met is False]
    assert missed  # the committed results miss some goals: their reasons are printed
    for g in missed:
        assert f"- **{g.name}** missed ({g.gap}). {g.why()}\n" in closing


@pytest.mark.parametrize("name", list(PARTS))
def test_each_part_judges_the_goals_it_declares(saved: dict, name: str) -> None:
    results = PARTS[name].results.from_json(saved[name])
    assert [g.name for g in results.goals()] == list(PARTS[name].results.GOALS)
    assert [g.name for g in PARTS[name].results.not_run()] == list(PARTS[name].results.GOALS)
    assert all(g.met is None for g in PARTS[name].results.not_run())


@pytest.mark.parametrize("name", list(PARTS))
def test_saved_results_round_trip(saved: dict, name: str, tmp_path: Path) -> None:
    results = PARTS[name].results.from_json(saved[name])
    path = report.save_part(tmp_path, name, results.data, results.meta)
    assert json.loads(path.read_text()) == saved[name]


@pytest.mark.parametrize("name", list(PARTS))
def test_the_command_line_offers_each_registered_part(name: str) -> None:
    assert build_parser().parse_args(["bench", "--suite", name]).suite == [name]


def test_the_command_line_refuses_a_part_not_registered(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", "--suite", "nope"])
    assert "invalid choice: 'nope'" in capsys.readouterr().err
