"""The rules of the road for power-driven vessels in sight of one another: COLREGs rules 13-17.

Pure geometry on own ship's and one other vessel's position, course and speed:

* **Rule 13, overtaking**: a vessel coming up with another from more than 22.5 degrees abaft her
  beam (inside the other's 135-degree stern sector, i.e. beyond 112.5 degrees either side of her
  bow) is overtaking and keeps out of the way (``overtaking``, give-way, ``keep_clear``); the
  vessel so overtaken is the stand-on vessel (``overtaken``).
* **Rule 14, head-on**: meeting on reciprocal or nearly reciprocal courses, the other vessel
  ahead: each alters course to starboard so that they pass port to port (``head_on``, give-way,
  ``alter_starboard``). "Nearly" is the customary +-6..10 degrees (``head_on_deg``).
* **Rule 15, crossing**: the vessel that has the other on her own starboard side keeps out of
  the way and avoids crossing ahead of her, i.e. passes astern with a starboard turn
  (``crossing_give_way``, ``pass_astern``); the other is the stand-on vessel
  (``crossing_stand_on``).
* **Rule 16**: the give-way vessel acts early and substantially (the planner's business).
* **Rule 17, stand-on**: keep course and speed (``hold``) until it becomes apparent that the
  give-way vessel is not acting; then act (17(a)(ii)), and in any case when collision cannot be
  avoided by the give-way vessel alone (17(b)). Acting, a power-driven vessel does not alter to
  port for a vessel on her own port side (17(c)): the action is a starboard alteration, or a
  port one only away from an overtaker on the starboard side.

Angles are bearings in degrees from north toward east; the relative bearing of the other vessel
is measured from own bow clockwise, the aspect is own ship's relative bearing seen from the
other's bow. An encounter involves risk of collision (rule 7) when the CPA is below
``min_cpa_m`` within ``horizon_s``; otherwise the role and the action are ``none``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geometry import bearing_deg, wrap_180
from .tracks import cpa_tcpa

__all__ = [
    "SITUATIONS",
    "ROLES",
    "ACTIONS",
    "OVERTAKING_SECTOR_DEG",
    "ColregsConfig",
    "Encounter",
    "relative_bearing",
    "situation",
    "role_of",
    "required_action",
    "stand_on_must_act",
    "classify",
]

SITUATIONS = ("head_on", "crossing_give_way", "crossing_stand_on", "overtaking", "overtaken")
ROLES = ("give_way", "stand_on", "none")
ACTIONS = ("alter_starboard", "pass_astern", "keep_clear", "hold", "alter_port", "none")

# Rule 13(b): "more than 22.5 degrees abaft her beam": beyond 90 + 22.5 degrees from the bow.
OVERTAKING_SECTOR_DEG = 112.5


@dataclass(frozen=True)
class ColregsConfig:
    """How the rules are read (a ``colregs`` config section of its own)."""

    min_cpa_m: float = field(default=50.0, metadata={
        "min": 0.0, "min_exclusive": True,
        "help": "passing distance: a CPA below this is a risk of collision, m"})
    horizon_s: float = field(default=120.0, metadata={
        "min": 0.0, "min_exclusive": True,
        "help": "an encounter starts when its TCPA is within this, s"})
    head_on_deg: float = field(default=10.0, metadata={
        "min": 0.0, "max": 45.0,
        "help": "reciprocal courses and bearing ahead within this count as head-on (rule 14)"})
    stand_on_act_tcpa_s: float = field(default=45.0, metadata={
        "min": 0.0, "help": "rule 17(a)(ii): the stand-on vessel acts at this TCPA if the "
                            "give-way vessel has not altered, s"})
    last_moment_tcpa_s: float = field(default=20.0, metadata={
        "min": 0.0, "help": "rule 17(b): below this TCPA the stand-on vessel acts anyway, s"})
    altered_deg: float = field(default=10.0, metadata={
        "min": 0.0, "help": "a course change this large counts as the other vessel acting"})
    cpa_margin: float = field(default=1.2, metadata={
        "min": 1.0, "help": "the planner aims for this multiple of min_cpa_m"})
    probe_deg: float = field(default=5.0, metadata={
        "min": 1.0, "max": 45.0, "help": "direction candidates are this far apart, deg"})
    max_alteration_deg: float = field(default=90.0, metadata={
        "min": 0.0, "max": 180.0,
        "help": "largest alteration from the desired course the planner considers, deg"})
    ais_rate_hz: float = field(default=5.0, metadata={
        "min": 0.0, "max": 50.0,
        "help": "AIS_VESSEL messages asked of the autopilot per second (one vessel each); "
                "0 = do not ask: the service flies without traffic"})
    contact_timeout_s: float = field(default=60.0, metadata={
        "min": 0.0, "min_exclusive": True,
        "help": "an AIS contact not heard from for this long is dropped, s"})


@dataclass(frozen=True)
class Encounter:
    """One decision about one vessel: what the situation is and what the rules require.

    vessel : the vessel's name; situation : one of SITUATIONS; role : give_way | stand_on |
    none (no risk of collision); cpa_m / tcpa_s : at the present velocities; action : one of
    ACTIONS (``hold`` for a stand-on vessel not yet bound to act, ``none`` without risk).
    """

    vessel: str
    situation: str
    role: str
    cpa_m: float
    tcpa_s: float
    action: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields."""
        return {"vessel": self.vessel, "situation": self.situation, "role": self.role,
                "cpa_m": float(self.cpa_m), "tcpa_s": float(self.tcpa_s),
                "action": self.action}


