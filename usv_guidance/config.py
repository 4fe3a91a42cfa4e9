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
import importlib
import importlib.util
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .schema import from_mapping, load_yaml

__all__ = ["Config", "load_config", "default_config_path"]

_DATA = Path(__file__).resolve().parent / "data"


def default_config_path() -> Path:
    """The packaged default config (a copy of configs/default.yaml)."""
    return _DATA / "default.yaml"


# ---------------------------------------------------------------------- the whole config
def _section_types() -> dict[str, type]:
    """The top-level sections and the dataclass each one loads into (imported lazily)."""
    out: dict[str, type] = {}
    for name, (module, attr) in _SECTIONS.items():
        try:
            mod = importlib.import_module(module, __package__)
        except ModuleNotFoundError as exc:
            if exc.name == importlib.util.resolve_name(module, __package__):
                continue  # that section's owner is not built yet: the section loads as None
            raise
        out[name] = getattr(mod, attr)
    return out


# section -> (module, dataclass). Each module owns its section's schema and defaults.
_SECTIONS = {
    "planner": (".planner.apf", "PlannerConfig"),
    "service": (".guidance.service", "ServiceConfig"),
    "sim": (".sim.config", "SimConfig"),
    "colregs": (".planner.colregs", "ColregsConfig"),
    "boat": (".scenario.enc", "DepthRules"),
}


@dataclasses.dataclass(frozen=True)
class Config:
    """The parsed config: one dataclass per section, plus where it came from."""

    planner: Any
    service: Any
    sim: Any
    source: str = "<defaults>"
    colregs: Any = None
    boat: Any = None


def load_config(path: str | Path | None = None) -> Config:
    """Load a config file (default: the packaged default.yaml); unknown sections are errors."""
    src_path = Path(path) if path is not None else default_config_path()
    source = str(path) if path is not None else str(src_path)
    data = load_yaml(src_path)
    sections = _section_types()
    for name in data:
        if name not in _SECTIONS:
            raise ConfigError(source, str(name), f"unknown section (known: {', '.join(_SECTIONS)})")
    built = {name: None for name in _SECTIONS}
    built.update(
        (name, from_mapping(cls, data.get(name), source=source, key=name))
        for name, cls in sections.items()
    )
    return Config(source=source, **built)
