"""Planners that share the water: any planner of ``make_planner``, wrapped to avoid moving vessels.

Both wrappers compose a planner made by ``make_planner`` (its ``step`` gives the desired,
static-obstacle-aware direction toward the goal) and never edit it; both keep every step clear
of the static obstacles (``Obstacles.segment_clearance``) and, given a ``fence``, inside it,
falling back to the base planner's own direction when nothing else is free.

* :class:`ColregsPlanner` reads the rules (:mod:`.colregs`). Each vessel's predicted positions
  over the encounter horizon are moving repulsive obstacles: circles of radius ``min_cpa_m / 2``
  around where the vessel will be at each future time, against where own ship would be on a
  candidate direction at that time, until own ship would reach its goal: the leg ends there
  (HOLD, or the next leg, planned afresh). Sailed on past it over the whole horizon, every
  course to a goal short of a vessel (one lying 55 m beyond it) was a collision course, and the
  boat circled the vessel instead of finishing the leg. CPA and TCPA, which start and end
  encounters, are likewise those before the goal. While an encounter is active, the rule's
  action biases the choice: no alteration to port of the course held when a rule 14 / 15 / 17
  encounter began (a starboard alteration), the other vessel passed port to port (rule 14) or
  astern (rule 15); a stand-on vessel holds course (rule 17(a)(i)) until the rule lets it act.
  Among the allowed and free candidates it takes the one nearest the desired direction whose
  predicted passing distance to every vessel is at least ``cpa_margin * min_cpa_m``. A vessel
  already nearer than ``min_cpa_m`` (first heard there, or nearer than predicted) is moved away
  from whatever the encounter, and even without one or while standing on: a candidate on which
  the range to it closes costs more than anything else (rule 8(d), 17(b)).
* :class:`PointRepulsionPlanner` is the plain baseline: each vessel's present position is a
  repulsive point added to the desired direction, no prediction and no rules.

Encounters are reported as :class:`EncounterEvent` records (kind ``encounter`` when one starts
or its required action changes, ``encounter_ended`` when the vessel is past and clear), among
the base planner's own events.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..base import ApfPlanner
from ..fence import Fence
from ..geometry import bearing_deg, wrap_180
from ..interface import PlannerStep
from ..obstacles import Obstacles
from .colregs import (
    ColregsConfig,
    Encounter,
    classify,
    relative_bearing,
    required_action,
    stand_on_must_act,
)
from .tracks import Vessel, course_vector, cpa_tcpa, predict

__all__ = ["EncounterEvent", "ColregsPlanner", "PointRepulsionPlanner"]

_TOUCH_M = 1e-6  # as the base planner: a segment this close to an obstacle touches it
_SIDE_PENALTY = 1000.0  # passing on the wrong side costs more than any alteration,
_TURN_PENALTY = 3000.0  # a forbidden alteration more,
_CPA_PENALTY = 10000.0  # passing nearer than min_cpa_m more,
_CLOSE_PENALTY = 30000.0  # and closing on a vessel already that near more than anything


@dataclass(frozen=True)
class EncounterEvent(Encounter):
    """One encounter record: an :class:`~.colregs.Encounter` decision (vessel, situation,
    role, cpa_m, tcpa_s, action), when and where it was taken; data, never a print.

    kind ``encounter`` (started, or its action changed) or ``encounter_ended``; step and t as
    the planner's escape events; position own ship's; range_m the present distance to the
    vessel.
    """

    kind: str
    step: int
    t: float
    position: tuple[float, float]
    range_m: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict."""
        return {"kind": self.kind, "step": int(self.step), "t": float(self.t),
                "position": [float(self.position[0]), float(self.position[1])],
                **super().to_dict(), "range_m": float(self.range_m)}


@dataclass
class _Active:
    """An encounter in progress: fixed at its onset (rule 13(d): once overtaking, always)."""

    situation: str
    role: str
    action: str
    onset_course: float
    other_course0: float
    acting: bool = False


