"""A GUIDED mission: the service's planner steers the boat through the mission's goals.

:func:`fly_mission` is one mission on a :class:`~.flight.FlightContext`: it links up, moves
the mission into the autopilot's frame (its own EKF origin, waited for even when the mission
is local: setpoints are relative to it), downloads the fence, reads the charts, selects
GUIDED and arms when asked (else waits up to ``ready_timeout_s`` for the operator to), then
runs one planner step each time the boat has covered the planner's ``step_m``
(:class:`~.pacing.StepPacer`) and turns it into the streamed setpoint. A leg without progress
for ``leg_no_progress_s`` fails the mission. :func:`autopilot_mission` is the mission the
autopilot holds, downloaded once the operator selects GUIDED.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass

import numpy as np

from ..errors import CommandRejected, ConfigError
from ..mavlink.codec import mavlink
from ..planner.fence import Fence
from ..planner.interface import Planner
from ..planner.obstacles import Obstacles
from ..planner.settings import PlannerConfig
from ..scenario.charts import chart_land
from ..scenario.mission import Mission, goals_from_items
from . import supervisor as sv
from .clearance import ClearanceWatch
from .deadline import Deadline, limit
from .events import obstacle_shapes
from .flight import FlightContext
from .pacing import StepPacer
from .startup import arm as arm_boat
from .startup import set_guided as select_guided

__all__ = ["fly_mission", "autopilot_mission"]


async def fly_mission(ctx: FlightContext, mission: Mission, *, arm: bool, set_guided: bool,
                      planner_config: PlannerConfig) -> None:
    """Fly ``mission`` to its end (see the module docstring)."""
    cfg = ctx.config
    await ctx.link_up()
    mission = await _prepare(ctx, mission)
    ctx.report.legs = len(mission.goals)
    deadline = Deadline.after(ctx.clock, ctx.boot_limit())
    if set_guided and not ctx.state.guided:
        await select_guided(ctx, deadline)
    if arm and not ctx.state.armed:
        await arm_boat(ctx, deadline)
    await ctx.wait_for(lambda s: sv.is_ready(s.guided, s.armed), limit(cfg.ready_timeout_s),
                       "the boat was not GUIDED and armed in time")
    planner = ctx.new_planner(planner_config, mission.goals[0], avoid_traffic=True)
    ctx.started()
    await ctx.feed(sv.MissionStarted())
    ctx.record("mission_start", mission=mission.name, legs=len(mission.goals),
               planner=ctx.planner_name, goals=mission.goals, obstacles=len(ctx.obstacles),
               obstacle_shapes=obstacle_shapes(ctx.obstacles))
    ctx.say(f"usv-guidance: mission {mission.name}, {len(mission.goals)} leg(s)")
    await _ticks(ctx, planner, mission, planner_config)


async def autopilot_mission(ctx: FlightContext) -> Mission:
    """The autopilot's own mission, once the operator selects GUIDED with one loaded."""
    if not ctx.config.start_on_guided:
        raise ConfigError("<service>", "mission",
                          "no mission given and service.start_on_guided is false")
    await ctx.link_up()
    ctx.record("waiting", reason="select GUIDED with a mission loaded")
    await ctx.wait_for(lambda s: s.guided, None, "")
    origin = await ctx.origin()
    items = await ctx.backend.download_mission()
    goals = goals_from_items(items, origin)
    if not len(goals):
        raise CommandRejected("mission download", "EMPTY", "the autopilot holds no waypoints")
    ctx.record("mission_downloaded", legs=len(goals), goals=goals)
    return Mission("autopilot", goals, source="autopilot")


async def _prepare(ctx: FlightContext, mission: Mission) -> Mission:
    """The mission in the autopilot's frame; its obstacles, the fence's and the charts' land
    made the map."""
    cfg = ctx.config
    await ctx.origin()
    if mission.origin is not None:
        mission = mission.in_frame(await ctx.origin())
    obstacles = mission.obstacles
    fence = Fence(Obstacles())
    if cfg.use_autopilot_fence:
        fence = await ctx.download_fence()
        obstacles = obstacles.merged(fence.exclusions) if len(fence.exclusions) else obstacles
    if cfg.charts:  # read and cut off the loop: a large chart takes seconds
        boat = ctx.state.position_ned
        around = mission.goals if boat is None else np.vstack([boat, mission.goals])
        land = await asyncio.to_thread(chart_land, cfg.charts, await ctx.origin(), around,
                                       cfg.chart_margin_m, ctx.depth)
        obstacles = obstacles.merged(Obstacles(polygons=tuple(land)))
    ctx.set_map(obstacles, fence)
    return mission


