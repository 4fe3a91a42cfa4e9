"""The service's safety rules as a pure state machine: inputs in, a new state and actions out.

No asyncio, no I/O, no clock: :func:`transition` ``(rules, state, input) -> (state, actions)``
is a plain function, and :class:`Supervisor` only holds the current state. The service feeds
it what it sees (a mode on a heartbeat, the arming state, the age of the last position at each
setpoint tick, a reboot, a mission starting, completing or asked to stop, a mode command's
result) and carries out what it returns: stream on/off, command a mode, write a record, say a
STATUSTEXT, end the mission with an outcome.

The run's outcome is written only from here: :class:`EndMission` when a mission ends, and
:class:`Outcome` when nothing is being flown (a flight begins, fails before it flies, or the
connection ends: ``FlightBegun``, ``FlightFailed``, ``ConnectionEnded``).

Phases (the state's ``phase``):

* ``IDLE``: no mission; setpoints never go out. Every mode change not asked for is a pilot's.
* ``FLYING``: the planner owns the boat; setpoints go out (while the boat is GUIDED, armed and
  its telemetry fresh: the service checks those live at each send).
* ``PILOT_PAUSED``: a pilot changed the mode and ``resume_on_guided`` is set: the stream stops;
  GUIDED selected again resumes it. Without ``resume_on_guided`` a pilot's change ends the
  mission (``aborted``) instead, and the service never takes the boat back.
* ``STALE``: no position for ``stale_timeout_s``: the stream stops and HOLD is commanded;
  fresh telemetry while GUIDED resumes.
* ``STALE_HELD``: as ``STALE`` once our HOLD was accepted; fresh telemetry while still in our
  HOLD selects GUIDED again (``resume_after_stale_hold``) and resumes.
* ``WATCHING`` (AUTO-assist): the autopilot flies its own mission in AUTO; no setpoints, no
  staleness HOLD (AUTO needs no companion). ``TakeOver`` enters ``FLYING`` (the service then
  selects GUIDED), ``HandedBack`` returns here (the service has set the item and selects
  AUTO), ``MissionCompleted`` ends the assist as ``reached`` and commands nothing (the
  mission's own end behaviour stands).

While assisting (``AssistStarted`` until the mission ends) the pilot always wins: any mode
change the service did not make, to anything but GUIDED while it steers, ends the assist
(``aborted``), whatever ``resume_on_guided`` says; AUTO selected by a pilot while the service
steers is such a change.

Rules in every flying phase (``FLYING``, ``PILOT_PAUSED``, ``STALE``, ``STALE_HELD``):

* an autopilot reboot ends the mission (``aborted``): it comes back disarmed in its boot mode;
* a disarm the service did not command (it never commands one: a CPU failsafe, crash check,
  battery or fence failsafe, or a person) ends the mission as ``failed``, with a record
  ``autopilot_disarmed`` carrying the autopilot's last STATUSTEXT. The service does **not**
  re-arm: re-arming a boat is the operator's call;
* a stop request (SIGINT/SIGTERM) ends it (``stopped``) with the ``exit_action`` (HOLD, while
  the boat is GUIDED); a fault of the link or the planner ends it (``failed``) and commands
  nothing.

Which mode changes are the service's own: every mode it commands is expected (``ModeRequested``)
until a heartbeat shows it, or its command is refused (an unanswered one may still land, and
is then ours, not a pilot's). The first mode ever seen is the autopilot's, nobody's change.

Transitions are the explicit table :data:`TABLE` (phase x input type -> handler); a pair not in
it leaves the state as it is and does nothing. Leaving ``FLYING`` always emits ``Stream(False)``
first and entering it ``Stream(True)`` last, so no handler can forget either.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Literal

__all__ = [
    "Phase", "Rules", "SupervisorState", "Supervisor", "transition", "TABLE", "is_ready",
    # inputs
    "ModeSeen", "ModeRequested", "ModeResult", "Tick", "Rebooted", "ArmedSeen",
    "MissionStarted", "MissionCompleted", "StopRequested", "Faulted",
    "AssistStarted", "TakeOver", "HandedBack", "FlightBegun", "FlightFailed", "ConnectionEnded",
    # actions
    "Stream", "CommandMode", "Record", "Say", "EndMission", "Outcome",
]

OutcomeName = Literal["reached", "aborted", "stopped", "failed"]

# Rover custom modes the rules command (vehicle.RoverMode; repeated here to stay import-free).
HOLD, LOITER, AUTO, RTL, GUIDED = 4, 5, 10, 11, 15
_WARNING = 4  # MAV_SEVERITY_WARNING

Why = Literal["stale_hold", "stale_resume", "end_action", "exit_action", "set_guided", "assist"]


class Phase(enum.Enum):
    IDLE = "idle"
    FLYING = "flying"
    PILOT_PAUSED = "pilot_paused"
    STALE = "stale"
    STALE_HELD = "stale_held"
    WATCHING = "watching"


FLYING_PHASES = frozenset({Phase.FLYING, Phase.PILOT_PAUSED, Phase.STALE, Phase.STALE_HELD,
                           Phase.WATCHING})


@dataclass(frozen=True)
class Rules:
    """The ``service:`` keys the rules follow (see configs/default.yaml)."""

    stale_timeout_s: float = 2.0
    resume_on_guided: bool = False
    resume_after_stale_hold: bool = True
    end_action: Literal["loiter", "hold", "rtl", "none"] = "loiter"
    exit_action: Literal["hold", "none"] = "hold"

    @classmethod
    def from_config(cls, cfg: Any) -> Rules:
        return cls(cfg.stale_timeout_s, cfg.resume_on_guided, cfg.resume_after_stale_hold,
                   cfg.end_action, cfg.exit_action)


@dataclass(frozen=True)
class SupervisorState:
    phase: Phase = Phase.IDLE
    mode_known: bool = False  # the first heartbeat's mode is the boat's, nobody's change
    expected: frozenset[int] = frozenset()  # modes the service commanded, not yet seen
    assisting: bool = False  # AUTO-assist: the mission is the autopilot's, in AUTO

    @property
    def flying(self) -> bool:
        return self.phase in FLYING_PHASES


# MAV_STATE of the companion's HEARTBEAT (repeated here to stay import-free)
STANDBY, ACTIVE, CRITICAL = 3, 4, 5


def heartbeat_state(phase: Phase) -> int:
    """What the companion's HEARTBEAT says of it, so a ground station sees whether it steers:
    STANDBY when it is not flying a mission or has yielded to a pilot, ACTIVE while it steers
    (or watches an AUTO mission to assist it), CRITICAL while it flies blind on stale
    telemetry (holding, or about to)."""
    if phase in (Phase.STALE, Phase.STALE_HELD):
        return CRITICAL
    if phase in (Phase.FLYING, Phase.WATCHING):
        return ACTIVE
    return STANDBY


def is_ready(guided: bool, armed: bool) -> bool:
    """A mission starts only once the operator has the boat GUIDED and armed."""
    return guided and armed


# ====================================================================== inputs
@dataclass(frozen=True)
class ModeSeen:
    """A heartbeat showed a new mode."""

    mode: int
    name: str


@dataclass(frozen=True)
class ModeRequested:
    """The service is about to command ``mode`` (whatever the reason)."""

    mode: int


@dataclass(frozen=True)
class ModeResult:
    """How a mode command ended: ``result`` "ACCEPTED", "TIMEOUT" (unanswered: it may still
    land) or the refusal's MAV_RESULT name; ``mode_now`` is the mode the heartbeats show."""

    mode: int
    why: Why
    result: str
    mode_now: int | None = None
    detail: str = ""  # the error's text, for the records


