"""The whole config: each section loaded into its owner's dataclass."""

from __future__ import annotations

import dataclasses
import typing

from usv_guidance.config import Config, load_config
from usv_guidance.guidance.service import ServiceConfig
from usv_guidance.planner.settings import PlannerConfig
from usv_guidance.planner.traffic.colregs import ColregsConfig
from usv_guidance.sim.config import SimConfig

SECTIONS = {"planner": PlannerConfig, "service": ServiceConfig, "sim": SimConfig,
            "colregs": ColregsConfig}


def test_config_types_each_section_by_its_dataclass() -> None:
    hints = typing.get_type_hints(Config)
    assert {f.name: hints[f.name] for f in dataclasses.fields(Config)
            if f.name in SECTIONS} == SECTIONS


def test_a_section_left_out_of_the_file_takes_its_defaults(tmp_path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("planner:\n  step_m: 4.0\n")
    cfg = load_config(path)
    assert cfg.planner == dataclasses.replace(PlannerConfig(), step_m=4.0)
    assert (cfg.service, cfg.sim, cfg.colregs) == (ServiceConfig(), SimConfig(), ColregsConfig())
    assert cfg.source == str(path)
