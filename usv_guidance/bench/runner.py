"""Pluggable parallel runners: anything with ``concurrent.futures.Executor.map``'s signature.

The benchmarks hand every batch of independent jobs to a *mapper*, a callable
``mapper(fn, *iterables) -> iterable of results`` in input order. The built-in ``map`` runs them
in this process; :func:`process_pool` gives a process pool over every core; a cluster user passes
``dask.distributed.Client(...).get_executor().map`` or a Ray ``ActorPool``-style wrapper without
touching the planner or the benchmark code. Jobs and their arguments are picklable top-level
functions and frozen dataclasses, so any of these works.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any

__all__ = ["Mapper", "process_pool", "cpu_count"]

Mapper = Callable[..., Iterable[Any]]


def cpu_count() -> int:
    """Cores this process may use (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextmanager
def process_pool(workers: int | None = None) -> Iterator[Mapper]:
    """A mapper over a pool of ``workers`` processes (default: every core).

    ``spawn`` start method: no fork of a process that may hold threads or open sockets, and the
    same behaviour on every OS. One job per task (chunksize 1) because job times vary a lot
    (a stalled baseline runs its whole step budget).
    """
    n = workers or cpu_count()
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
        yield functools.partial(pool.map, chunksize=1)