@dataclass(frozen=True)
class Tick:
    """A setpoint tick: the age of the last position, and the mode now."""

    age_s: float
    guided: bool
    mode: int | None


@dataclass(frozen=True)
class Rebooted:
    """The autopilot's boot clock went back: it restarted."""


@dataclass(frozen=True)
class ArmedSeen:
    """A heartbeat showed the arming state change; ``statustext`` is the autopilot's last."""

    armed: bool
    statustext: str | None = None


@dataclass(frozen=True)
class MissionStarted:
    """The boat is ready and the planner made: the service flies from here."""


@dataclass(frozen=True)
class MissionCompleted:
    legs: int
    duration_s: float
    # what the service's own clearance watch saw: ``unsafe`` (a contact) ends the mission
    # "failed" with it said; ``noted`` (a pass under the margin) is said in the reason of a
    # "reached", so "reached" never hides either
    unsafe: str | None = None
    noted: str | None = None


@dataclass(frozen=True)
class StopRequested:
    reason: str
    guided: bool


@dataclass(frozen=True)
class Faulted:
    """The link or the planner failed while flying."""

    reason: str


@dataclass(frozen=True)
class AssistStarted:
    """AUTO-assist begins: the autopilot flies its mission in AUTO, the service watches."""


@dataclass(frozen=True)
class TakeOver:
    """The stretch ahead is blocked: the service steers (and selects GUIDED)."""


@dataclass(frozen=True)
class HandedBack:
    """The item is set: the service stops steering (and selects AUTO)."""


