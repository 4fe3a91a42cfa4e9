"""The safety rules, one transition at a time: no sockets, no event loop."""

from __future__ import annotations

import pytest

from usv_guidance.guidance import supervisor as sv
from usv_guidance.guidance.supervisor import (
    ArmedSeen,
    CommandMode,
    EndMission,
    Faulted,
    MissionCompleted,
    MissionStarted,
    ModeRequested,
    ModeResult,
    ModeSeen,
    Phase,
    Rebooted,
    Record,
    Rules,
    Say,
    StopRequested,
    Stream,
    SupervisorState,
    Tick,
    transition,
)
from usv_guidance.guidance.vehicle import RoverMode

RULES = Rules(stale_timeout_s=2.0)
MANUAL, HOLD, LOITER, GUIDED = RoverMode.MANUAL, RoverMode.HOLD, RoverMode.LOITER, \
    RoverMode.GUIDED


def at(phase: Phase, **kw) -> SupervisorState:
    return SupervisorState(phase=phase, mode_known=True, **kw)


def seen(mode: int) -> ModeSeen:
    return ModeSeen(mode, {MANUAL: "MANUAL", HOLD: "HOLD", LOITER: "LOITER",
                           GUIDED: "GUIDED"}[mode])


def records(actions) -> list[tuple[str, dict]]:
    return [(a.type, dict(a.fields)) for a in actions if isinstance(a, Record)]


def ends(actions) -> list[EndMission]:
    return [a for a in actions if isinstance(a, EndMission)]


def test_the_constants_are_rovers_modes() -> None:
    assert (sv.HOLD, sv.LOITER, sv.RTL, sv.GUIDED) == (HOLD, LOITER, RoverMode.RTL, GUIDED)


def test_readiness_is_guided_and_armed() -> None:
    assert sv.is_ready(True, True)
    assert not sv.is_ready(True, False) and not sv.is_ready(False, True)


# ---------------------------------------------------------------------- whose mode change
def test_the_first_mode_seen_is_the_autopilots() -> None:
    s, acts = transition(RULES, SupervisorState(), seen(MANUAL))
    assert s.mode_known and s.phase is Phase.IDLE
    assert records(acts) == [("mode_change", {"to": "MANUAL", "by": "autopilot"})]


def test_a_mode_the_service_asked_for_is_the_services_once() -> None:
    s, acts = transition(RULES, at(Phase.FLYING), ModeRequested(HOLD))
    assert acts == [] and s.expected == {HOLD}
    s, acts = transition(RULES, s, seen(HOLD))
    assert records(acts) == [("mode_change", {"to": "HOLD", "by": "service"})]
    assert s.expected == frozenset() and s.phase is Phase.FLYING
    s, acts = transition(RULES, s, seen(HOLD))  # the same mode again: now a pilot's
    assert s.phase is Phase.IDLE and ends(acts)[0].outcome == "aborted"


@pytest.mark.parametrize(("result", "mode_now", "still_expected"), [
    ("DENIED", MANUAL, False),     # refused: it will not happen
    ("TIMEOUT", MANUAL, True),     # unanswered: it may still land, and is then ours
    ("ACCEPTED", HOLD, False),     # the heartbeat already showed it
    ("ACCEPTED", MANUAL, True),    # acked before the heartbeat shows it
])
def test_a_command_result_settles_what_is_expected(result, mode_now, still_expected) -> None:
    s = at(Phase.IDLE, expected=frozenset({HOLD}))
    s, _ = transition(RULES, s, ModeResult(HOLD, "set_guided", result, mode_now))
    assert (HOLD in s.expected) is still_expected


def test_in_idle_an_unasked_mode_change_is_a_pilots_and_only_logged() -> None:
    s, acts = transition(RULES, at(Phase.IDLE), seen(LOITER))
    assert s.phase is Phase.IDLE
    assert acts == [Record("mode_change", {"to": "LOITER", "by": "pilot"})]


# ---------------------------------------------------------------------- pilot override
def test_a_pilots_mode_change_stops_streaming_first_and_aborts() -> None:
    s, acts = transition(RULES, at(Phase.FLYING), seen(MANUAL))
    assert s.phase is Phase.IDLE
    assert acts[0] == Stream(False)  # before anything else
    assert records(acts) == [("mode_change", {"to": "MANUAL", "by": "pilot",
                                              "action": "stop streaming"})]
    assert ends(acts) == [EndMission("aborted", "pilot switched to MANUAL")]
    assert not any(isinstance(a, CommandMode) for a in acts)  # never taken back


