"""The ``sim:`` section of the config: the mock SITL's plant, disturbances and boot parameters.

Loaded by :func:`usv_guidance.schema.from_mapping`; ranges live in field metadata so a bad value
is reported as ``sim.plant.tau_u_s: expected a number > 0 ...``. Defaults follow the motorboat
model (``sim/dynamics.py``, fitted to ArduPilot's motorboat SITL: docs/fidelity.md) and ArduPilot
Rover's firmware defaults (not SITL's rover.parm, which raises WP_SPEED to 5 m/s and WP_RADIUS
to 3 m; set those here to mimic a stock SITL).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from ..schema import bounded as _f  # short: every field below is one

__all__ = ["SimConfig", "PlantConfig", "DisturbanceConfig", "AutopilotConfig"]


@dataclass(frozen=True)
class PlantConfig:
    """The hull: surge (second order) and yaw-rate responses and Rover's limits
    (``sim/dynamics.py``, fitted to real SITL in docs/fidelity.md)."""

    tau_u_s: float = _f(0.6, 0.0, 60.0, exclusive=True,
                        help="surge response time (1 / natural frequency)")
    zeta_u: float = _f(0.55, 0.05, 10.0, help="surge damping ratio (< 1 overshoots)")
    tau_r_s: float = _f(0.2, 0.0, 60.0, exclusive=True, help="yaw-rate lag")
    u_max_m_s: float = _f(10.0, 0.1, 50.0, help="top speed ahead (SITL motorboat 10 m/s)")
    u_min_m_s: float = _f(-10.0, -50.0, 0.0, help="top speed astern (negative)")
    r_max_deg_s: float = _f(120.0, 1.0, 720.0, help="ATC_STR_RAT_MAX")
    turn_radius_m: float = _f(0.9, 0.0, 1000.0, exclusive=True, help="minimum turn radius")
    turn_max_g: float = _f(0.6, 0.0, 5.0, exclusive=True, help="ATC_TURN_MAX_G")


@dataclass(frozen=True)
class DisturbanceConfig:
    """What the ``realistic`` preset turns on (the ``calm`` preset zeroes all of it)."""

    current_m_s: float = _f(0.3, 0.0, 5.0, help="mean current speed")
    current_dir_deg: float = _f(90.0, -360.0, 360.0, help="direction the current flows to")
    current_sigma_m_s: float = _f(0.05, 0.0, 2.0, help="Gauss-Markov wander of each component")
    current_tau_s: float = _f(300.0, 0.0, 1e6, exclusive=True, help="current correlation time")
    gps_sigma_m: float = _f(1.0, 0.0, 100.0, help="GPS Gauss-Markov (OU) error per axis")
    gps_tau_s: float = _f(60.0, 0.0, 1e6, exclusive=True, help="GPS error correlation time")
    gps_white_m: float = _f(0.1, 0.0, 100.0, help="GPS white noise per axis (raw GPS only)")
    gps_vel_sigma_m_s: float = _f(0.05, 0.0, 10.0, help="GPS velocity white noise")
    heading_bias_deg: float = _f(1.0, -180.0, 180.0, help="compass bias")
    heading_white_deg: float = _f(0.5, 0.0, 90.0, help="compass white noise")


@dataclass(frozen=True)
class AutopilotConfig:
    """Boot values of the emulated Rover's parameters (a GCS may change them by PARAM_SET)."""

    wp_speed_m_s: float = _f(2.0, 0.0, 30.0, help="WP_SPEED")
    wp_radius_m: float = _f(2.0, 0.1, 1000.0, help="WP_RADIUS")
    cruise_speed_m_s: float = _f(2.0, 0.0, 30.0, help="CRUISE_SPEED")
    loit_radius_m: float = _f(2.0, 0.0, 1000.0, help="LOIT_RADIUS")
    fs_gcs_enable: int = field(default=0, metadata={"min": 0, "max": 2, "help": "FS_GCS_ENABLE"})
    fs_gcs_timeout_s: float = _f(5.0, 2.0, 120.0, help="FS_GCS_TIMEOUT")
    fs_timeout_s: float = _f(1.5, 0.0, 60.0, help="FS_TIMEOUT")
    fs_action: int = field(default=2, metadata={"min": 0, "max": 5, "help": "FS_ACTION"})
    gcs_sysid: int = field(default=255, metadata={"min": 1, "max": 255, "help": "SYSID_MYGCS"})
    stream_rate_hz: int = field(default=1, metadata={"min": 0, "max": 50, "help": "SRn_* rates"})
    position_ready_s: float = _f(0.0, 0.0, 600.0, help="boot time until the EKF has a position")


@dataclass(frozen=True)
class SimConfig:
    """The mock SITL's configuration (``sim:`` in configs/default.yaml)."""

    preset: Literal["calm", "realistic"] = "calm"
    hull_radius_m: float = _f(1.0, 0.0, 1000.0, help="hull circle used for collision truth")
    start_heading_deg: float | None = field(
        default=None, metadata={"min": -360.0, "max": 360.0, "help": "None: face the first goal"}
    )
    truth_rate_hz: float = _f(10.0, 0.0, 50.0, exclusive=True, help="truth track sample rate")
    sysid: int = field(default=1, metadata={"min": 1, "max": 254, "help": "SYSID_THISMAV"})
    tide_speed_m_s: float = _f(0.0, 0.0, 10.0, help="SIM_TIDE_SPEED at boot (as real SITL)")
    tide_dir_deg: float = _f(0.0, -360.0, 360.0, help="SIM_TIDE_DIR: where the tide comes FROM")
    plant: PlantConfig = field(default_factory=PlantConfig)
    realistic: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)

    def disturbances(self) -> DisturbanceConfig | None:
        """The disturbances in force: None for ``calm`` (all off, like ArduPilot SITL)."""
        return self.realistic if self.preset == "realistic" else None