@dataclass(frozen=True)
class FlightBegun:
    """A flight (a mission, an assist) begins: it has failed until something ends it."""


@dataclass(frozen=True)
class FlightFailed:
    """A flight raised (the link, an autopilot's refusal, a bad planner config): it fails,
    whether it was flying yet or not."""

    reason: str


@dataclass(frozen=True)
class ConnectionEnded:
    """A stop request, or a loop of the connection failed: the run's outcome whatever the phase
    (a mission being flown is then ended by ``StopRequested`` or ``Faulted``)."""

    outcome: Literal["stopped", "failed"]
    reason: str


Input = (ModeSeen | ModeRequested | ModeResult | Tick | Rebooted | ArmedSeen | MissionStarted
         | MissionCompleted | StopRequested | Faulted | AssistStarted | TakeOver | HandedBack
         | FlightBegun | FlightFailed | ConnectionEnded)


# ====================================================================== actions
@dataclass(frozen=True)
class Stream:
    on: bool


@dataclass(frozen=True)
class CommandMode:
    """Command ``mode``; feed the outcome back as :class:`ModeResult` with the same ``why``."""

    mode: int
    why: Why


@dataclass(frozen=True)
class Record:
    type: str
    fields: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Say:
    text: str
    severity: int = 6  # MAV_SEVERITY_INFO (WARNING 4, CRITICAL 2)


@dataclass(frozen=True)
class EndMission:
    outcome: OutcomeName
    reason: str


@dataclass(frozen=True)
class Outcome:
    """The run's outcome, set while no mission is being flown."""

    outcome: OutcomeName
    reason: str


Action = Stream | CommandMode | Record | Say | EndMission | Outcome
Result = tuple[Phase, list[Action]]
Handler = Callable[[Rules, SupervisorState, Any], Result]


def _record(record_type: str, **fields: Any) -> Record:
    return Record(record_type, MappingProxyType(fields))


# ====================================================================== handlers
def _pilot_in_idle(rules: Rules, s: SupervisorState, inp: ModeSeen) -> Result:
    return s.phase, [_record("mode_change", to=inp.name, by="pilot")]


def _pilot_while_flying(rules: Rules, s: SupervisorState, inp: ModeSeen) -> Result:
    """A pilot's mode change: stop at once; pause (resume_on_guided) or end the mission. A
    pilot selecting GUIDED while we fly changes nothing."""
    if inp.mode == GUIDED:
        return s.phase, []
    actions: list[Action] = [_record("mode_change", to=inp.name, by="pilot",
                                     action="stop streaming")]
    if s.assisting:
        return _assist_ended(inp, actions)
    if rules.resume_on_guided:
        return Phase.PILOT_PAUSED, actions
    return Phase.IDLE, [*actions, EndMission("aborted", f"pilot switched to {inp.name}")]


def _pilot_while_paused(rules: Rules, s: SupervisorState, inp: ModeSeen) -> Result:
    if inp.mode == GUIDED:
        return Phase.FLYING, [_record("mode_change", to=inp.name, by="pilot", action="resume")]
    return _pilot_while_flying(rules, s, inp)


def _assist_ended(inp: ModeSeen, actions: list[Action]) -> Result:
    reason = f"pilot switched to {inp.name}"
    return Phase.IDLE, [*actions, _record("assist_ended", reason=reason),
                        Say(f"usv-guidance: assist off, {reason}"), EndMission("aborted", reason)]


def _pilot_while_watching(rules: Rules, s: SupervisorState, inp: ModeSeen) -> Result:
    """In AUTO the boat is the autopilot's: any other mode selected ends the assist."""
    if inp.mode == AUTO:
        return s.phase, []
    return _assist_ended(inp, [_record("mode_change", to=inp.name, by="pilot")])


def _watch(rules: Rules, s: SupervisorState, inp: AssistStarted | HandedBack) -> Result:
    return Phase.WATCHING, []


def _take_over(rules: Rules, s: SupervisorState, inp: TakeOver) -> Result:
    return Phase.FLYING, []


def _assist_complete(rules: Rules, s: SupervisorState, inp: MissionCompleted) -> Result:
    return Phase.IDLE, [_record("mission_complete", legs=inp.legs, duration_s=inp.duration_s),
                        Say("usv-guidance: assisted mission complete"),
                        EndMission("reached", "the mission's last item reached")]


def _stale_check(rules: Rules, s: SupervisorState, inp: Tick) -> Result:
    if inp.age_s > rules.stale_timeout_s:
        return Phase.STALE, [_record("telemetry_stale", age_s=inp.age_s,
                                     action="stop streaming, HOLD"),
                             CommandMode(HOLD, "stale_hold")]
    return s.phase, []