@pytest.mark.parametrize("phase", [Phase.STALE, Phase.STALE_HELD])
def test_a_pilot_during_a_stale_pause_also_aborts(phase) -> None:
    s, acts = transition(RULES, at(phase), seen(MANUAL))
    assert s.phase is Phase.IDLE and ends(acts)[0].reason == "pilot switched to MANUAL"
    assert Stream(False) not in acts  # already off since the pause


def test_a_pilot_selecting_guided_while_flying_changes_nothing() -> None:
    assert transition(RULES, at(Phase.FLYING), seen(GUIDED)) == (at(Phase.FLYING), [])
    assert transition(RULES, at(Phase.STALE), seen(GUIDED)) == (at(Phase.STALE), [])


def test_with_resume_on_guided_a_pilot_pauses_and_guided_resumes() -> None:
    rules = Rules(resume_on_guided=True)
    s, acts = transition(rules, at(Phase.FLYING), seen(HOLD))
    assert s.phase is Phase.PILOT_PAUSED and acts[0] == Stream(False) and not ends(acts)
    s, acts = transition(rules, s, seen(MANUAL))  # another pilot change: still paused
    assert s.phase is Phase.PILOT_PAUSED and records(acts)[0][1]["action"] == "stop streaming"
    s, acts = transition(rules, s, seen(GUIDED))
    assert s.phase is Phase.FLYING and acts[-1] == Stream(True)
    assert records(acts) == [("mode_change", {"to": "GUIDED", "by": "pilot",
                                              "action": "resume"})]


def test_a_pilot_pause_ignores_staleness() -> None:
    rules = Rules(resume_on_guided=True)
    assert transition(rules, at(Phase.PILOT_PAUSED), Tick(10.0, False, HOLD)) == \
        (at(Phase.PILOT_PAUSED), [])


# ---------------------------------------------------------------------- stale telemetry
def test_fresh_telemetry_while_flying_does_nothing() -> None:
    assert transition(RULES, at(Phase.FLYING), Tick(2.0, True, GUIDED)) == \
        (at(Phase.FLYING), [])


def test_stale_telemetry_stops_the_stream_and_commands_hold() -> None:
    s, acts = transition(RULES, at(Phase.FLYING), Tick(2.5, True, GUIDED))
    assert s.phase is Phase.STALE
    assert acts == [Stream(False),
                    Record("telemetry_stale", {"age_s": 2.5, "action": "stop streaming, HOLD"}),
                    CommandMode(HOLD, "stale_hold")]


def test_our_hold_accepted_or_refused() -> None:
    s, acts = transition(RULES, at(Phase.STALE), ModeResult(HOLD, "stale_hold", "ACCEPTED"))
    assert s.phase is Phase.STALE_HELD and acts == []
    s, acts = transition(RULES, at(Phase.STALE),
                         ModeResult(HOLD, "stale_hold", "TIMEOUT", detail="no ack"))
    assert s.phase is Phase.STALE and records(acts) == [("hold_failed", {"reason": "no ack"})]


def test_fresh_again_while_guided_resumes() -> None:
    for phase in (Phase.STALE, Phase.STALE_HELD):
        s, acts = transition(RULES, at(phase), Tick(0.1, True, GUIDED))
        assert s.phase is Phase.FLYING
        assert acts == [Record("telemetry_fresh", {"action": "resume"}), Stream(True)]


def test_still_stale_keeps_the_pause() -> None:
    for phase in (Phase.STALE, Phase.STALE_HELD):
        assert transition(RULES, at(phase), Tick(3.0, False, HOLD)) == (at(phase), [])


def test_fresh_again_in_our_hold_selects_guided_then_resumes() -> None:
    s, acts = transition(RULES, at(Phase.STALE_HELD), Tick(0.1, False, HOLD))
    assert s.phase is Phase.STALE_HELD and acts == [CommandMode(GUIDED, "stale_resume")]
    s, acts = transition(RULES, s, ModeResult(GUIDED, "stale_resume", "ACCEPTED"))
    assert s.phase is Phase.FLYING
    assert acts == [Record("telemetry_fresh", {"action": "GUIDED again, resume"}), Stream(True)]


def test_a_refused_resume_is_recorded_and_the_pause_kept() -> None:
    s, acts = transition(RULES, at(Phase.STALE_HELD),
                         ModeResult(GUIDED, "stale_resume", "DENIED", detail="nope"))
    assert s.phase is Phase.STALE_HELD and records(acts) == [("resume_failed",
                                                              {"reason": "nope"})]