async def _ticks(ctx: FlightContext, planner: Planner, mission: Mission,
                 pcfg: PlannerConfig) -> None:
    """One planner step each time the boat has covered the planner's ``step_m``, at once when
    it is within the goal tolerance."""
    tolerance = float(pcfg.goal_tolerance_m)
    pacer = StepPacer(float(pcfg.step_m))
    leg = 0
    # Plan first on a position received after the mission started: the one held over from
    # the start-up sequence (GUIDED, arming) is up to a telemetry interval old, and a tick
    # planned from it would send its setpoint that late after the fix it steers from.
    ctx.skip_positions()
    last_seq = ctx.state.position_seq
    progress = _LegProgress(float(ctx.config.leg_no_progress_s))
    watch = ClearanceWatch(ctx.obstacles, float(ctx.config.hull_radius_m),
                           float(ctx.config.obstacle_margin_m))
    while True:
        await ctx.next_position()
        if not ctx.supervisor.flying:
            return
        s = ctx.state
        if s.position_seq == last_seq or s.position_ned is None or not ctx.streaming:
            continue
        last_seq = s.position_seq
        pos = s.position_ned
        _watch_clearance(ctx, watch, pos)
        distance = float(np.hypot(*(mission.goals[leg] - pos)))
        if progress.stalled(distance, s.time_boot_s):
            # A goal nobody can reach (a vessel moored on it, a closed bay) must not keep
            # the boat circling for ever: the leg fails and the boat holds.
            ctx.record("no_progress", leg=leg + 1, closest_m=round(progress.best, 1),
                       for_s=progress.limit_s)
            await ctx.feed(sv.Faulted(
                f"no progress toward leg {leg + 1} for {progress.limit_s:.0f} s "
                f"(closest {progress.best:.1f} m)"))
            return
        near_goal = distance <= tolerance
        if not pacer.due(pos, ctx.clock.now(), ctx.speed_cmd, near_goal):
            continue
        step = await ctx.plan_step(planner, s, mission.goals[leg], leg, pcfg)
        if step.reached:
            leg += 1
            ctx.report.legs_reached = leg
            ctx.record("leg_reached", leg=leg, of=len(mission.goals))
            if leg >= len(mission.goals):
                seen = watch.summary()
                fails = watch.fails(bool(ctx.config.fail_under_margin))
                await ctx.feed(sv.MissionCompleted(leg, ctx.elapsed(), seen if fails else None,
                                                   None if fails else seen))
                return
            planner.set_goal(mission.goals[leg])
            pacer.now()  # plan the next leg at once
            progress = _LegProgress(progress.limit_s)


def _watch_clearance(ctx: FlightContext, watch: ClearanceWatch, pos: np.ndarray) -> None:
    """Record and say each entry into the margin or onto an obstacle (and each way out)."""
    change = watch.observe(pos)
    if change is None:
        return
    ctx.record("clearance", zone=change.zone, clearance_m=round(change.clearance_m, 2),
               at=change.position, closest_m=round(watch.closest_m, 2))
    if change.zone == "contact":
        ctx.say(f"usv-guidance: CONTACT, {change.clearance_m:.1f} m from an obstacle",
                mavlink.MAV_SEVERITY_CRITICAL)
    elif change.zone == "under_margin":
        ctx.say(f"usv-guidance: {change.clearance_m:.1f} m from an obstacle, under the "
                f"{watch.margin_m:g} m margin", mavlink.MAV_SEVERITY_WARNING)


@dataclass
class _LegProgress:
    """Whether a leg still makes progress: a new closest approach to its goal (by more than
    a metre) within ``limit_s`` of autopilot time. Escape detours may lead away for a while;
    the limit is long enough for them (1.2 km at cruise by default)."""

    limit_s: float
    best: float = math.inf
    since: float | None = None

    def stalled(self, distance: float, t: float | None) -> bool:
        if self.limit_s <= 0.0 or t is None:
            return False
        if self.since is None or distance < self.best - 1.0:
            self.best, self.since = distance, t
            return False
        return t - self.since > self.limit_s
