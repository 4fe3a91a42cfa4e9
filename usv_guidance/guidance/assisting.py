"""AUTO-assist on a live link: watch the autopilot fly its own mission in AUTO, steer only
around what blocks the stretch ahead, hand back at the right item.

:func:`assist_mission` is one mission, run by :meth:`GuidanceService.assist
<usv_guidance.guidance.service.GuidanceService.assist>` under the same loops, supervisor and
logs as a GUIDED mission. The decisions are :mod:`.assist`'s (pure); the safety rules
:mod:`.supervisor`'s (``WATCHING`` while AUTO flies, ``FLYING`` while the service steers).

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
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import CommandRejected, ConfigError
from ..planner.factory import make_planner
from ..planner.interface import Planner
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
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
from .events import obstacle_shapes
from .pacing import StepPacer
from .readiness import arm_backoff, readiness
from .setpoint import geofence
from .vehicle import RoverMode, VehicleState

# Obstacles already in the autopilot's frame, or missions (files) whose obstacles are moved there
Extra = Obstacles | Sequence[Mission]
# The service is typed Any here: this module is its friend (it drives the service's loops and
# records), and importing it back would make a cycle.
GuidanceService = Any

__all__ = ["assist_mission"]

_COMPLETE_TEXT = "Mission Complete"
_POLL_S = 0.2
_CONFIRM_S = 3.0  # armed and AUTO shown by a heartbeat within this (service clock)


class _Assist:
    def __init__(self, svc: GuidanceService, rules: AssistRules, obstacles: Extra,
                 pcfg: Any) -> None:
        self.svc = svc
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
        svc = self.svc
        origin = await svc._origin()
        items = await svc.backend.download_mission()
        self.track = track_from_items(items, origin)
        self.reload = False
        if not len(self.track):
            raise CommandRejected("mission download", "EMPTY", "the autopilot holds no waypoints")
        svc.report.legs = len(self.track)
        svc._record("mission_downloaded", legs=len(self.track), items=len(items),
                    goals=self.track.points, seqs=self.track.seqs)

    # ------------------------------------------------------------------ the flight
    async def run(self, *, arm: bool, auto: bool) -> None:
        svc, cfg = self.svc, self.svc.config
        await svc._link_up()
        fence = await svc._download_fence()
        extra = await self._in_frame()
        obstacles = extra.merged(fence.exclusions) if len(fence.exclusions) else extra
        svc._obstacles, svc._geofence = obstacles, geofence(fence, cfg)
        await self.download()
        await self._armed_in_auto(arm, auto)
        await svc._wait_for(lambda s: s.armed and s.mode == RoverMode.AUTO, cfg.ready_timeout_s,
                            "the boat was not armed and in AUTO in time")
        svc._start_time = svc.clock.now()
        await svc._feed(sv.AssistStarted())
        svc._record("assist_start", legs=len(self.track), obstacles=len(obstacles),
                    margin_m=self.rules.margin_m, obstacle_shapes=obstacle_shapes(obstacles))
        svc._say(f"usv-guidance: assisting AUTO, {len(obstacles)} obstacle(s)")
        while svc.supervisor.flying:
            if self.complete:
                await svc._feed(sv.MissionCompleted(len(self.track),
                                                    svc.clock.now() - svc._start_time))
                break
            if self.reload:
                await self.download()
            s = svc.backend.state
            blocked = self._blocked(s) if svc.supervisor.phase is sv.Phase.WATCHING else None
            if blocked is not None:
                await self.steer(blocked)
                continue
            await self._next_change()
        svc.report.legs_reached = self._passed(svc.backend.state)

    async def _in_frame(self) -> Obstacles:
        """The extra obstacles in the autopilot's frame: a file's, with its ``origin``, moved
        there through lat/lon. Rover's EKF origin is where GPS first fixed, not the file's
        origin nor even home: on the real SITL the boat drifted 5 m during boot, and obstacles
        taken as relative to the EKF origin were 5 m off (1.2 m of hull clearance left)."""
        if isinstance(self.extra, Obstacles):
            return self.extra
        origin = await self.svc._origin()
        out = Obstacles()
        for m in self.extra:
            out = out.merged(m.in_frame(origin).obstacles)
        return out

    async def _armed_in_auto(self, arm: bool, auto: bool) -> None:
        """Arm (``arm``) and select AUTO (``auto``), both once the EKF has an absolute
        position, until the heartbeat shows both. On the real SITL, Rover 4.7 acknowledged an
        arm before its EKF used GPS and disarmed at once ("Throttle armed", "Throttle
        disarmed"), and refused AUTO (FAILED) until the EKF had a position."""
        svc = self.svc
        deadline = svc._deadline(svc._boot_timeout())
        while (arm or auto) and not (svc.backend.state.armed
                                     and svc.backend.state.mode == RoverMode.AUTO):
            await self._positioned(deadline)
            if arm and not svc.backend.state.armed:
                await svc._arm(deadline)
            if auto and svc.backend.state.mode != RoverMode.AUTO:
                await self._select_auto(deadline)
            if await svc._until(lambda s: s.armed and s.mode == RoverMode.AUTO, _CONFIRM_S):
                return
            if svc.clock.now() >= deadline:
                raise CommandRejected("assist", "NOT_READY", "not armed and in AUTO in time")
            svc._record("mode_retry", to="AUTO", reason="not armed and in AUTO on the heartbeat")

    async def _positioned(self, deadline: float) -> None:
        svc = self.svc
        left = 0.0 if math.isinf(deadline) else max(deadline - svc.clock.now(), 1e-3)
        await svc._wait_for(lambda s: readiness(s).position and readiness(s).can_command_mode,
                            left, "the autopilot's EKF has no absolute position")

    async def _select_auto(self, deadline: float) -> None:
        """AUTO, retried with the arming back-off while Rover refuses it."""
        svc = self.svc
        tries = 0
        while True:
            await self._positioned(deadline)
            tries += 1
            err = await svc._command_mode(RoverMode.AUTO, "assist")
            if err is None:
                return
            if err.result in ("UNSUPPORTED", "DENIED") or svc.clock.now() >= deadline:
                raise err
            svc._record("mode_retry", to="AUTO", reason=str(err))
            await svc._until(lambda s: False, arm_backoff(tries))

    def _blocked(self, s: VehicleState) -> Blocked | None:
        m = s.mission
        if s.position_ned is None or m is None or s.mode != RoverMode.AUTO or m.state != 3:
            return None  # 3: MISSION_STATE_ACTIVE
        return assess(self.track, s.position_ned, m.seq, s.speed_m_s, self.svc._obstacles,
                      self.rules)

    def _passed(self, s: VehicleState) -> int:
        if self.complete:
            return len(self.track)
        m = s.mission
        return 0 if m is None else sum(1 for q in self.track.seqs if q < m.seq)

    async def _next_change(self) -> None:
        svc = self.svc
        svc._position.clear()
        tasks = [asyncio.ensure_future(svc._position.wait()),
                 asyncio.ensure_future(svc.clock.sleep(_POLL_S))]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                t.cancel()

    # ------------------------------------------------------------------ steering
    async def steer(self, b: Blocked) -> None:
        if await self._take_over(b):
            assert b.rejoin is not None and b.handback is not None
            await self._steer(b.rejoin, b.handback, b.obstacle)

    async def _take_over(self, b: Blocked) -> bool:
        """The take-over's records and GUIDED; False when it could not be made."""
        svc = self.svc
        if b.rejoin is None or b.handback is None:
            svc._record("assist_blocked_end", waypoint=b.waypoint, obstacle=b.obstacle,
                        action="HOLD")
            await svc._command_mode(RoverMode.HOLD, "assist")
            await svc._feed(sv.Faulted("nothing clear beyond the obstacle to the mission's end"))
            return False
        self.takeovers += 1
        svc._record("assist_takeover", waypoint=b.waypoint, obstacle=b.obstacle,
                    distance_m=b.distance_m, clearance_m=b.clearance_m, rejoin=b.rejoin,
                    handback=b.handback, skipped=b.skipped)
        svc._say(f"assist: takeover WP{b.waypoint}, obstacle {b.obstacle} "
                 f"{b.distance_m:.0f} m ahead")
        for seq in b.skipped:
            if seq not in self.skipped:
                self.skipped.add(seq)
                svc._record("assist_skip", waypoint=seq, obstacle=b.obstacle)
        await svc._feed(sv.TakeOver())
        svc._speed_sent = svc._speed_want = None  # GUIDED starts at its default speed
        err = await svc._command_mode(RoverMode.GUIDED, "assist")
        if err is not None:
            await svc._feed(sv.Faulted(f"GUIDED refused: {err}"))
            return False
        return True

    async def _steer(self, goal: np.ndarray, handback: int, obstacle: int) -> None:
        """The planner toward ``goal`` until AUTO can resume at ``handback``: as soon as the
        boat is past the ``obstacle`` it took over for (and any met since) and the stretch
        AUTO would drive is clear (:func:`.assist.clear_ahead`), not only at the goal."""
        svc = self.svc
        blocking = {obstacle}
        started = svc.clock.now()
        tol = max(float(self.pcfg.goal_tolerance_m), 2.0)
        need = self.rules.margin_m + self.rules.clear_extra_m
        bends = await self._detour(svc.backend.state.position_ned, goal)
        bend = 0
        try:
            planner: Planner = make_planner(svc.planner_name, self.pcfg, svc._obstacles,
                                            bends[0], seed=svc.seed)
        except ValueError as exc:
            raise ConfigError("<service>", "planner", str(exc)) from None
        pacer = StepPacer(float(self.pcfg.step_m))
        while svc.supervisor.phase in (sv.Phase.FLYING, sv.Phase.STALE, sv.Phase.STALE_HELD):
            await self._next_change()
            s = svc.backend.state
            if s.position_ned is None or not svc.streaming:
                continue
            pos = s.position_ned
            if clear_ahead(self.track, pos, handback, s.speed_m_s, svc._obstacles, self.rules,
                           tuple(blocking)):
                await self.hand_back(handback, started)
                return
            if float(np.hypot(*(goal - pos))) <= tol:  # at the rejoin point, still blocked
                nb = assess(self.track, pos, handback, s.speed_m_s, svc._obstacles, self.rules)
                if nb is None or nb.rejoin is None or nb.handback is None:
                    await self.hand_back(handback, started)
                    return
                goal, handback = nb.rejoin, nb.handback
                blocking.add(nb.obstacle)
                bends, bend = await self._detour(pos, goal), 0
                planner.set_goal(bends[0])
                pacer.now()
            nxt = next_bend(bends, bend, pos, svc._obstacles, need, tol)
            if nxt != bend:
                bend = nxt
                planner.set_goal(bends[bend])
                pacer.now()  # steer for the new bend at once
            if pacer.due(pos, svc.clock.now(), svc._speed_cmd):
                await svc.plan_step(planner, s, bends[bend], handback, self.pcfg)
        self.guided_s += svc.clock.now() - started

    async def _detour(self, pos: np.ndarray | None, goal: np.ndarray) -> np.ndarray:
        """:func:`.assist.detour` from ``pos`` to ``goal``; on a chart off the loop (a search
        there takes tens of ms)."""
        if pos is None:
            return np.asarray(goal, dtype=float).reshape(1, 2)
        obstacles = self.svc._obstacles
        if self._graph is None or self._graph.obstacles is not obstacles:
            # a little over the hand-back's clearance, so the bends pass the hand-back test
            self._graph = VisibilityGraph(
                obstacles, self.rules.margin_m + self.rules.clear_extra_m + 1.0, sides=16)
        if obstacles.indexed:
            return await asyncio.to_thread(detour, self._graph, pos, goal)
        return detour(self._graph, pos, goal)

    async def hand_back(self, seq: int, started: float) -> None:
        svc = self.svc
        await svc._feed(sv.HandedBack())
        try:
            how = await svc.backend.set_current(seq)
        except CommandRejected as exc:
            await svc._feed(sv.Faulted(f"setting item {seq} failed: {exc}"))
            return
        err = await svc._command_mode(RoverMode.AUTO, "assist")
        self.guided_s += svc.clock.now() - started
        if err is not None:
            await svc._feed(sv.Faulted(f"AUTO refused: {err}"))
            return
        speed = self.track.speed_for(seq)
        if speed is not None:
            try:
                await svc.backend.set_speed(speed)
            except CommandRejected as exc:
                svc._record("assist_speed_failed", speed_m_s=speed, reason=str(exc))
        self.handbacks += 1
        svc._record("assist_handback", item=seq, method=how, speed_m_s=speed)
        svc._say(f"assist: handback, AUTO at item {seq}")

    def summary(self) -> dict[str, Any]:
        total = self.svc.clock.now() - self.svc._start_time if self.svc._start_time else 0.0
        return {"takeovers": self.takeovers, "handbacks": self.handbacks,
                "guided_s": round(self.guided_s, 2), "duration_s": round(total, 2),
                "guided_share": round(self.guided_s / total, 3) if total > 0 else 0.0,
                "skipped": sorted(self.skipped)}


async def assist_mission(svc: GuidanceService, *, rules: AssistRules, obstacles: Extra,
                         arm: bool, auto: bool, planner_config: PlannerConfig) -> None:
    """Assist the autopilot's current mission to its end (see the module docstring); the
    figures go to ``svc.report.assist``."""
    a = _Assist(svc, rules, obstacles, planner_config)
    backend = svc.backend
    previous = backend.on_change

    def on_change(changed: frozenset[str], state: VehicleState) -> None:
        if previous is not None:
            previous(changed, state)
        a.note(changed, state)

    backend.on_change = on_change
    try:
        await a.run(arm=arm, auto=auto)
    finally:
        backend.on_change = previous
        svc.report.assist = a.summary()
