"""The whole config file: one frozen dataclass per section, loaded and validated up front.

Each section of ``configs/default.yaml`` is a frozen dataclass owned by the module that uses it
(``PlannerConfig`` in planner, ``ServiceConfig`` in service, ``SimConfig`` in sim, the boat's
draft against ENC depths ``DepthRules`` in scenario.enc); its ranges
live in field metadata. Validation is :mod:`usv_guidance.schema`'s: unknown keys and sections are
rejected, and every failure is a :class:`ConfigError` naming the file and the dotted key, e.g.
``configs/demo.yaml: planner.pso.particles: expected an integer >= 4, got 0``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .errors import ConfigError
from .guidance.service import ServiceConfig
from .planner.settings import PlannerConfig
from .planner.traffic.colregs import ColregsConfig
from .scenario.enc import DepthRules
from .schema import from_mapping, load_yaml
from .sim.config import SimConfig

__all__ = ["Config", "load_config", "default_config_path"]

_DATA = Path(__file__).resolve().parent / "data"


def default_config_path() -> Path:
    """The packaged default config (a copy of configs/default.yaml)."""
    return _DATA / "default.yaml"


# ---------------------------------------------------------------------- the whole config
# section -> the dataclass it loads into. Each owner module holds its section's schema and
# defaults.
_SECTIONS: dict[str, type] = {
    "planner": PlannerConfig,
    "service": ServiceConfig,
    "sim": SimConfig,
    "colregs": ColregsConfig,
    "boat": DepthRules,
}


@dataclasses.dataclass(frozen=True)
class Config:
    """The parsed config: one dataclass per section, plus where it came from."""

    planner: PlannerConfig
    service: ServiceConfig
    sim: SimConfig
    source: str = "<defaults>"
    colregs: ColregsConfig = dataclasses.field(default_factory=ColregsConfig)
    boat: DepthRules = dataclasses.field(default_factory=DepthRules)


def load_config(path: str | Path | None = None) -> Config:
    """Load a config file (default: the packaged default.yaml); unknown sections are errors."""
    src_path = Path(path) if path is not None else default_config_path()
    source = str(path) if path is not None else str(src_path)
    data = load_yaml(src_path)
    for name in data:
        if name not in _SECTIONS:
            raise ConfigError(source, str(name), f"unknown section (known: {', '.join(_SECTIONS)})")
    built = {name: from_mapping(cls, data.get(name), source=source, key=name)
             for name, cls in _SECTIONS.items()}
    return Config(source=source, **built)
