"""The soak, short: missions looping through a faulty link, with the process watched.

``python -m usv_guidance.testing.soak`` runs the long version (2 h of sim time; figures in
docs/reliability.md). Here: 7 minutes of sim time at 20x. Open fds, asyncio tasks and threads
must stay flat while missions loop, nothing may be left open or running afterwards, and memory
may not grow by more than a few MB.
"""

from __future__ import annotations

import asyncio
import os
import threading

import pytest

from usv_guidance.testing.soak import SOAK_FAULTS, Sample, soak

pytestmark = pytest.mark.slow


def _fds() -> int:
    return len(os.listdir("/proc/self/fd"))


async def _soak_and_leftovers() -> tuple[list[Sample], int]:
    samples, report = await soak(420.0, spec=SOAK_FAULTS, speedup=20.0, sample_s=60.0)
    assert report.outcome == "stopped", report.reason  # by the soak's end, not by a failure
    await asyncio.sleep(0)  # let cancelled callbacks run
    return samples, len(asyncio.all_tasks()) - 1  # minus this one


def test_short_soak_keeps_resources_flat() -> None:
    fds_before, threads_before = _fds(), threading.active_count()
    samples, tasks_left = asyncio.run(_soak_and_leftovers())
    assert samples[-1].missions >= 1
    # collisions are not judged here (test_link_faults.py does, flight by flight); the long
    # run's count is in docs/reliability.md
    steady = [s for s in samples if s.sim_s >= 60.0]  # connected and flying
    assert len(steady) >= 5
    assert len({s.fds for s in steady}) == 1, [s.fds for s in steady]
    # A command in flight adds a task or two for its deadline (more while retries pile up on a
    # loaded machine), so a sample may catch a few, or one fewer just as one ends; a leak shows
    # as a floor that rises above what the first half mostly held ([12, 12, 11, 12, 12, 12, 12]
    # in a CI run is flat).
    tasks = [s.tasks for s in steady]
    half = len(tasks) // 2
    usual = max(set(tasks[:half]), key=tasks[:half].count)
    assert min(tasks[half:]) <= usual, tasks
    assert max(tasks) - min(tasks) <= 4, tasks
    assert len({s.threads for s in steady}) == 1
    assert steady[-1].rss_mb - steady[0].rss_mb < 10.0, [s.rss_mb for s in steady]
    # afterwards: every socket, file and thread of the run is gone
    assert tasks_left == 0
    assert _fds() == fds_before
    assert threading.active_count() == threads_before