def _fresh_again(rules: Rules, s: SupervisorState, inp: Tick) -> Result:
    """Fresh telemetry after a stale pause: resume if still GUIDED; from our own HOLD, select
    GUIDED again (resume_after_stale_hold) and resume once it is accepted."""
    if inp.age_s > rules.stale_timeout_s:
        return s.phase, []
    if inp.guided:
        return Phase.FLYING, [_record("telemetry_fresh", action="resume")]
    if s.phase is Phase.STALE_HELD and inp.mode == HOLD and rules.resume_after_stale_hold:
        return s.phase, [CommandMode(GUIDED, "stale_resume")]
    return s.phase, []


def _reboot_idle(rules: Rules, s: SupervisorState, inp: Rebooted) -> Result:
    return s.phase, [_record("autopilot_reboot", action="")]


def _reboot_flying(rules: Rules, s: SupervisorState, inp: Rebooted) -> Result:
    # It comes back disarmed in its boot mode: the mission is over, and re-arming is the
    # operator's decision, not ours.
    return Phase.IDLE, [_record("autopilot_reboot", action="stop streaming"),
                        EndMission("aborted", "autopilot rebooted")]


def _disarm_flying(rules: Rules, s: SupervisorState, inp: ArmedSeen) -> Result:
    if inp.armed:
        return s.phase, []
    said = f": {inp.statustext}" if inp.statustext else ""
    return Phase.IDLE, [
        _record("autopilot_disarmed", statustext=inp.statustext, action="stop streaming"),
        EndMission("failed", f"autopilot disarmed while flying{said}"),
    ]


def _start(rules: Rules, s: SupervisorState, inp: MissionStarted) -> Result:
    return Phase.FLYING, []


_END_MODES = {"loiter": LOITER, "hold": HOLD, "rtl": RTL}


def _complete(rules: Rules, s: SupervisorState, inp: MissionCompleted) -> Result:
    # "none" commands nothing: the boat stays in GUIDED (a Rover boat loiters at its last target)
    end = _END_MODES.get(rules.end_action)
    done = [*([CommandMode(end, "end_action")] if end is not None else []),
            _record("mission_complete", legs=inp.legs, duration_s=inp.duration_s)]
    if inp.unsafe:
        return Phase.IDLE, [*done, Say(f"usv-guidance: goal reached, but {inp.unsafe}",
                                       _WARNING),
                            EndMission("failed", f"every leg reached, but {inp.unsafe}")]
    if inp.noted:
        return Phase.IDLE, [*done, Say(f"usv-guidance: mission complete, {inp.noted}",
                                       _WARNING),
                            EndMission("reached", f"every leg reached; {inp.noted}")]
    return Phase.IDLE, [*done, Say("usv-guidance: mission complete"),
                        EndMission("reached", "every leg reached")]


def _stop(rules: Rules, s: SupervisorState, inp: StopRequested) -> Result:
    actions: list[Action] = []
    if rules.exit_action == "hold" and inp.guided:
        actions.append(CommandMode(HOLD, "exit_action"))
    return Phase.IDLE, [*actions, EndMission("stopped", inp.reason)]


def _fault(rules: Rules, s: SupervisorState, inp: Faulted | FlightFailed) -> Result:
    return Phase.IDLE, [EndMission("failed", inp.reason)]


def _begun(rules: Rules, s: SupervisorState, inp: FlightBegun) -> Result:
    return s.phase, [Outcome("failed", "")]


def _failed_idle(rules: Rules, s: SupervisorState, inp: FlightFailed) -> Result:
    return s.phase, [Outcome("failed", inp.reason)]


def _connection_ended(rules: Rules, s: SupervisorState, inp: ConnectionEnded) -> Result:
    return s.phase, [Outcome(inp.outcome, inp.reason)]


def _mode_result(rules: Rules, s: SupervisorState, inp: ModeResult) -> Result:
    """What the outcome of one of the rules' own commands means (others are the caller's)."""
    ok = inp.result == "ACCEPTED"
    if inp.why == "stale_hold":
        if ok:
            return (Phase.STALE_HELD if s.phase is Phase.STALE else s.phase), []
        return s.phase, [_record("hold_failed", reason=inp.detail)]
    if inp.why == "stale_resume":
        if not ok:
            return s.phase, [_record("resume_failed", reason=inp.detail)]
        if s.phase is Phase.STALE_HELD:
            return Phase.FLYING, [_record("telemetry_fresh", action="GUIDED again, resume")]
        return s.phase, []
    if inp.why == "end_action" and not ok:
        return s.phase, [_record("end_action_failed", reason=inp.detail)]
    if inp.why == "exit_action":
        if ok:
            return s.phase, [_record("exit_action", action="HOLD")]
        return s.phase, [_record("exit_action_failed", reason=inp.detail)]
    return s.phase, []