class _TrafficPlanner:
    """What both wrappers share: the base planner, the vessels, own heading and the step."""

    def __init__(self, base: ApfPlanner, vessels: Sequence[Vessel] = (),
                 colregs: ColregsConfig | None = None, *, suffix: str,
                 fence: Fence | None = None) -> None:
        self.base = base
        self.colregs = colregs or ColregsConfig()
        self.fence = fence or Fence()
        self.vessels: tuple[Vessel, ...] = tuple(vessels)
        self.name = f"{base.name}+{suffix}"
        self._heading: np.ndarray | None = None
        self._k = -1

    # -------------------------------------------------------------- the Planner interface
    @property
    def config(self) -> Any:
        return self.base.config

    @property
    def obstacles(self) -> Obstacles:
        return self.base.obstacles

    @property
    def goal(self) -> np.ndarray:
        return self.base.goal

    def set_goal(self, goal: Any) -> None:
        self.base.set_goal(goal)

    def set_obstacles(self, obstacles: Obstacles) -> None:
        self.base.set_obstacles(obstacles)

    def set_vessels(self, vessels: Sequence[Vessel]) -> None:
        """Replace the vessels (a refreshed contact table); encounters are kept by name."""
        self.vessels = tuple(vessels)

    def step(self, position: Any, *, heading: float | None = None, speed: float | None = None,
             t: float | None = None, step_m: float | None = None) -> PlannerStep:
        """One step as :meth:`~usv_guidance.planner.interface.Planner.step`; ``speed`` (m/s,
        the nominal speed when None) is own speed for the prediction, ``t`` (s) the time the
        vessels are predicted at."""
        cfg = self.base.config
        q = np.asarray(position, dtype=float).reshape(2)
        self._k += 1
        step = cfg.step_m if step_m is None else float(step_m)
        v = cfg.run.nominal_speed_mps if speed is None else max(float(speed), 0.0)
        tt = self._k * step / max(v, 1e-9) if t is None else float(t)
        if heading is not None and math.isfinite(heading):
            self._heading = course_vector(heading)
        hdg = None if self._heading is None else float(bearing_deg(self._heading))
        res = self.base.step(q, heading=hdg, speed=speed, t=tt, step_m=step)
        if res.reached or not res.direction.any():
            return res
        h = res.direction if self._heading is None else self._heading
        direction, events = self._direct(q, h, res.direction, v, tt, step)
        if not self._free(q, direction, step):
            direction = res.direction  # the base planner's step is always free
        self._heading = direction
        return PlannerStep(direction, q + step * direction, res.force, res.mode,
                           res.virtual_target, res.enclosure, False, res.events + tuple(events))

    # -------------------------------------------------------------- for subclasses
    def _direct(self, q: np.ndarray, heading: np.ndarray, desired: np.ndarray, speed: float,
                t: float, step: float) -> tuple[np.ndarray, list[EncounterEvent]]:
        raise NotImplementedError

    def _free(self, q: np.ndarray, dirs: np.ndarray, step: float) -> np.ndarray | bool:
        """Whether each step along ``dirs`` (..., 2) keeps clear of the static obstacles:
        the base planner's margin, or half the present clearance when already inside it; and
        end inside the fence, if one is given."""
        obs = self.base.obstacles
        ok = np.ones(dirs.shape[:-1], dtype=bool)
        if len(obs):
            seg = obs.segment_clearance(q, q + step * dirs)
            clear = float(obs.clearance(q))
            need = min(self.base.config.safety.margin_m, 0.5 * max(clear, 0.0))
            ok = (seg >= need) & (seg > _TOUCH_M)
        if self.fence:
            ok = ok & self.fence.inside(q + step * dirs)
        return ok if dirs.ndim > 1 else bool(ok)


class PointRepulsionPlanner(_TrafficPlanner):
    """The plain baseline: vessels as repulsive points at their present positions, no rules.

    The commanded direction is the desired one plus, per vessel nearer than
    ``2 * min_cpa_m``, a push straight away from it of weight ``2 min_cpa / rho - 1``
    (the traditional APF's 1/rho shape, 0 at the edge of its range).
    """

    def __init__(self, base: ApfPlanner, vessels: Sequence[Vessel] = (),
                 colregs: ColregsConfig | None = None, *, fence: Fence | None = None) -> None:
        super().__init__(base, vessels, colregs, suffix="points", fence=fence)

    def _direct(self, q: np.ndarray, heading: np.ndarray, desired: np.ndarray, speed: float,
                t: float, step: float) -> tuple[np.ndarray, list[EncounterEvent]]:
        if not self.vessels:
            return desired, []
        pos = predict(self.vessels, t)[0]
        away = q - pos
        rho = np.maximum(np.linalg.norm(away, axis=1), 1e-6)
        rho0 = 2.0 * self.colregs.min_cpa_m
        w = np.where(rho < rho0, rho0 / rho - 1.0, 0.0)
        d = desired + ((w / rho)[:, None] * away).sum(0)
        n = math.hypot(d[0], d[1])
        return (d / n if n > 1e-12 else desired), []


