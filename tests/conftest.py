"""Suite-wide fixtures: the real ArduPilot Rover SITL, for tests marked ``sitl``, and
pymavlink's ``mavutil`` as a GCS script uses it.

The SITL used is ``start-boat`` from $USV_GUIDANCE_ARDUPILOT_SITL, else from the folder
``ardupilot-sitl`` in ``shared/`` beside the repository. Only when that folder is absent are the
tests skipped, with a reason naming it; a SITL that is there but fails is a test failure.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from usv_guidance.api.ardupilot import ENV_VAR, RunningSitl, ardupilot_sitl, instance_is_free
from usv_guidance.scenario.chart_cache import CACHE_ENV

REPO = Path(__file__).resolve().parents[1]
SITL_DIR = Path(os.environ.get(ENV_VAR) or REPO.parent / "shared" / "ardupilot-sitl")
# Each test gets instances of its own, never reused in a session, so no two tests share ports
# (not even with a SITL still winding down). Start well above the usual 0..9.
_INSTANCES = itertools.count(60)


@pytest.fixture(autouse=True, scope="session")
def _chart_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Converted charts are cached in a directory of the session's, not the user's ~/.cache
    (subprocesses inherit it); tests of the cache itself point it elsewhere."""
    before = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("chart-cache"))
    yield
    if before is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = before


def next_free_instance() -> int:
    """The next instance number whose TCP ports nobody holds (another user's SITL)."""
    return next(i for i in _INSTANCES if instance_is_free(i))


@pytest.fixture
def sitl_instance() -> int:
    """An instance number (ports 5760 + 10*I ...) no other test of this session gets."""
    return next_free_instance()


@pytest.fixture
def sitl_instances() -> Callable[[], int]:
    """A factory of instance numbers, for a test that starts SITLs itself (one per call)."""
    return next_free_instance


@pytest.fixture
def sitl_dir() -> Path:
    """The folder holding ``start-boat`` (or, from the environment, the launcher itself);
    skips, naming it, only where it is absent."""
    if not SITL_DIR.exists():
        pytest.skip(f"real ArduPilot SITL NOT run: folder {SITL_DIR} is absent")
    return SITL_DIR


@pytest.fixture
def real_sitl(sitl_dir: Path, tmp_path: Path) -> Iterator[Callable[..., RunningSitl]]:
    """A factory: ``real_sitl(speedup=30, home=(lat, lon, alt, hdg), params=[...])`` starts a
    real SITL in a fresh instance and a scratch directory under ``tmp_path`` and returns the
    :class:`RunningSitl` (connect to ``.url``). Every SITL started is killed after the test."""
    with contextlib.ExitStack() as stack:
        def start(**kw: Any) -> RunningSitl:
            instance = next_free_instance()
            return stack.enter_context(ardupilot_sitl(
                sitl_dir, instance=instance, workdir=tmp_path / f"sitl-{instance}", **kw))

        yield start


@pytest.fixture(scope="session")
def mavutil() -> Iterator[Any]:
    """pymavlink's mavutil speaking MAVLink 2 (it reads MAVLINK20 when the dialect is set)."""
    old = os.environ.get("MAVLINK20")
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil as mu

    mu.set_dialect("ardupilotmega")
    yield mu
    if old is None:
        os.environ.pop("MAVLINK20", None)
