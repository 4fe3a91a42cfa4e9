"""The seams of the service: deadlines in the service's clock, the supervisor's inputs for a
flight's lifetime."""

from __future__ import annotations

import asyncio

import pytest

from usv_guidance.guidance import supervisor as sv
from usv_guidance.guidance.deadline import Deadline, limit, within
from usv_guidance.guidance.vehicle import AutopilotClock, WallClock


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
