"""The ``planner`` config section: one frozen dataclass per subsection, defaults = default.yaml.

:class:`PlannerConfig` is what ``usv_guidance.config`` loads the section into; each field's range
lives in its metadata (validated by :mod:`usv_guidance.schema`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .potential import ApfParams
from .pso import PsoParams
from .trap import READINGS

__all__ = [
    "REPEAT_SCOPES",
    "PlannerConfig",
    "TrapParams",
    "EscapeParams",
    "SafetyParams",
    "SaParams",
    "RunParams",
]

# Which earlier traps make a trap a repeat (``escape.repeat_scope``): any on this leg, or one
# within ``escape.revisit_radius_m``.
REPEAT_SCOPES = ("leg", "radius")

# A segment closer than this to an obstacle touches it: the clearance of a segment aimed through
# a point obstacle comes out as rounding residue (~1e-17 m), not 0.
_TOUCH_M = 1e-6


# ---------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class TrapParams:
    """Step 1-2: trap detection and the severe-enclosure threshold."""

    history: int = field(default=4, metadata={"min": 2})
    displacement_ratio: float = field(default=3.0, metadata={"min": 0.0, "min_exclusive": True})
    force_epsilon: float = field(default=1e-9, metadata={"min": 0.0})
    severe_enclosure: float = field(default=0.6, metadata={"min": 0.0, "max": 1.0})
    enclosure_reading: str = field(default="boundary", metadata={"choices": READINGS})
    limit_cycle: bool = True
    cycle_window: int = field(default=200, metadata={"min": 2})
    cycle_min_lag: int = field(default=12, metadata={"min": 2})
    cycle_radius_ratio: float = field(default=1.0, metadata={"min": 0.0, "min_exclusive": True})


@dataclass(frozen=True)
class EscapeParams:
    """Steps 8-9: the virtual-target force, its release rule, and the improvements."""

    k_virtual: float = field(default=1.0, metadata={"min": 0.0, "min_exclusive": True})
    release_distance_m: float = field(default=10.0, metadata={"min": 0.0})
    min_travel_m: float = field(default=10.0, metadata={"min": 0.0})
    max_steps: int = field(default=400, metadata={"min": 1})
    remember_minima: bool = True
    minima_gain: float = field(default=3.0, metadata={"min": 0.0})
    minima_sigma_m: float = field(default=40.0, metadata={"min": 0.0, "min_exclusive": True})
    line_of_sight: bool = True
    target_beyond_release: bool = True
    redetect: bool = True
    boundary_fallback: bool = True
    fallback: str = field(default="visibility", metadata={"choices": ("boundary", "visibility")})
    repeat_scope: str = field(default="leg", metadata={"choices": REPEAT_SCOPES})
    revisit_radius_m: float = field(default=30.0, metadata={"min": 0.0})
    follow_distance_m: float = field(default=8.0, metadata={"min": 0.0, "min_exclusive": True})
    follow_max_steps: int = field(default=1500, metadata={"min": 1})
    route_max_expansions: int = field(default=4000, metadata={"min": 1})


@dataclass(frozen=True)
class SafetyParams:
    """The clearance-aware step: never command a segment into an obstacle."""

    enabled: bool = True
    margin_m: float = field(default=4.0, metadata={"min": 0.0})
    probe_deg: float = field(default=10.0, metadata={"min": 1.0, "max": 90.0})


@dataclass(frozen=True)
class SaParams:
    """The ``sa`` baseline's simulated-annealing escape (ref. [14])."""

    trials: int = field(default=16, metadata={"min": 1})
    t0: float = field(default=5000.0, metadata={"min": 0.0, "min_exclusive": True})
    cooling: float = field(default=0.97, metadata={"min": 0.0, "min_exclusive": True,
                                                   "max": 1.0})
    t_min: float = field(default=1.0, metadata={"min": 0.0, "min_exclusive": True})


@dataclass(frozen=True)
class RunParams:
    """The offline kinematic run's budget (``usv-guidance plan``)."""

    max_steps: int = field(default=4000, metadata={"min": 1})
    no_progress_steps: int = field(default=600, metadata={"min": 1})
    nominal_speed_mps: float = field(default=2.0, metadata={"min": 0.0, "min_exclusive": True})


@dataclass(frozen=True)
class PlannerConfig:
    """The ``planner`` config section; defaults equal configs/default.yaml."""

    step_m: float = field(default=5.0, metadata={"min": 0.0, "min_exclusive": True})
    goal_tolerance_m: float = field(default=5.0, metadata={"min": 0.0, "min_exclusive": True})
    max_turn_deg: float = field(default=60.0, metadata={"min": 0.0, "min_exclusive": True,
                                                        "max": 180.0})
    apf: ApfParams = field(default_factory=ApfParams)
    trap: TrapParams = field(default_factory=TrapParams)
    pso: PsoParams = field(default_factory=PsoParams)
    escape: EscapeParams = field(default_factory=EscapeParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    sa: SaParams = field(default_factory=SaParams)
    run: RunParams = field(default_factory=RunParams)