# ====================================================================== the table
def _every_flying(handler: Handler) -> dict[Phase, Handler]:
    return dict.fromkeys(FLYING_PHASES, handler)


def _build_table() -> dict[tuple[Phase, type], Handler]:
    rows: dict[type, dict[Phase, Handler]] = {
        ModeSeen: {Phase.IDLE: _pilot_in_idle,
                   Phase.FLYING: _pilot_while_flying,
                   Phase.STALE: _pilot_while_flying,
                   Phase.STALE_HELD: _pilot_while_flying,
                   Phase.PILOT_PAUSED: _pilot_while_paused,
                   Phase.WATCHING: _pilot_while_watching},
        Tick: {Phase.FLYING: _stale_check,
               Phase.STALE: _fresh_again,
               Phase.STALE_HELD: _fresh_again},
        Rebooted: {Phase.IDLE: _reboot_idle, **_every_flying(_reboot_flying)},
        ArmedSeen: _every_flying(_disarm_flying),
        MissionStarted: {Phase.IDLE: _start},
        MissionCompleted: {**_every_flying(_complete), Phase.WATCHING: _assist_complete},
        AssistStarted: {Phase.IDLE: _watch},
        TakeOver: {Phase.WATCHING: _take_over},
        HandedBack: {Phase.FLYING: _watch, Phase.STALE: _watch, Phase.STALE_HELD: _watch},
        StopRequested: _every_flying(_stop),
        Faulted: _every_flying(_fault),
        FlightBegun: dict.fromkeys(Phase, _begun),
        FlightFailed: {Phase.IDLE: _failed_idle, **_every_flying(_fault)},
        ConnectionEnded: dict.fromkeys(Phase, _connection_ended),
        ModeResult: dict.fromkeys(Phase, _mode_result),
    }
    return {(phase, kind): h for kind, by_phase in rows.items() for phase, h in by_phase.items()}


TABLE: Mapping[tuple[Phase, type], Handler] = MappingProxyType(_build_table())


def _bookkeep(s: SupervisorState, inp: Input) -> tuple[SupervisorState, list[Action] | None]:
    """The phase-independent part of mode tracking. Returns the updated state and, when the
    input is fully handled here, its actions (None: go on to the table)."""
    if isinstance(inp, ModeRequested):
        return replace(s, expected=s.expected | {inp.mode}), []
    if isinstance(inp, ModeResult):
        refused = inp.result not in ("ACCEPTED", "TIMEOUT")  # unanswered: it may still land
        shown = inp.result == "ACCEPTED" and inp.mode_now == inp.mode  # already on a heartbeat
        if refused or shown:
            s = replace(s, expected=s.expected - {inp.mode})
        return s, None
    if isinstance(inp, ModeSeen):
        if not s.mode_known:
            return replace(s, mode_known=True), [_record("mode_change", to=inp.name,
                                                         by="autopilot")]
        if inp.mode in s.expected:
            return (replace(s, expected=s.expected - {inp.mode}),
                    [_record("mode_change", to=inp.name, by="service")])
    return s, None


def transition(rules: Rules, state: SupervisorState, inp: Input) -> tuple[SupervisorState,
                                                                           list[Action]]:
    """The next state and the actions to carry out, in order (see the module docstring)."""
    state, done = _bookkeep(state, inp)
    if done is not None:
        return state, done
    handler = TABLE.get((state.phase, type(inp)))
    if handler is None:
        return state, []
    phase, actions = handler(rules, state, inp)
    if state.phase is Phase.FLYING and phase is not Phase.FLYING:
        actions = [Stream(False), *actions]
    elif phase is Phase.FLYING and state.phase is not Phase.FLYING:
        actions = [*actions, Stream(True)]
    assisting = (state.assisting or isinstance(inp, AssistStarted)) and phase is not Phase.IDLE
    return replace(state, phase=phase, assisting=assisting), actions


class Supervisor:
    """The current :class:`SupervisorState` and :func:`transition` applied to it."""

    def __init__(self, rules: Rules) -> None:
        self.rules = rules
        self.state = SupervisorState()

    @property
    def phase(self) -> Phase:
        return self.state.phase

    @property
    def flying(self) -> bool:
        return self.state.flying

    def feed(self, inp: Input) -> list[Action]:
        self.state, actions = transition(self.rules, self.state, inp)
        return actions
