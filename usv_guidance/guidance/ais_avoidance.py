"""Traffic in the service: AIS contacts in, the rules of the road around the mission's planner.

:class:`Traffic` is what :class:`~usv_guidance.guidance.service.GuidanceService` holds for the
other vessels of one connection:

* :meth:`Traffic.request` asks the autopilot for AIS_VESSEL (message 301 at
  ``colregs.ais_rate_hz``; the backend falls back to REQUEST_DATA_STREAM ALL), once per link;
* :meth:`Traffic.hear` takes every message the backend decodes and keeps the
  :class:`~.contacts.ContactTable` (AIS_VESSEL into the autopilot's NED frame; needs the EKF
  origin, so a message before it is known is skipped);
* :meth:`Traffic.wrap` puts :class:`AvoidingPlanner` around the mission's planner: each step it
  drops the stale contacts, and while there are contacts (or an encounter is still open) it
  steps :class:`~usv_guidance.planner.traffic.avoidance.ColregsPlanner` on them, keeping
  ``colregs.min_cpa_m`` and never a step into a static obstacle or out of the fence; with no
  traffic it is the planner itself;
* :func:`announce` says which of a step's events are traffic records, and the STATUSTEXT that
  goes with each (every new contact and lost contact is logged; every encounter is logged and
  announced).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..planner.base import ApfPlanner
from ..planner.fence import Fence
from ..planner.interface import PlannerStep
from ..planner.traffic.avoidance import ColregsPlanner
from ..planner.traffic.colregs import ColregsConfig
from .contacts import AIS_VESSEL, Contact, ContactTable

__all__ = ["ContactEvent", "Traffic", "AvoidingPlanner", "announce"]

_SITUATION_WORDS = {"head_on": "head-on", "crossing_give_way": "crossing, give way",
                    "crossing_stand_on": "crossing, stand on", "overtaking": "overtaking",
                    "overtaken": "overtaken"}


@dataclass(frozen=True)
class ContactEvent:
    """A contact appeared in the table (kind ``contact``) or was dropped as stale
    (``contact_lost``); t on the planner's time base, position own ship's."""

    kind: str
    t: float
    position: tuple[float, float]
    vessel: str
    mmsi: int
    vessel_position: tuple[float, float]
    course_deg: float
    speed_m_s: float
    range_m: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def announce(record: dict[str, Any]) -> str | None:
    """The STATUSTEXT for a traffic record (the ``to_dict`` of a step's event): "" for one that
    is logged only, None for an event that is not traffic (an escape's)."""
    kind = record.get("kind")
    if kind == "encounter":
        return (f"COLREG {record['vessel']}: {_SITUATION_WORDS.get(record['situation'])}, "
                f"{record['action'].replace('_', ' ')}, CPA {record['cpa_m']:.0f} m")
    if kind == "encounter_ended":
        return f"COLREG {record['vessel']}: clear at {record['range_m']:.0f} m"
    if kind in ("contact", "contact_lost"):
        return ""
    return None


class Traffic:
    """The other vessels of one connection (see the module docstring)."""

    def __init__(self, config: ColregsConfig | None = None) -> None:
        self.config = config or ColregsConfig()
        self.table = ContactTable(self.config.contact_timeout_s)
        self._new: list[Contact] = []

    @property
    def enabled(self) -> bool:
        return self.config.ais_rate_hz > 0.0

    async def request(self, backend: Any, telemetry_rate_hz: float) -> dict[str, Any] | None:
        """Ask ``backend`` for AIS_VESSEL; what to record of it (None when AIS is off)."""
        if not self.enabled:
            return None
        how = await backend.request_ais(self.config.ais_rate_hz, telemetry_rate_hz)
        return {"method": how, "rate_hz": self.config.ais_rate_hz}

    def hear(self, msg: Any, state: Any) -> None:
        """One decoded message of the autopilot (anything but AIS_VESSEL is ignored)."""
        if not self.enabled or msg.get_type() != AIS_VESSEL or state.origin is None:
            return
        c = self.table.update(msg, state.time_boot_s, state.origin)
        if c is not None:
            self._new.append(c)

    def wrap(self, planner: ApfPlanner, fence: Fence, cruise_speed_m_s: float) -> AvoidingPlanner:
        return AvoidingPlanner(self, planner, fence, cruise_speed_m_s)

    def changes(self, t: float, position: np.ndarray) -> list[ContactEvent]:
        """The contacts new since the last call and those dropped now as stale."""
        new, self._new = self._new, []
        lost = self.table.prune(t)
        return ([_contact_event("contact", c, t, position) for c in new
                 if c.mmsi in self.table.contacts]
                + [_contact_event("contact_lost", c, t, position) for c in lost])


def _contact_event(kind: str, c: Contact, t: float, q: np.ndarray) -> ContactEvent:
    return ContactEvent(kind, float(t), (float(q[0]), float(q[1])), c.name, c.mmsi,
                        (float(c.position[0]), float(c.position[1])), c.course_deg,
                        c.speed_m_s, float(np.hypot(*(c.position - q))))


class AvoidingPlanner:
    """The mission's planner with the rules of the road on the AIS contacts (see the module
    docstring); the planner interface the service steps."""

    def __init__(self, traffic: Traffic, base: ApfPlanner, fence: Fence,
                 cruise_speed_m_s: float) -> None:
        self.traffic = traffic
        self.base = base
        self.rules = ColregsPlanner(base, (), traffic.config, fence=fence)
        self.cruise_speed_m_s = cruise_speed_m_s
        self.name = base.name

    def set_goal(self, goal: Any) -> None:
        self.base.set_goal(goal)

    def step(self, position: Any, *, heading: float | None = None, speed: float | None = None,
             t: float | None = None, step_m: float | None = None) -> PlannerStep:
        """One step as :meth:`~usv_guidance.planner.interface.Planner.step`, the contacts'
        changes first among its events."""
        q = np.asarray(position, dtype=float).reshape(2)
        now = 0.0 if t is None else float(t)
        told = self.traffic.changes(now, q)
        vessels = self.traffic.table.vessels()
        if not vessels and not self.rules.encounters:
            res = self.base.step(q, heading=heading, speed=speed, t=t, step_m=step_m)
        else:
            self.rules.set_vessels(vessels)
            # Predicted at the speed the boat is making, or cruise while it gathers way
            # (at rest it would be predicted to stay put and any vessel to pass it by).
            v = speed if speed is not None and math.isfinite(speed) else 0.0
            v = v if v >= 0.5 * self.cruise_speed_m_s else self.cruise_speed_m_s
            res = self.rules.step(q, heading=heading, speed=v, t=t, step_m=step_m)
        if told:
            res = dataclasses.replace(res, events=(*told, *res.events))
        return res