def test_no_resume_from_a_hold_that_is_not_ours_or_when_not_allowed() -> None:
    # STALE: our HOLD never confirmed, so HOLD now is someone else's
    assert transition(RULES, at(Phase.STALE), Tick(0.1, False, HOLD)) == (at(Phase.STALE), [])
    no = Rules(resume_after_stale_hold=False)
    assert transition(no, at(Phase.STALE_HELD), Tick(0.1, False, HOLD)) == \
        (at(Phase.STALE_HELD), [])
    # in our HOLD but someone picked another mode: not ours to undo
    assert transition(RULES, at(Phase.STALE_HELD), Tick(0.1, False, MANUAL)) == \
        (at(Phase.STALE_HELD), [])


def test_a_late_resume_ack_after_a_takeover_does_not_resume() -> None:
    s, acts = transition(RULES, at(Phase.IDLE), ModeResult(GUIDED, "stale_resume", "ACCEPTED"))
    assert s.phase is Phase.IDLE and acts == []


def test_ticks_in_idle_do_nothing() -> None:
    assert transition(RULES, at(Phase.IDLE), Tick(99.0, False, MANUAL)) == (at(Phase.IDLE), [])


# ---------------------------------------------------------------------- reboot
def test_a_reboot_while_flying_ends_the_mission_without_a_command() -> None:
    for phase in sv.FLYING_PHASES:
        s, acts = transition(RULES, at(phase), Rebooted())
        assert s.phase is Phase.IDLE
        assert records(acts) == [("autopilot_reboot", {"action": "stop streaming"})]
        assert ends(acts) == [EndMission("aborted", "autopilot rebooted")]
        assert not any(isinstance(a, CommandMode) for a in acts)
        assert (Stream(False) in acts) is (phase is Phase.FLYING)


def test_a_reboot_in_idle_is_only_logged() -> None:
    s, acts = transition(RULES, at(Phase.IDLE), Rebooted())
    assert s.phase is Phase.IDLE and acts == [Record("autopilot_reboot", {"action": ""})]


# ---------------------------------------------------------------------- self-disarm
@pytest.mark.parametrize("phase", sorted(sv.FLYING_PHASES, key=lambda p: p.value))
def test_a_disarm_the_service_did_not_command_fails_the_mission_loudly(phase) -> None:
    s, acts = transition(RULES, at(phase), ArmedSeen(False, "Crash: Disarming"))
    assert s.phase is Phase.IDLE
    assert records(acts) == [("autopilot_disarmed", {"statustext": "Crash: Disarming",
                                                     "action": "stop streaming"})]
    assert ends(acts) == [EndMission("failed",
                                     "autopilot disarmed while flying: Crash: Disarming")]
    assert not any(isinstance(a, CommandMode) for a in acts)  # no re-arm, no mode


def test_a_disarm_without_a_statustext_still_names_it() -> None:
    _, acts = transition(RULES, at(Phase.FLYING), ArmedSeen(False))
    assert ends(acts)[0].reason == "autopilot disarmed while flying"
    assert records(acts)[0][1]["statustext"] is None


def test_arming_changes_outside_a_mission_or_arming_do_nothing() -> None:
    assert transition(RULES, at(Phase.IDLE), ArmedSeen(False, "x")) == (at(Phase.IDLE), [])
    assert transition(RULES, at(Phase.FLYING), ArmedSeen(True)) == (at(Phase.FLYING), [])


# ---------------------------------------------------------------------- start, finish
def test_a_mission_start_turns_the_stream_on() -> None:
    s, acts = transition(RULES, at(Phase.IDLE), MissionStarted())
    assert s.phase is Phase.FLYING and acts == [Stream(True)]
    assert transition(RULES, at(Phase.FLYING), MissionStarted()) == (at(Phase.FLYING), [])


@pytest.mark.parametrize(("end_action", "commanded"), [
    ("loiter", [CommandMode(LOITER, "end_action")]),
    ("hold", [CommandMode(HOLD, "end_action")]),
    ("rtl", [CommandMode(RoverMode.RTL, "end_action")]),
    ("none", []),  # nothing: the boat stays in GUIDED
])
def test_mission_complete_applies_the_end_action(end_action, commanded) -> None:
    s, acts = transition(Rules(end_action=end_action), at(Phase.FLYING),
                         MissionCompleted(2, 40.0))
    assert s.phase is Phase.IDLE
    assert acts == [Stream(False), *commanded,
                    Record("mission_complete", {"legs": 2, "duration_s": 40.0}),
                    Say("usv-guidance: mission complete"),
                    EndMission("reached", "every leg reached")]
    for c in commanded:
        _, acts = transition(RULES, s, ModeResult(c.mode, "end_action", "DENIED", detail="no"))
        assert records(acts) == [("end_action_failed", {"reason": "no"})]


