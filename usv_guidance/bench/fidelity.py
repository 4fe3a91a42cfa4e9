"""Mock against real: the same command sequences flown on the mock SITL and on ArduPilot's own
Rover motorboat SITL, tracks compared (``docs/fidelity.md``).

Manoeuvres are scripts in sim time, sent by one pymavlink driver over MAVLink to either
autopilot: velocity targets (GUIDED heading-and-speed, resent at 5 Hz) and position targets
(GUIDED waypoint, sent once). ``u_trap`` is the whole mission flown by the guidance service on
each autopilot (closed loop: the planner reacts to each boat, so the tracks may part for
reasons that are not the water); ``u_trap_open`` flies the mock open-loop with the setpoints
and speed commands the service sent to real SITL, at the same sim times (``open_loop.py``).
Truth is the simulator's own: SIMSTATE (message 164, asked for with SET_MESSAGE_INTERVAL) on
real SITL, the truth record on the mock. Per manoeuvre: the time its end condition took on each
(the same condition, judged on the truth track) and the RMS distance between the two tracks,
resampled by time and by arc length.

``usv-guidance bench --suite fidelity`` flies everything on both and rewrites the doc;
``--mock-only`` re-flies only the mock against the real tracks saved in ``results.json``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .fidelity_flights import (
    SPEEDUP,
    Launcher,
    fly_mock,
    fly_mock_mission,
    fly_mock_open,
    fly_real,
    fly_real_mission,
    fly_url,
)
from .manoeuvres import (
    MANOEUVRES,
    MISSION,
    NAMES,
    OPEN,
    SCENARIO_DIR,
    Manoeuvre,
    Track,
    by_arc,
    by_time,
    compare,
    end_time,
)

# The suite's names, from the modules that hold them: the manoeuvres and their comparison
# (manoeuvres.py), flying them (fidelity_flights.py); this module writes the doc.
__all__ = ["MANOEUVRES", "MISSION", "OPEN", "NAMES", "SCENARIO_DIR", "Launcher", "Manoeuvre",
           "Track", "fly_mock", "fly_mock_open", "fly_real", "fly_url", "compare", "by_time",
           "by_arc", "end_time", "run"]

_REPO = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------------------------- report
COMMAND = "usv-guidance bench --suite fidelity"
_LABELS = ("before", "after")


def _rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for name in NAMES:
        real = results["real"].get(MISSION if name == OPEN else name)
        for label in _LABELS:
            mock = results["mock"].get(label, {}).get(name)
            if real and mock:
                row = compare(name, Track.from_json(mock), Track.from_json(real))
                rows.append({**row, "label": label})
    return rows


def _fmt(v: float | None, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def _goal(row: dict[str, Any]) -> str:
    """The goal is the water's; the closed-loop mission also shows the planner's choices."""
    rms = row["rms_arc_m"] if row["judged_by"] == "arc" else row["rms_time_m"]
    ok = row["diff_pct"] is not None and abs(row["diff_pct"]) <= 3.0 and rms <= 2.0
    if row["manoeuvre"] == MISSION:
        return f"closed loop: {'within' if ok else 'outside'} (not the water's test)"
    return "met" if ok else "missed"


def table(rows: list[dict[str, Any]]) -> str:
    head = ("| manoeuvre | mock | mock s | real s | diff % | track RMS by time m | "
            "by arc m | peak speed mock / real m/s | goal (3 %, 2 m) |\n"
            "|---|---|---:|---:|---:|---:|---:|---:|---|\n")
    lines = []
    for r in rows:
        lines.append(
            f"| {r['manoeuvre']} | {r['label']} | {_fmt(r['mock_s'], '.1f')} | "
            f"{_fmt(r['real_s'], '.1f')} | {_fmt(r['diff_pct'], '+.1f')} | "
            f"{r['rms_time_m']:.2f} | {r['rms_arc_m']:.2f} | "
            f"{r['peak_speed_mock']:.2f} / {r['peak_speed_real']:.2f} | {_goal(r)} |")
    return head + "\n".join(lines) + "\n"


def plot(results: dict[str, Any], out: Path) -> list[Path]:
    """One PNG per manoeuvre: the tracks on the same axes (and speed against time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    styles = {"real": ("k", "-", "real SITL"), "before": ("tab:red", ":", "mock before"),
              "after": ("tab:blue", "--", "mock after")}
    for name in NAMES:
        tracks = {"real": results["real"].get(MISSION if name == OPEN else name)}
        for label in _LABELS:
            tracks[label] = results["mock"].get(label, {}).get(name)
        tracks = {k: Track.from_json(v) for k, v in tracks.items() if v}
        if "real" not in tracks:
            continue
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
        for key, tr in tracks.items():
            colour, ls, text = styles[key]
            ax.plot(tr.ne[:, 1], tr.ne[:, 0], color=colour, ls=ls, label=text)
            t, v = tr.speed()
            bx.plot(t, v, color=colour, ls=ls, label=text)
        title = (MANOEUVRES[name].title if name in MANOEUVRES else
                 f"{MISSION}: the real run's setpoints, open-loop" if name == OPEN else
                 f"{name} flown by the service (closed loop)")
        ax.set(title=title, xlabel="east m", ylabel="north m", aspect="equal")
        bx.set(title="speed over ground", xlabel="sim s from the first command", ylabel="m/s")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        bx.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
    return files


def write_doc(results: dict[str, Any], out: Path, doc: Path) -> None:
    """Rewrite the table and the plot list between the markers of ``doc``."""
    rows = _rows(results)
    pngs = plot(results, out)
    rel = os.path.relpath(out, doc.parent)
    body = (f"<!-- fidelity:begin (generated by `{COMMAND}`) -->\n" + table(rows) + "\n"
            + "".join(f"![{p.stem}]({rel}/{p.name})\n" for p in pngs)
            + "<!-- fidelity:end -->")
    text = doc.read_text() if doc.exists() else "# Mock against real\n\n"
    start, end = text.find("<!-- fidelity:begin"), text.find("<!-- fidelity:end -->")
    if start >= 0 and end > start:
        text = text[:start] + body + text[end + len("<!-- fidelity:end -->"):]
    else:
        text = text.rstrip("\n") + "\n\n" + body + "\n"
    doc.write_text(text)
    (out / "table.json").write_text(json.dumps(rows, indent=1))


# ---------------------------------------------------------------------------------- running
def run(launch: Launcher | None, out: Path = _REPO / "docs" / "fidelity",
        doc: Path = _REPO / "docs" / "fidelity.md", names: list[str] | None = None,
        label: str = "after", speedup: float = SPEEDUP,
        progress: Callable[[str], None] = print) -> Path:
    """Fly ``names`` (default every manoeuvre and the mission) on the mock and, unless
    ``launch`` is None, on real SITL; merge them into ``out``/results.json (``label``: which
    mock column) and rewrite ``doc``. An empty ``names`` only redraws."""
    results_path = out / "results.json"
    results: dict[str, Any] = (json.loads(results_path.read_text())
                               if results_path.exists() else {"real": {}, "mock": {}})
    for name in NAMES if names is None else names:
        if name not in NAMES:
            raise ConfigError("<fidelity>", "manoeuvre", f"unknown {name!r} (known: "
                              f"{', '.join(NAMES)})")
        progress(f"fidelity: {name} ...")
        if launch is not None and name == MISSION:
            real, recorded = fly_real_mission(name, launch, speedup)
            results["real"][name] = real.to_json()
            results.setdefault("setpoints", {})[name] = recorded
        elif launch is not None and name in MANOEUVRES:
            results["real"][name] = fly_real(MANOEUVRES[name], launch, speedup).to_json()
        if name == OPEN:
            recorded = results.get("setpoints", {}).get(MISSION)
            if recorded is None:  # results saved before setpoints were recorded
                progress(f"fidelity: {name} skipped: no setpoints recorded on real SITL yet")
                continue
            mock = fly_mock_open(MISSION, recorded)
        else:
            mock = fly_mock_mission(name) if name == MISSION else fly_mock(MANOEUVRES[name])
        results["mock"].setdefault(label, {})[name] = mock.to_json()
    out.mkdir(parents=True, exist_ok=True)
    results_path.write_text(json.dumps(results))
    write_doc(results, out, doc)
    return doc
