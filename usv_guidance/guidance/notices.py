"""What the ground station is told: STATUSTEXT, and each planner step's events.

An escape's trap and end go to the GCS as STATUSTEXT (the trap's with NAMED_VALUE_FLOAT
``ENCL``, its enclosure score); a traffic record says what the rules of the road decided.
Every step event is also a record and goes into the report (``events``, ``traps``,
``escapes``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..mavlink.codec import mavlink
from ..planner.geometry import bearing_deg
from .ais_avoidance import announce
from .backends.base import VehicleBackend
from .events import json_safe
from .records import Recorder
from .report import RunReport
from .service_config import ServiceConfig
from .vehicle import VehicleState

__all__ = ["Notices"]


class Notices:
    def __init__(self, config: ServiceConfig, backend: VehicleBackend, records: Recorder,
                 report: RunReport) -> None:
        self._config = config
        self._backend = backend
        self._records = records
        self._report = report

    def say(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """A STATUSTEXT (if ``statustext`` is on)."""
        if self._config.statustext:
            self._backend.send_statustext(text, severity)

    def step_event(self, ev: Any, s: VehicleState, leg: int) -> None:
        """One event of a planner step toward ``leg``, from the boat's state ``s``."""
        d = ev.to_dict()
        said = announce(d)  # None: an escape's; else a traffic record and its STATUSTEXT
        self._records.record("escape" if said is None else d["kind"], leg=leg,
                             **{("event_" + k if k == "t" else k): v for k, v in d.items()})
        self._report.events.append(json_safe({"leg": leg, **d}))
        if said is not None:
            if said:
                self.say(said, mavlink.MAV_SEVERITY_NOTICE)
            return
        if d["kind"] == "trap_detected":
            self._report.traps += 1
        elif d["kind"] == "escape_ended":
            self._report.escapes += 1
        vt = d.get("virtual_target")
        if d["kind"] == "trap_detected" and vt is not None and s.position_ned is not None:
            rel = np.asarray(vt) - s.position_ned
            self.say(f"APF escape: virtual target {np.hypot(*rel):.0f} m @ "
                     f"{bearing_deg(rel):03.0f}", mavlink.MAV_SEVERITY_NOTICE)
            if self._config.named_value_float:
                self._backend.send_named_value_float("ENCL", float(d["enclosure"]))
        elif d["kind"] == "escape_ended":
            self.say(f"APF escape ended: {d.get('outcome')}")
