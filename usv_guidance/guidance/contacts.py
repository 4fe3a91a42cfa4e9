"""The contact table: other vessels as the autopilot reports them in AIS_VESSEL (message 301).

ArduPilot's ``AP_AIS`` decodes an AIS receiver and sends one AIS_VESSEL per ADSB stream tick,
each for one vessel. Each message becomes a :class:`Contact` in the autopilot's NED frame:

* position: ``lat`` / ``lon`` (degE7) to [n, e] m from the EKF origin, as the report stood
  ``tslc`` seconds (whole seconds since its last report) before the message;
* course: ``COG`` (cdeg) when ``AIS_FLAGS_VALID_COG`` is set, else ``heading`` (cdeg; AP_AIS
  sends COG 0 without the flag when the transponder gives none); neither (a heading of 360
  degrees or more) leaves the vessel at rest, as nothing says where it goes;
* speed: ``velocity`` cm/s with ``AIS_FLAGS_VALID_VELOCITY``, else 0;
* length: ``dimension_bow + dimension_stern`` with ``AIS_FLAGS_VALID_DIMENSIONS``, else the
  table's default (static data comes minutes after the first position reports);
* name: the AIS name with ``AIS_FLAGS_VALID_NAME``, else the MMSI as text.

The reported velocity is trusted only while the reports bear it out: a contact whose position
between two reports at least ``check_s`` apart moved less than a quarter of what its speed says
is taken to be at rest (ArduPilot's simulated vessels report 3-9 m/s and never move; predicted
at their word, one steaming away would be run into where it lies).

Until then its motion is unconfirmed: a contact with a reported speed but no second report
``check_s`` or more after its first is uncertain, and it is kept clear of both as reported and as
at rest where it was last reported. :meth:`ContactTable.vessels` gives it twice: the vessel at
its word, and an at-rest hypothesis named ``"<name> (if at rest)"``
(:data:`AT_REST_SUFFIX`). A vessel first heard close ahead reporting a speed away from us is
otherwise steered at for a whole reporting interval (10 s for ArduPilot's) before it is found
not to move.

A contact not heard from for ``max_age_s`` is dropped (:meth:`ContactTable.prune`).
:meth:`ContactTable.vessels` gives every contact as a constant-velocity
:class:`~usv_guidance.planner.traffic.tracks.Vessel` on the caller's time base (the time passed to
``update``), which is what the rules planner predicts. Pure: the caller gives the time and the
origin; nothing here reads a clock or a socket.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geo import latlon_to_ned
from ..mavlink.codec import mavlink
from ..planner.traffic.tracks import Vessel, course_vector

__all__ = ["AIS_VESSEL", "AT_REST_SUFFIX", "Contact", "ContactTable", "contact_from_ais"]

AIS_VESSEL = "AIS_VESSEL"
DEFAULT_LENGTH_M = 20.0
_BORNE_OUT = 0.25  # share of the reported run a vessel must make to be believed to move
AT_REST_SUFFIX = " (if at rest)"  # the name of an unconfirmed contact's at-rest hypothesis


@dataclass(frozen=True, eq=False)
class Contact:
    """One vessel as last reported. position (2,) [n, e] m at time ``t`` (s, the caller's time
    base); course_deg, speed_m_s its motion; heard: when the message came (same time base)."""

    mmsi: int
    name: str
    position: np.ndarray
    course_deg: float
    speed_m_s: float
    length_m: float
    t: float
    heard: float

    def vessel(self) -> Vessel:
        """The contact as a constant-velocity vessel whose time 0 is the caller's time 0."""
        at0 = self.position - self.t * self.speed_m_s * course_vector(self.course_deg)
        return Vessel(self.name, at0, self.course_deg, self.speed_m_s, self.length_m,
                      mmsi=self.mmsi)


def _text(value: Any) -> str:
    if isinstance(value, bytes):
        value = value.decode("ascii", "replace")
    return str(value).split("\0", 1)[0].strip().strip("@").strip()


