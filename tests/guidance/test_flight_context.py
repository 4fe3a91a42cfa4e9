"""The supervisor's inputs for a flight's lifetime: the outcome set while nothing is flown."""

from __future__ import annotations

import pytest

from usv_guidance.guidance import supervisor as sv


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