class ColregsPlanner(_TrafficPlanner):
    """The rules of the road on top of any planner (see the module docstring)."""

    def __init__(self, base: ApfPlanner, vessels: Sequence[Vessel] = (),
                 colregs: ColregsConfig | None = None, *, fence: Fence | None = None) -> None:
        super().__init__(base, vessels, colregs, suffix="colregs", fence=fence)
        self._active: dict[str, _Active] = {}

    def set_vessels(self, vessels: Sequence[Vessel]) -> None:
        super().set_vessels(vessels)
        self._forget_gone()

    def _forget_gone(self) -> None:
        """Forget the encounters with vessels no longer there (a contact dropped as stale)."""
        names = {v.name for v in self.vessels}
        for gone in [k for k in self._active if k not in names]:
            del self._active[gone]

    @property
    def encounters(self) -> dict[str, str]:
        """The active encounters: vessel name -> situation."""
        return {k: a.situation for k, a in self._active.items()}

    def _direct(self, q: np.ndarray, heading: np.ndarray, desired: np.ndarray, speed: float,
                t: float, step: float) -> tuple[np.ndarray, list[EncounterEvent]]:
        if not self.vessels:
            return desired, []
        pos, vel = predict(self.vessels, t)
        to_goal_s = float(np.hypot(*(self.base.goal - q))) / max(speed, 1e-9)
        events = self._update(q, heading, desired, speed, pos, vel, t, to_goal_s)
        acting = [(i, a) for i, v in enumerate(self.vessels)
                  if (a := self._active.get(v.name)) is not None and a.action != "hold"]
        inside = bool((np.linalg.norm(pos - q, axis=1) < self.colregs.min_cpa_m).any())
        if acting or inside:  # a vessel already inside min_cpa_m is moved away from, always
            return self._choose(q, heading, desired, speed, t, step, acting, to_goal_s), events
        if any(a.action == "hold" for a in self._active.values()):
            # Rule 17(a)(i): keep course (and speed: the caller's) while free to.
            return (heading if self._free(q, heading, step) else desired), events
        return desired, events

    # -------------------------------------------------------------- encounters
    def _update(self, q: np.ndarray, heading: np.ndarray, desired: np.ndarray, speed: float,
                pos: np.ndarray, vel: np.ndarray, t: float, to_goal_s: float
                ) -> list[EncounterEvent]:
        """Start, advance and end the encounters at this step; their events. CPA and TCPA are
        those before own ship reaches its goal, ``to_goal_s`` from now (module docstring).

        An encounter ends when the vessel is past and clear: opening, farther than
        ``min_cpa_m``, and no longer a risk on the desired course either (else turning back
        to it would make a new one at once).
        """
        cfg = self.colregs
        own_v = speed * heading
        course = float(bearing_deg(heading))
        cpa, tcpa = cpa_tcpa(q, own_v, pos, vel, within_s=to_goal_s)
        cpa_d, tcpa_d = cpa_tcpa(q, speed * desired, pos, vel, within_s=to_goal_s)
        clear_d = (cpa_d >= cfg.min_cpa_m) | (tcpa_d <= 0.0)
        rng = np.linalg.norm(pos - q, axis=1)
        events: list[EncounterEvent] = []
        self._forget_gone()
        for i, v in enumerate(self.vessels):
            act = self._active.get(v.name)
            other_course = float(bearing_deg(vel[i]))
            if act is None:
                enc = classify(v.name, q, own_v, pos[i], vel[i], cfg, own_course_deg=course,
                               cpa=(float(cpa[i]), float(tcpa[i])))
                if enc.role == "none":
                    continue
                act = _Active(enc.situation, enc.role, enc.action, course, other_course,
                              acting=enc.action not in ("hold",) and enc.role == "stand_on")
                self._active[v.name] = act
                events.append(self._event("encounter", q, t, v.name, act, cpa[i], tcpa[i],
                                          rng[i]))
                continue
            if tcpa[i] <= 0.0 and rng[i] > cfg.min_cpa_m and clear_d[i]:
                del self._active[v.name]
                events.append(self._event("encounter_ended", q, t, v.name, act, cpa[i],
                                          tcpa[i], rng[i]))
                continue
            if act.role == "stand_on" and not act.acting:
                turned = abs(wrap_180(other_course - act.other_course0))
                if stand_on_must_act(float(cpa[i]), float(tcpa[i]), turned > cfg.altered_deg,
                                     cfg):
                    act.acting = True
                    starboard = relative_bearing(q, course, pos[i]) > 0.0
                    act.action = required_action(act.situation, other_on_starboard=starboard,
                                                 must_act=True)
                    act.onset_course = course  # 17(c) binds from the moment of action
                    events.append(self._event("encounter", q, t, v.name, act, cpa[i],
                                              tcpa[i], rng[i]))
        return events

    def _event(self, kind: str, q: np.ndarray, t: float, name: str, act: _Active,
               cpa: float, tcpa: float, rng: float) -> EncounterEvent:
        return EncounterEvent(name, act.situation, act.role, float(cpa), float(tcpa), act.action,
                              kind=kind, step=self._k, t=t, position=(float(q[0]), float(q[1])),
                              range_m=float(rng))

    # -------------------------------------------------------------- the choice
    def _choose(self, q: np.ndarray, heading: np.ndarray, desired: np.ndarray, speed: float,
                t: float, step: float, acting: list[tuple[int, _Active]],
                to_goal_s: float) -> np.ndarray:
        """The free candidate within the turn limit nearest ``desired`` that passes every vessel
        wide enough, on the side the rules require and without an alteration they forbid."""
        cfg = self.colregs
        base_cfg = self.base.config
        want = float(bearing_deg(desired))
        half = int(cfg.max_alteration_deg // cfg.probe_deg)
        offs = cfg.probe_deg * np.arange(-half, half + 1)
        courses = (want + offs) % 360.0
        dirs = course_vector(courses)  # (C, 2)
        now = float(bearing_deg(heading))
        pick = (np.abs(wrap_180(courses - now)) <= base_cfg.max_turn_deg + 1e-9) & self._free(
            q, dirs, step)
        if not pick.any():
            pick = np.ones(len(dirs), dtype=bool)  # the caller falls back to the base step
        # Rules 14, 15 and 17(c): nothing to port of the course held at the encounter's onset
        # (an overtaken vessel turning away from a starboard overtaker: nothing to starboard).
        # A penalty, not a ban: when two encounters ask for opposite sides, or the rule's side
        # cannot pass wide enough, the wide pass wins (rule 2(b), 17(b)).
        wrong_side = np.zeros(len(dirs))
        for _, a in acting:
            rel_course = wrap_180(courses - a.onset_course)
            if a.action == "alter_port":
                wrong_side += rel_course > 0.5 * cfg.probe_deg
            elif a.action != "keep_clear":
                wrong_side += rel_course < -0.5 * cfg.probe_deg
        # Own ship on each candidate and the vessels over the horizon, sampled at the step time.
        dt = max(step / max(speed, 1e-9), cfg.horizon_s / 60.0)
        # Up to the goal (module docstring), which is sampled too.
        end = min(cfg.horizon_s, to_goal_s)
        taus = np.append(np.arange(0.0, end, dt), end)
        own = q + dirs[:, None, :] * (speed * taus)[None, :, None]  # (C, S, 2)
        vpos, vvel = predict(self.vessels, t + taus)  # (S, V, 2)
        rel = vpos[None] - own[:, :, None, :]  # (C, S, V, 2)
        dist = np.linalg.norm(rel, axis=-1)
        # Moving repulsive circles of radius min_cpa/2: a penalty from their boundary out to
        # the aimed-for passing distance, worst moment per vessel.
        radius = 0.5 * cfg.min_cpa_m
        reach = cfg.cpa_margin * cfg.min_cpa_m - radius
        rho = np.maximum(dist - radius, 0.5)
        # Capped so that it ranks candidates but never outweighs a rule's side.
        push = np.minimum(np.maximum(reach / rho - 1.0, 0.0) ** 2, 4.0).max(axis=1).sum(-1)
        cost = np.abs(offs) + 20.0 * push + _TURN_PENALTY * wrong_side
        # Nearer than min_cpa_m: the nearer, the worse, so that the widest pass wins when none
        # is wide enough.
        short = np.maximum(cfg.min_cpa_m - dist.min(axis=(1, 2)), 0.0) / cfg.min_cpa_m
        cost += _CPA_PENALTY * ((short > 0.0) + short)
        # A vessel already nearer than min_cpa_m (first heard there, or come nearer than
        # predicted): every candidate shares that shortfall now, so it cannot rank them; the
        # range must open instead (rule 8(d)), the faster the better, and closing it costs more
        # than anything else.
        r0 = vpos[0] - q  # (V, 2) each vessel now, relative to own
        rng0 = np.maximum(np.linalg.norm(r0, axis=-1), 1e-6)
        near = rng0 < cfg.min_cpa_m
        if near.any():
            rate = ((r0[None] * (vvel[0][None] - speed * dirs[:, None, :])).sum(-1)
                    / rng0)  # (C, V) range rate, m/s
            rate = rate[:, near]
            cost += _CLOSE_PENALTY * ((rate < 0.0).sum(-1) - rate.sum(-1) / max(speed, 1e-9))
        at = dist.argmin(axis=1)  # (C, V) the sample of closest approach
        for i, a in acting:
            r = rel[np.arange(len(dirs)), at[:, i], i]  # (C, 2) vessel relative to own
            if a.situation == "head_on":
                starboard = np.stack([-dirs[:, 1], dirs[:, 0]], axis=-1)
                cost += _SIDE_PENALTY * ((r * starboard).sum(-1) > 0.0)  # port to port
            elif a.action == "pass_astern":
                ahead = (-(r * vvel[at[:, i], i]).sum(-1)) > 0.0  # own ahead of its bow
                cost += _SIDE_PENALTY * ahead
        cost = np.where(pick, cost, np.inf)
        return dirs[int(cost.argmin())]