def relative_bearing(from_position: Any, heading_deg: float, to_position: Any) -> float:
    """Bearing of ``to_position`` seen from ``from_position`` relative to its bow, (-180, 180].

    Positive is on the starboard side, negative on the port side.
    """
    d = np.asarray(to_position, dtype=float) - np.asarray(from_position, dtype=float)
    a = wrap_180(float(bearing_deg(d)) - heading_deg)
    return 180.0 if a == -180.0 else a  # dead astern is +180, as (-180, 180] says


def situation(own_position: Any, own_course_deg: float, other_position: Any,
              other_course_deg: float, *, head_on_deg: float = 10.0) -> str:
    """Which rule governs, seen from own ship (one of SITUATIONS).

    Rule 14 first (reciprocal courses within ``head_on_deg``, the other ahead within the same
    angle), then rule 13 both ways (own ship in the other's stern sector: overtaking; the other
    in own stern sector: overtaken), otherwise rule 15 by the side the other is on.
    """
    beta = relative_bearing(own_position, own_course_deg, other_position)
    aspect = relative_bearing(other_position, other_course_deg, own_position)
    reciprocal = abs(wrap_180(other_course_deg - own_course_deg - 180.0))
    if reciprocal <= head_on_deg and abs(beta) <= head_on_deg:
        return "head_on"
    if abs(aspect) > OVERTAKING_SECTOR_DEG:
        return "overtaking"
    if abs(beta) > OVERTAKING_SECTOR_DEG:
        return "overtaken"
    return "crossing_give_way" if beta > 0.0 else "crossing_stand_on"


def role_of(situation_name: str) -> str:
    """Rule 14: both give way; rule 15: the one with the other to starboard; rule 13: the
    overtaking vessel. The others stand on (rule 17)."""
    return "stand_on" if situation_name in ("crossing_stand_on", "overtaken") else "give_way"


def required_action(situation_name: str, *, other_on_starboard: bool = False,
                    must_act: bool = False) -> str:
    """What the rule requires of own ship now.

    Give-way: rule 14 ``alter_starboard``, rule 15 ``pass_astern`` (a starboard turn), rule 13
    ``keep_clear`` (either side). Stand-on: ``hold`` (rule 17(a)(i)) until ``must_act``; then a
    starboard alteration, never to port for a vessel on the port side (17(c)); only an overtaker
    on the starboard side is turned away from to port.
    """
    if situation_name == "head_on":
        return "alter_starboard"
    if situation_name == "crossing_give_way":
        return "pass_astern"
    if situation_name == "overtaking":
        return "keep_clear"
    if not must_act:
        return "hold"
    if situation_name == "overtaken" and other_on_starboard:
        return "alter_port"
    return "alter_starboard"


def stand_on_must_act(cpa_m: float, tcpa_s: float, other_altered: bool,
                      config: ColregsConfig) -> bool:
    """Rule 17: may (a)(ii) or must (b) the stand-on vessel act now?

    (a)(ii): the CPA is below ``min_cpa_m``, TCPA within ``stand_on_act_tcpa_s`` and the
    give-way vessel has not altered; (b): the CPA is below ``min_cpa_m`` and TCPA within
    ``last_moment_tcpa_s``, whatever the other did.
    """
    if cpa_m >= config.min_cpa_m or tcpa_s < 0.0:
        return False
    if tcpa_s <= config.last_moment_tcpa_s:
        return True
    return tcpa_s <= config.stand_on_act_tcpa_s and not other_altered


def classify(name: str, own_position: Any, own_velocity: Any, other_position: Any,
             other_velocity: Any, config: ColregsConfig, *, own_course_deg: float | None = None,
             other_altered: bool = False, cpa: tuple[float, float] | None = None) -> Encounter:
    """The decision about one vessel from both positions and velocities ([n, e] m, m/s).

    ``own_course_deg`` overrides the course of own velocity (a vessel at rest still has a
    heading). The other vessel's course is that of its velocity; a vessel at rest (zero
    velocity: not making way, or an AIS contact whose reports show it does not move) has none
    and is taken to lie on own course, so that one ahead is come up with from astern (rule 13,
    ``overtaking``, ``keep_clear`` on either side): it can neither give way nor be stood on for
    (the bearing of a zero vector, north, would make it a crossing vessel to stand on for when
    own ship heads east). Without risk of collision
    (CPA at least ``min_cpa_m``, or TCPA negative or beyond ``horizon_s``) the role and action
    are ``none``. ``cpa`` (CPA m, TCPA s) judges the risk instead of the constant-velocity one,
    for a caller that predicts own ship otherwise (only until it reaches its goal).
    """
    own_v = np.asarray(own_velocity, dtype=float)
    oth_v = np.asarray(other_velocity, dtype=float)
    own_course = float(bearing_deg(own_v)) if own_course_deg is None else float(own_course_deg)
    other_course = float(bearing_deg(oth_v)) if oth_v.any() else own_course
    if cpa is None:
        d, t = cpa_tcpa(own_position, own_v, np.asarray(other_position, dtype=float)[None],
                        oth_v[None])
        cpa = (float(d[0]), float(t[0]))
    c, tc = float(cpa[0]), float(cpa[1])
    sit = situation(own_position, own_course, other_position, other_course,
                    head_on_deg=config.head_on_deg)
    if c >= config.min_cpa_m or tc < 0.0 or tc > config.horizon_s:
        return Encounter(name, sit, "none", c, tc, "none")
    role = role_of(sit)
    act = stand_on_must_act(c, tc, other_altered, config) if role == "stand_on" else False
    starboard = relative_bearing(own_position, own_course, other_position) > 0.0
    action = required_action(sit, other_on_starboard=starboard, must_act=act)
    return Encounter(name, sit, role, c, tc, action)
