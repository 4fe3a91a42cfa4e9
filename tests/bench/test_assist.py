"""``usv-guidance bench --suite assist``: the AUTO-assist section, flown on the mock (the real
SITL's table says why it is missing), and a failed real flight rendered as a row."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from usv_guidance.api.ardupilot import ENV_VAR
from usv_guidance.bench import report
from usv_guidance.cli import main


def test_quick_assist_run_writes_its_section(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_VAR, raising=False)
    out = tmp_path / "docs" / "benchmarks.md"
    assert main(["bench", "--suite", "assist", "--quick", "--out", str(out)]) == 0
    text = out.read_text()
    data = json.loads((tmp_path / "docs" / "bench" / "assist.json").read_text())["data"]
    (r,) = data["rows"]
    assert r["mission"] == "three_circles" and r["reached"] and r["hull_contacts"] == 0
    assert r["takeovers"] >= 1 and r["handbacks"] == r["takeovers"]
    assert 0 < r["guided_share"] < 1 and r["baseline_reached"]
    assert "## AUTO-assist" in text
    assert (f"| `three_circles` | yes | 0 | {100 * r['guided_share']:.1f} % | "
            f"{r['takeovers']} | {r['handbacks']} |") in text
    assert "**On the real autopilot**: not measured" in text


def test_a_failed_real_flight_is_a_row(tmp_path: Path) -> None:
    meta = report.part_meta("assist", "usv-guidance bench --suite assist", 0.0, True,
                            Path(__file__).parents[2])
    data = {"method": "m", "missions": [], "rows": [],
            "real": {"speedup": 30.0, "rows": [{"mission": "x", "autopilot": "real",
                                                "error": "SITL did not start"}]}}
    report.save_part(tmp_path / "bench", "assist", data, meta)
    text = report.write_report(tmp_path / "b.md", tmp_path / "bench").read_text()
    assert "| `x` | failed: SITL did not start |" in text
