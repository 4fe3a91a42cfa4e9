"""The seams of the service: deadlines in the service's clock, the connection as the flights'
context, the supervisor as the only writer of the outcome, flights without private reach."""

from __future__ import annotations

import ast
import asyncio
from pathlib import Path

import pytest

import usv_guidance
from usv_guidance.guidance import supervisor as sv
from usv_guidance.guidance.backends.codec import CodecBackend
from usv_guidance.guidance.connection import Connection
from usv_guidance.guidance.deadline import Deadline, limit, within
from usv_guidance.guidance.flight import FlightContext
from usv_guidance.guidance.service_config import ServiceConfig
from usv_guidance.guidance.vehicle import AutopilotClock, WallClock
from usv_guidance.mavlink.endpoint import parse_endpoint
from usv_guidance.planner.settings import PlannerConfig

GUIDANCE = Path(usv_guidance.__file__).parent / "guidance"
FLIGHTS = ("mission_flight.py", "assisting.py", "startup.py")


# ---------------------------------------------------------------------- deadlines
def test_limit_turns_the_configs_zero_into_no_limit() -> None:
    assert limit(0.0) is None
    assert limit(2.5) == 2.5


def test_within_expires_in_the_services_clock_not_the_loops() -> None:
    """A clock that runs 100x the wall: 5 s of it pass in about 0.05 s of wall time."""

    async def go() -> tuple[bool, float]:
        clock = AutopilotClock()
        clock.advance(0.0)
        loop = asyncio.get_running_loop()
        boot = 0.0

        async def feed() -> None:  # boot time arriving at 100x
            nonlocal boot
            while True:
                await asyncio.sleep(0.001)
                boot += 0.1
                clock.advance(boot)

        feeder = asyncio.create_task(feed())
        t0 = loop.time()
        timed_out = False
        try:
            async with within(clock, 5.0):
                await asyncio.sleep(10.0)
        except TimeoutError:
            timed_out = True
        feeder.cancel()
        return timed_out, loop.time() - t0

    timed_out, wall = asyncio.run(go())
    assert timed_out
    assert wall < 2.0


def test_within_none_is_no_limit_and_a_passed_limit_runs_to_the_first_wait() -> None:
    async def go() -> list[str]:
        clock = WallClock()
        seen: list[str] = []
        async with within(clock, None):
            await asyncio.sleep(0.01)
            seen.append("no limit")
        with pytest.raises(TimeoutError):
            async with within(clock, 0.0):
                seen.append("ran")
                await asyncio.sleep(1.0)
                seen.append("never")
        return seen

    assert asyncio.run(go()) == ["no limit", "ran"]


def test_nested_scopes_each_raise_their_own_timeout() -> None:
    async def go() -> str:
        clock = WallClock()
        try:
            async with within(clock, 0.05):
                try:
                    async with within(clock, 5.0):
                        await asyncio.sleep(1.0)
                except TimeoutError:
                    return "inner"  # must not: the outer limit expired
        except TimeoutError:
            return "outer"
        return "none"

    assert asyncio.run(go()) == "outer"


def test_deadline_left_is_none_without_a_limit_and_zero_once_passed() -> None:
    t = [10.0]
    clock = WallClock(lambda: t[0])
    assert Deadline.after(clock, None).left() is None
    assert not Deadline.after(clock, None).passed
    d = Deadline.after(clock, 3.0)
    assert d.left() == 3.0
    t[0] = 14.0
    assert d.passed and d.left() == 0.0


# ---------------------------------------------------------------------- the supervisor
@pytest.mark.parametrize("phase", list(sv.Phase))
def test_a_flight_begins_failed_and_the_connection_ending_keeps_the_phase(phase) -> None:
    s = sv.SupervisorState(phase=phase, mode_known=True)
    after, actions = sv.transition(sv.Rules(), s, sv.FlightBegun())
    assert (after.phase, actions) == (phase, [sv.Outcome("failed", "")])
    after, actions = sv.transition(sv.Rules(), s, sv.ConnectionEnded("stopped", "ctrl-c"))
    assert (after.phase, actions) == (phase, [sv.Outcome("stopped", "ctrl-c")])


def test_a_flight_that_fails_before_flying_sets_the_outcome_and_while_flying_ends_it() -> None:
    idle = sv.SupervisorState(mode_known=True)
    after, actions = sv.transition(sv.Rules(), idle, sv.FlightFailed("no link"))
    assert (after.phase, actions) == (sv.Phase.IDLE, [sv.Outcome("failed", "no link")])
    flying = sv.SupervisorState(phase=sv.Phase.FLYING, mode_known=True)
    after, actions = sv.transition(sv.Rules(), flying, sv.FlightFailed("planner"))
    assert after.phase is sv.Phase.IDLE
    assert actions == [sv.Stream(False), sv.EndMission("failed", "planner")]


def _outcome_writes(tree: ast.AST) -> list[ast.AST]:
    return [n for n in ast.walk(tree) if isinstance(n, (ast.Assign, ast.AugAssign))
            and any(isinstance(t, ast.Attribute) and t.attr in ("outcome", "reason")
                    or isinstance(t, ast.Tuple) and any(
                        isinstance(e, ast.Attribute) and e.attr == "outcome" for e in t.elts)
                    for t in (n.targets if isinstance(n, ast.Assign) else [n.target]))]


def test_only_the_supervisors_actions_write_the_outcome() -> None:
    """In guidance/, ``report.outcome`` is assigned only where the connection carries out
    the supervisor's EndMission and Outcome actions."""
    writers: list[str] = []
    for path in sorted(GUIDANCE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) and _outcome_writes(fn):
                writers.append(f"{path.name}:{fn.name}")
    assert writers == ["connection.py:_act"]


# ---------------------------------------------------------------------- the flights' context
def test_the_connection_implements_the_flight_context() -> None:
    backend = CodecBackend(parse_endpoint("udpin:127.0.0.1:0"), clock=WallClock())
    conn = Connection(ServiceConfig(), PlannerConfig(), backend, planner_name="improved")
    members = {n for n in vars(FlightContext) if not n.startswith("_")}
    members |= set(FlightContext.__annotations__)
    assert members >= {"record", "feed", "command_mode", "wait_for", "origin", "plan_step",
                       "obstacles", "fence", "say", "set_target", "watch"}
    assert [m for m in sorted(members) if not hasattr(conn, m)] == []


@pytest.mark.parametrize("module", FLIGHTS)
def test_a_flight_reaches_nothing_private_and_types_its_context(module: str) -> None:
    """A flight uses its own privates only (``self._x``), never another object's, and no
    ``Any`` stands in for the service."""
    source = (GUIDANCE / module).read_text()
    tree = ast.parse(source)
    reaches = [f"{ast.unparse(n.value)}.{n.attr}" for n in ast.walk(tree)
               if isinstance(n, ast.Attribute) and n.attr.startswith("_")
               and not n.attr.startswith("__")
               and not (isinstance(n.value, ast.Name) and n.value.id == "self")]
    assert reaches == []
    assert "GuidanceService = Any" not in source
    assert "on_change =" not in source and "on_message =" not in source
