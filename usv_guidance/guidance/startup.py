"""Getting a just-booted autopilot GUIDED and armed: the retries every flight shares.

A real ArduPilot acknowledges a mode set while it is INITIALISING and then loses it, refuses
to arm until EKF3 uses GPS, and under load has answered "Throttle armed" and at once "Throttle
disarmed". :func:`set_guided` and :func:`arm` retry through all of that on a
:class:`~.flight.FlightContext` until a :class:`~.deadline.Deadline`, each refusal recorded.
"""

from __future__ import annotations

from ..errors import CommandRejected
from .deadline import Deadline
from .flight import FlightContext
from .readiness import arm_backoff, readiness
from .vehicle import RoverMode

__all__ = ["set_guided", "arm", "FINAL", "MODE_CONFIRM_S"]

# A commanded mode must show on a heartbeat within this (service clock: ~3 heartbeats at 1 Hz).
MODE_CONFIRM_S = 3.0
# An arm counts once its heartbeats show it lasting this long (autopilot time): under load real
# Rover has answered "Throttle armed" and at once "Throttle disarmed", and the service waited for
# ever for an armed boat. It is armed again up to _ARM_TRIES times.
_ARM_HOLD_S = 1.5
_ARM_TRIES = 5
_REFUSAL_TEXT_S = 1.0  # the autopilot's reason follows its refusal within this
FINAL = ("UNSUPPORTED", "DENIED")  # refusals that retrying does not change


async def set_guided(ctx: FlightContext, deadline: Deadline) -> None:
    """GUIDED, confirmed by the heartbeat: a mode set while the autopilot is INITIALISING
    is acknowledged and then lost, so it is sent once setup has ended and re-sent if the
    heartbeats do not show it."""
    tries = 0
    while True:
        await ctx.wait_for(lambda s: readiness(s).can_command_mode, deadline.left(),
                           "the autopilot did not finish initialising")
        tries += 1
        err = await ctx.command_mode(RoverMode.GUIDED, "set_guided")
        if err is None and await ctx.until(lambda s: s.guided, MODE_CONFIRM_S):
            return
        if err is not None and (err.result in FINAL or deadline.passed):
            raise err
        if deadline.passed:
            raise CommandRejected("GUIDED", "LOST",
                                  f"acknowledged {tries} times, never shown by a heartbeat")
        ctx.record("mode_retry", to="GUIDED", reason=str(err) if err else
                   f"acknowledged, but the heartbeat shows {ctx.state.mode_name}")
        await ctx.until(lambda s: False, arm_backoff(tries))


async def arm(ctx: FlightContext, deadline: Deadline) -> None:
    """Arm, retried with a back-off while the autopilot refuses (a just-booted one until
    EKF3 uses GPS), at once when its reports say it is ready, until ``deadline``. Each
    refusal is recorded as ``arm_refused`` with the autopilot's own text (ArduPilot sends
    it just after the ACK), and the last one is named when it gives up. An arm whose
    heartbeats do not show it lasting ``_ARM_HOLD_S`` is recorded as ``arm_lost`` and
    made again, up to ``_ARM_TRIES`` times."""
    refusals = lost = 0
    start = ctx.clock.now()
    while True:
        seq = ctx.state.arm_text_seq
        try:
            await ctx.backend.arm()
        except CommandRejected as exc:
            refusals += 1
            text = await _refusal_text(ctx, seq)
            ready = readiness(ctx.state)
            ctx.record("arm_refused", result=exc.result, statustext=text, tries=refusals,
                       waiting_for=list(ready.waiting_for()))
            if exc.result in FINAL or deadline.passed:
                said = f"{text}; " if text else ""
                raise CommandRejected(
                    "ARM", exc.result, f"{said}{refusals} refusal(s) in "
                    f"{ctx.clock.now() - start:.0f} s") from None
            # Wait the back-off, or less if the autopilot now says it is ready.
            left = deadline.left()
            wait = arm_backoff(refusals) if left is None else min(arm_backoff(refusals), left)
            await ctx.until(lambda s, was=ready.can_arm: readiness(s).can_arm and not was, wait)
            continue
        ctx.record("armed", tries=refusals + lost + 1, waited_s=ctx.clock.now() - start)
        if await _arm_holds(ctx):
            return
        lost += 1
        said = ctx.state.statustext
        ctx.record("arm_lost", statustext=said, tries=lost)
        if lost >= _ARM_TRIES or deadline.passed:
            raise CommandRejected("ARM", "LOST", f"the arm did not hold {lost} time(s); "
                                  f"last said: {said}")


async def _arm_holds(ctx: FlightContext) -> bool:
    """Whether the heartbeats show the boat armed, and still armed ``_ARM_HOLD_S`` later."""
    if not await ctx.until(lambda s: s.armed, MODE_CONFIRM_S):
        return False
    return not await ctx.until(lambda s: not s.armed, _ARM_HOLD_S)


async def _refusal_text(ctx: FlightContext, seq: int) -> str | None:
    """The PreArm:/Arm: text sent since ``seq``, waiting a moment for it (ArduPilot sends
    the COMMAND_ACK first, the mock the text first)."""
    await ctx.until(lambda s: s.arm_text_seq > seq, _REFUSAL_TEXT_S)
    s = ctx.state
    return s.arm_text if s.arm_text_seq > seq else None