def contact_from_ais(msg: Any, now: float, origin: tuple[float, float], *,
                     default_length_m: float = DEFAULT_LENGTH_M) -> Contact:
    """The contact of one AIS_VESSEL message received at ``now``, in the frame of the EKF
    ``origin`` (lat, lon degrees)."""
    flags = int(msg.flags)
    n, e = latlon_to_ned(msg.lat / 1e7, msg.lon / 1e7, origin[0], origin[1])
    if flags & mavlink.AIS_FLAGS_VALID_COG:
        course: float | None = msg.COG / 100.0
    else:
        course = msg.heading / 100.0 if msg.heading < 36000 else None
    speed = msg.velocity / 100.0 if flags & mavlink.AIS_FLAGS_VALID_VELOCITY else 0.0
    if course is None:
        course, speed = 0.0, 0.0
    length = default_length_m
    if flags & mavlink.AIS_FLAGS_VALID_DIMENSIONS and msg.dimension_bow + msg.dimension_stern:
        length = float(msg.dimension_bow + msg.dimension_stern)
    name = _text(msg.name) if flags & mavlink.AIS_FLAGS_VALID_NAME else ""
    return Contact(int(msg.MMSI), name or str(int(msg.MMSI)), np.array([float(n), float(e)]),
                   course % 360.0, speed, length, now - float(msg.tslc), now)


class ContactTable:
    """The vessels heard on AIS, by MMSI (see the module docstring)."""

    def __init__(self, max_age_s: float, *, default_length_m: float = DEFAULT_LENGTH_M,
                 check_s: float = 1.5) -> None:
        self.max_age_s = max_age_s
        self.default_length_m = default_length_m
        self.check_s = check_s
        self.contacts: dict[int, Contact] = {}
        self.messages = 0
        self._fix: dict[int, tuple[float, np.ndarray, bool]] = {}  # last checked (t, pos, still)
        self._checked: set[int] = set()  # the contacts whose motion has been checked once

    def __len__(self) -> int:
        return len(self.contacts)

    def update(self, msg: Any, now: float, origin: tuple[float, float]) -> Contact | None:
        """Take one AIS_VESSEL; the contact when it is new to the table, else None."""
        self.messages += 1
        c = contact_from_ais(msg, now, origin, default_length_m=self.default_length_m)
        taken = {k.name for m, k in self.contacts.items() if m != c.mmsi}
        if c.name in taken:  # two vessels sharing a name (or one's name another's MMSI)
            c = Contact(c.mmsi, f"{c.name}/{c.mmsi}", c.position, c.course_deg, c.speed_m_s,
                        c.length_m, c.t, c.heard)
        if self._still(c):
            c = Contact(c.mmsi, c.name, c.position, c.course_deg, 0.0, c.length_m, c.t, c.heard)
        new = c.mmsi not in self.contacts
        self.contacts[c.mmsi] = c
        return c if new else None

    def _still(self, c: Contact) -> bool:
        """Whether ``c`` is taken to be at rest whatever its speed says (module docstring)."""
        fix = self._fix.get(c.mmsi)
        if fix is None:
            self._fix[c.mmsi] = (c.t, c.position, False)
            return False
        t0, p0, still = fix
        if c.t - t0 < self.check_s:
            return still
        moved = float(np.hypot(*(c.position - p0)))
        still = c.speed_m_s > 0.0 and moved < _BORNE_OUT * c.speed_m_s * (c.t - t0)
        self._fix[c.mmsi] = (c.t, c.position, still)
        self._checked.add(c.mmsi)
        return still

    def prune(self, now: float) -> list[Contact]:
        """Drop the contacts not heard from for ``max_age_s``; the dropped ones."""
        old = [c for c in self.contacts.values() if now - c.heard > self.max_age_s]
        for c in old:
            del self.contacts[c.mmsi]
            self._fix.pop(c.mmsi, None)
            self._checked.discard(c.mmsi)
        return old

    def unconfirmed(self, mmsi: int) -> bool:
        """Whether the contact reports a speed its reports have not yet borne out or belied:
        no second report ``check_s`` or more after its first (module docstring)."""
        c = self.contacts.get(mmsi)
        return c is not None and c.speed_m_s > 0.0 and mmsi not in self._checked

    def vessels(self) -> tuple[Vessel, ...]:
        """Every contact as a :class:`Vessel` (see :meth:`Contact.vessel`), an unconfirmed
        one also at rest where it was reported (``name + AT_REST_SUFFIX``)."""
        out: list[Vessel] = []
        for c in self.contacts.values():
            out.append(c.vessel())
            if self.unconfirmed(c.mmsi):
                out.append(Vessel(c.name + AT_REST_SUFFIX, c.position.copy(), c.course_deg,
                                  0.0, c.length_m, mmsi=c.mmsi))
        return tuple(out)
