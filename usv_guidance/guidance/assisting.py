"""AUTO-assist on a live link: watch the autopilot fly its own mission in AUTO, steer only
around what blocks the stretch ahead, hand back at the right item.

:func:`assist_mission` is one flight on a :class:`~.flight.FlightContext`, a peer of the
GUIDED mission (:mod:`.mission_flight`) under the same loops, supervisor and logs (run by
:meth:`GuidanceService.assist <usv_guidance.guidance.service.GuidanceService.assist>`). The
decisions are :mod:`.assist`'s (pure); the safety rules :mod:`.supervisor`'s (``WATCHING``
while AUTO flies, ``FLYING`` while the service steers).

* Start: the mission (and fence) downloaded, the boat armed and in AUTO (``arm`` / ``auto``
  do it, else the operator does); ``AssistStarted``.
* Watching: no setpoints. MISSION_CURRENT gives the item AUTO drives to (MISSION_ITEM_REACHED
  is not enough: Rover reports only a DO item's number when one follows a waypoint). A new
  MISSION_CURRENT total or "Flight plan received" downloads the mission again. On each
  position the stretch ahead is assessed; blocked: the event ``assist_takeover`` (waypoint,
  obstacle, distance), ``assist_skip`` per waypoint passed over, GUIDED, the planner toward
  the rejoin point.
* Steering: the planner's setpoints, as in a GUIDED mission. Once AUTO resumed at the hand-back
  item keeps its margin over the look-ahead (or the rejoin point is reached and the track
  beyond is clear): the item is set current (DO_SET_MISSION_CURRENT, else
  MISSION_SET_CURRENT), AUTO selected, and the mission's DO_CHANGE_SPEED speed sent again (AUTO
  forgets it on every entry); the event ``assist_handback``.
* The end: MISSION_CURRENT's state COMPLETE (or "Mission Complete"): ``reached``; setting an
  item after that does not restart Rover, so nothing is handed back then.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import CommandRejected
from ..planner.obstacles import Obstacles
from ..planner.visibility import VisibilityGraph
from ..scenario.mission import Mission
from . import supervisor as sv
from .assist import (
    AssistRules,
    Blocked,
    Track,
    assess,
    clear_ahead,
    detour,
    next_bend,
    track_from_items,
)
from .deadline import Deadline, limit
from .events import obstacle_shapes
from .flight import FlightContext
from .pacing import StepPacer
from .readiness import arm_backoff, readiness
from .startup import FINAL
from .startup import arm as arm_boat
from .vehicle import RoverMode, VehicleState

# Obstacles already in the autopilot's frame, or missions (files) whose obstacles are moved there
Extra = Obstacles | Sequence[Mission]

__all__ = ["assist_mission"]

_COMPLETE_TEXT = "Mission Complete"
_POLL_S = 0.2
_CONFIRM_S = 3.0  # armed and AUTO shown by a heartbeat within this (service clock)


class _Assist:
    def __init__(self, ctx: FlightContext, rules: AssistRules, obstacles: Extra,
                 pcfg: Any) -> None:
        self.ctx = ctx
        self.rules = rules
        self.extra = obstacles
        self.pcfg = pcfg
        self.track = Track((), np.zeros((0, 2)), (), 0)
        self.reload = False
        self.complete = False
        self.takeovers = self.handbacks = 0
        self.guided_s = 0.0
        self.skipped: set[int] = set()
        self._graph: VisibilityGraph | None = None  # the detours' graph, once per obstacle set

    # ------------------------------------------------------------------ watching the link
    def note(self, changed: frozenset[str], state: VehicleState) -> None:
        if "mission_changed" in changed:
            self.reload = True
        m = state.mission
        if (m is not None and m.complete) or (
                "statustext" in changed and state.statustext == _COMPLETE_TEXT):
            self.complete = True

    async def download(self) -> None:
        ctx = self.ctx
        origin = await ctx.origin()
        items = await ctx.backend.download_mission()
        self.track = track_from_items(items, origin)
        self.reload = False
        if not len(self.track):
            raise CommandRejected("mission download", "EMPTY", "the autopilot holds no waypoints")
        ctx.report.legs = len(self.track)
        ctx.record("mission_downloaded", legs=len(self.track), items=len(items),
                   goals=self.track.points, seqs=self.track.seqs)

    # ------------------------------------------------------------------ the flight
    async def run(self, *, arm: bool, auto: bool) -> None:
        ctx = self.ctx
        await ctx.link_up()
        fence = await ctx.download_fence()
        extra = await self._in_frame()
        obstacles = extra.merged(fence.exclusions) if len(fence.exclusions) else extra
        ctx.set_map(obstacles, fence)
        await self.download()
        await self._armed_in_auto(arm, auto)
        await ctx.wait_for(lambda s: s.armed and s.mode == RoverMode.AUTO,
                           limit(ctx.config.ready_timeout_s),
                           "the boat was not armed and in AUTO in time")
        ctx.started()
        await ctx.feed(sv.AssistStarted())
        ctx.record("assist_start", legs=len(self.track), obstacles=len(obstacles),
                   margin_m=self.rules.margin_m, obstacle_shapes=obstacle_shapes(obstacles))
        ctx.say(f"usv-guidance: assisting AUTO, {len(obstacles)} obstacle(s)")
        while ctx.supervisor.flying:
            if self.complete:
                await ctx.feed(sv.MissionCompleted(len(self.track), ctx.elapsed()))
                break
            if self.reload:
                await self.download()
            s = ctx.state
            blocked = self._blocked(s) if ctx.supervisor.phase is sv.Phase.WATCHING else None
            if blocked is not None:
                await self.steer(blocked)
                continue
            await self._next_change()
        ctx.report.legs_reached = self._passed(ctx.state)

    async def _in_frame(self) -> Obstacles:
        """The extra obstacles in the autopilot's frame: a file's, with its ``origin``, moved
        there through lat/lon. Rover's EKF origin is where GPS first fixed, not the file's
        origin nor even home: on the real SITL the boat drifted 5 m during boot, and obstacles
        taken as relative to the EKF origin were 5 m off (1.2 m of hull clearance left)."""
        if isinstance(self.extra, Obstacles):
            return self.extra
        origin = await self.ctx.origin()
        out = Obstacles()
        for m in self.extra:
            out = out.merged(m.in_frame(origin).obstacles)
        return out

    async def _armed_in_auto(self, arm: bool, auto: bool) -> None:
        """Arm (``arm``) and select AUTO (``auto``), both once the EKF has an absolute
        position, until the heartbeat shows both. On the real SITL, Rover 4.7 acknowledged an
        arm before its EKF used GPS and disarmed at once ("Throttle armed", "Throttle
        disarmed"), and refused AUTO (FAILED) until the EKF had a position."""
        ctx = self.ctx
        deadline = Deadline.after(ctx.clock, ctx.boot_limit())
        while (arm or auto) and not (ctx.state.armed and ctx.state.mode == RoverMode.AUTO):
            await self._positioned(deadline)
            if arm and not ctx.state.armed:
                await arm_boat(ctx, deadline)
            if auto and ctx.state.mode != RoverMode.AUTO:
                await self._select_auto(deadline)
            if await ctx.until(lambda s: s.armed and s.mode == RoverMode.AUTO, _CONFIRM_S):
                return
            if deadline.passed:
                raise CommandRejected("assist", "NOT_READY", "not armed and in AUTO in time")
            ctx.record("mode_retry", to="AUTO", reason="not armed and in AUTO on the heartbeat")

    async def _positioned(self, deadline: Deadline) -> None:
        await self.ctx.wait_for(
            lambda s: readiness(s).position and readiness(s).can_command_mode, deadline.left(),
            "the autopilot's EKF has no absolute position")

    async def _select_auto(self, deadline: Deadline) -> None:
        """AUTO, retried with the arming back-off while Rover refuses it."""
        ctx = self.ctx
        tries = 0
        while True:
            await self._positioned(deadline)
            tries += 1
            err = await ctx.command_mode(RoverMode.AUTO, "assist")
            if err is None:
                return
            if err.result in FINAL or deadline.passed:
                raise err
            ctx.record("mode_retry", to="AUTO", reason=str(err))
            await ctx.until(lambda s: False, arm_backoff(tries))

    def _blocked(self, s: VehicleState) -> Blocked | None:
        m = s.mission
        if s.position_ned is None or m is None or s.mode != RoverMode.AUTO or m.state != 3:
            return None  # 3: MISSION_STATE_ACTIVE
        return assess(self.track, s.position_ned, m.seq, s.speed_m_s, self.ctx.obstacles,
                      self.rules)

    def _passed(self, s: VehicleState) -> int:
        if self.complete:
            return len(self.track)
        m = s.mission
        return 0 if m is None else sum(1 for q in self.track.seqs if q < m.seq)

    async def _next_change(self) -> None:
        self.ctx.skip_positions()
        await self.ctx.next_position(_POLL_S)

    # ------------------------------------------------------------------ steering
    async def steer(self, b: Blocked) -> None:
        if await self._take_over(b):
            assert b.rejoin is not None and b.handback is not None
            await self._steer(b.rejoin, b.handback, b.obstacle)

    async def _take_over(self, b: Blocked) -> bool:
        """The take-over's records and GUIDED; False when it could not be made."""
        ctx = self.ctx
        if b.rejoin is None or b.handback is None:
            ctx.record("assist_blocked_end", waypoint=b.waypoint, obstacle=b.obstacle,
                       action="HOLD")
            await ctx.command_mode(RoverMode.HOLD, "assist")
            await ctx.feed(sv.Faulted("nothing clear beyond the obstacle to the mission's end"))
            return False
        self.takeovers += 1
        ctx.record("assist_takeover", waypoint=b.waypoint, obstacle=b.obstacle,
                   distance_m=b.distance_m, clearance_m=b.clearance_m, rejoin=b.rejoin,
                   handback=b.handback, skipped=b.skipped)
        ctx.say(f"assist: takeover WP{b.waypoint}, obstacle {b.obstacle} "
                f"{b.distance_m:.0f} m ahead")
        for seq in b.skipped:
            if seq not in self.skipped:
                self.skipped.add(seq)
                ctx.record("assist_skip", waypoint=seq, obstacle=b.obstacle)
        await ctx.feed(sv.TakeOver())
        ctx.forget_speed()  # GUIDED starts at its default speed
        err = await ctx.command_mode(RoverMode.GUIDED, "assist")
        if err is not None:
            await ctx.feed(sv.Faulted(f"GUIDED refused: {err}"))
            return False
        return True

    async def _steer(self, goal: np.ndarray, handback: int, obstacle: int) -> None:
        """The planner toward ``goal`` until AUTO can resume at ``handback``: as soon as the
        boat is past the ``obstacle`` it took over for (and any met since) and the stretch
        AUTO would drive is clear (:func:`.assist.clear_ahead`), not only at the goal."""
        ctx = self.ctx
        blocking = {obstacle}
        started = ctx.clock.now()
        tol = max(float(self.pcfg.goal_tolerance_m), 2.0)
        need = self.rules.margin_m + self.rules.clear_extra_m
        bends = await self._detour(ctx.state.position_ned, goal)
        bend = 0
        planner = ctx.new_planner(self.pcfg, bends[0])
        pacer = StepPacer(float(self.pcfg.step_m))
        while ctx.supervisor.phase in (sv.Phase.FLYING, sv.Phase.STALE, sv.Phase.STALE_HELD):
            await self._next_change()
            s = ctx.state
            if s.position_ned is None or not ctx.streaming:
                continue
            pos = s.position_ned
            if clear_ahead(self.track, pos, handback, s.speed_m_s, ctx.obstacles, self.rules,
                           tuple(blocking)):
                await self.hand_back(handback, started)
                return
            if float(np.hypot(*(goal - pos))) <= tol:  # at the rejoin point, still blocked
                nb = assess(self.track, pos, handback, s.speed_m_s, ctx.obstacles, self.rules)
                if nb is None or nb.rejoin is None or nb.handback is None:
                    await self.hand_back(handback, started)
                    return
                goal, handback = nb.rejoin, nb.handback
                blocking.add(nb.obstacle)
                bends, bend = await self._detour(pos, goal), 0
                planner.set_goal(bends[0])
                pacer.now()
            nxt = next_bend(bends, bend, pos, ctx.obstacles, need, tol)
            if nxt != bend:
                bend = nxt
                planner.set_goal(bends[bend])
                pacer.now()  # steer for the new bend at once
            if pacer.due(pos, ctx.clock.now(), ctx.speed_cmd):
                await ctx.plan_step(planner, s, bends[bend], handback, self.pcfg)
        self.guided_s += ctx.clock.now() - started

    async def _detour(self, pos: np.ndarray | None, goal: np.ndarray) -> np.ndarray:
        """:func:`.assist.detour` from ``pos`` to ``goal``; on a chart off the loop (a search
        there takes tens of ms)."""
        if pos is None:
            return np.asarray(goal, dtype=float).reshape(1, 2)
        obstacles = self.ctx.obstacles
        if self._graph is None or self._graph.obstacles is not obstacles:
            # a little over the hand-back's clearance, so the bends pass the hand-back test
            self._graph = VisibilityGraph(
                obstacles, self.rules.margin_m + self.rules.clear_extra_m + 1.0, sides=16)
        if obstacles.indexed:
            return await asyncio.to_thread(detour, self._graph, pos, goal)
        return detour(self._graph, pos, goal)

    async def hand_back(self, seq: int, started: float) -> None:
        ctx = self.ctx
        await ctx.feed(sv.HandedBack())
        try:
            how = await ctx.backend.set_current(seq)
        except CommandRejected as exc:
            await ctx.feed(sv.Faulted(f"setting item {seq} failed: {exc}"))
            return
        err = await ctx.command_mode(RoverMode.AUTO, "assist")
        self.guided_s += ctx.clock.now() - started
        if err is not None:
            await ctx.feed(sv.Faulted(f"AUTO refused: {err}"))
            return
        speed = self.track.speed_for(seq)
        if speed is not None:
            try:
                await ctx.backend.set_speed(speed)
            except CommandRejected as exc:
                ctx.record("assist_speed_failed", speed_m_s=speed, reason=str(exc))
        self.handbacks += 1
        ctx.record("assist_handback", item=seq, method=how, speed_m_s=speed)
        ctx.say(f"assist: handback, AUTO at item {seq}")

    def summary(self) -> dict[str, Any]:
        total = self.ctx.elapsed()
        return {"takeovers": self.takeovers, "handbacks": self.handbacks,
                "guided_s": round(self.guided_s, 2), "duration_s": round(total, 2),
                "guided_share": round(self.guided_s / total, 3) if total > 0 else 0.0,
                "skipped": sorted(self.skipped)}


async def assist_mission(ctx: FlightContext, *, rules: AssistRules, obstacles: Extra,
                         arm: bool, auto: bool, planner_config: Any) -> None:
    """Assist the autopilot's current mission to its end (see the module docstring); the
    figures go to ``ctx.report.assist``."""
    a = _Assist(ctx, rules, obstacles, planner_config)
    try:
        with ctx.watch(a.note):
            await a.run(arm=arm, auto=auto)
    finally:
        ctx.report.assist = a.summary()