def test_a_boat_keeps_station_at_the_end_by_default() -> None:
    assert Rules().end_action == "loiter"
    _, acts = transition(RULES, at(Phase.FLYING), MissionCompleted(1, 10.0))
    assert CommandMode(LOITER, "end_action") in acts


def test_a_goal_reached_after_a_contact_is_a_failed_mission_and_said_so() -> None:
    s, acts = transition(RULES, at(Phase.FLYING),
                         MissionCompleted(1, 40.0, unsafe="the hull touched an obstacle"))
    assert s.phase is Phase.IDLE
    assert acts[-1] == EndMission("failed", "every leg reached, but the hull touched an obstacle")
    assert Say("usv-guidance: goal reached, but the hull touched an obstacle", 4) in acts
    assert CommandMode(LOITER, "end_action") in acts  # the boat still keeps station there


def test_a_stop_while_flying_guided_holds() -> None:
    s, acts = transition(RULES, at(Phase.FLYING), StopRequested("SIGTERM", guided=True))
    assert s.phase is Phase.IDLE
    assert acts == [Stream(False), CommandMode(HOLD, "exit_action"),
                    EndMission("stopped", "SIGTERM")]
    _, acts = transition(RULES, s, ModeResult(HOLD, "exit_action", "ACCEPTED", HOLD))
    assert records(acts) == [("exit_action", {"action": "HOLD"})]
    _, acts = transition(RULES, s, ModeResult(HOLD, "exit_action", "TIMEOUT", detail="t"))
    assert records(acts) == [("exit_action_failed", {"reason": "t"})]


def test_a_stop_commands_nothing_when_not_guided_or_exit_action_none() -> None:
    _, acts = transition(RULES, at(Phase.STALE_HELD), StopRequested("SIGINT", guided=False))
    assert acts == [EndMission("stopped", "SIGINT")]
    _, acts = transition(Rules(exit_action="none"), at(Phase.FLYING),
                         StopRequested("SIGINT", guided=True))
    assert acts == [Stream(False), EndMission("stopped", "SIGINT")]
    assert transition(RULES, at(Phase.IDLE), StopRequested("x", True)) == (at(Phase.IDLE), [])


def test_a_fault_while_flying_fails_the_mission_and_commands_nothing() -> None:
    s, acts = transition(RULES, at(Phase.FLYING), Faulted("link lost"))
    assert s.phase is Phase.IDLE and acts == [Stream(False), EndMission("failed", "link lost")]
    assert transition(RULES, at(Phase.IDLE), Faulted("x")) == (at(Phase.IDLE), [])


# ---------------------------------------------------------------------- the table
def test_the_stream_is_on_exactly_while_flying_whatever_the_path() -> None:
    """Every (phase, input) pair: a Stream action appears iff FLYING is entered or left."""
    inputs = [ModeSeen(MANUAL, "MANUAL"), ModeSeen(GUIDED, "GUIDED"), Tick(5.0, False, HOLD),
              Tick(0.0, True, GUIDED), Tick(0.0, False, HOLD), Rebooted(), ArmedSeen(False),
              MissionStarted(), MissionCompleted(1, 1.0), StopRequested("x", True),
              Faulted("x"), ModeResult(GUIDED, "stale_resume", "ACCEPTED"),
              ModeResult(HOLD, "stale_hold", "ACCEPTED")]
    for rules in (RULES, Rules(resume_on_guided=True)):
        for phase in Phase:
            for inp in inputs:
                s, acts = transition(rules, at(phase), inp)
                streams = [a for a in acts if isinstance(a, Stream)]
                if (phase is Phase.FLYING) == (s.phase is Phase.FLYING):
                    assert not streams, (phase, inp)
                else:
                    assert streams == [Stream(s.phase is Phase.FLYING)], (phase, inp)


def test_the_supervisor_holds_the_state_between_inputs() -> None:
    sup = sv.Supervisor(RULES)
    sup.feed(seen(MANUAL))
    assert sup.feed(MissionStarted()) == [Stream(True)] and sup.flying
    assert sup.feed(Tick(3.0, True, GUIDED))[-1] == CommandMode(HOLD, "stale_hold")
    assert sup.phase is Phase.STALE


def test_a_pass_under_the_margin_is_said_in_the_reason_of_a_reached_mission() -> None:
    _, acts = transition(RULES, at(Phase.FLYING),
                         MissionCompleted(1, 40.0, noted="1 pass(es) under the 3 m margin"))
    assert acts[-1] == EndMission("reached", "every leg reached; 1 pass(es) under the 3 m margin")
    assert Say("usv-guidance: mission complete, 1 pass(es) under the 3 m margin", 4) in acts
