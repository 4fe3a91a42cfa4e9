"""The emulated Rover's parameter table (names as in Rover <= 4.6).

Values are kept as float (what PARAM_VALUE carries); integer parameters are rounded on set, as
ArduPilot's AP_Int* types do. Unknown names are ignored on read and set, as ArduPilot does.
Only a few parameters change behaviour (see :class:`~usv_guidance.sim.autopilot.Autopilot`);
the rest are there so a GCS parameter download looks like Rover's.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav

from .config import SimConfig

__all__ = ["ParamTable", "REAL32", "INT8", "INT16", "INT32"]

INT8, INT16 = mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_INT16
INT32, REAL32 = mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_REAL32

_STREAM_GROUPS = ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2",
                  "EXTRA3", "PARAMS", "ADSB")
N_SERIAL_STREAM_SETS = 4  # SR0..SR3: one per link, in link order


def _defaults(cfg: SimConfig) -> dict[str, tuple[float, int]]:
    ap = cfg.autopilot
    table: dict[str, tuple[float, int]] = {
        "FRAME_CLASS": (2, INT8),  # 2 = boat (motorboat.parm)
        "FRAME_TYPE": (0, INT8),
        "SYSID_THISMAV": (cfg.sysid, INT16),
        "SYSID_MYGCS": (ap.gcs_sysid, INT16),
        "SYSID_ENFORCE": (0, INT8),
        "INITIAL_MODE": (0, INT8),
        "WP_SPEED": (ap.wp_speed_m_s, REAL32),
        "WP_RADIUS": (ap.wp_radius_m, REAL32),
        "WP_ACCEL": (0.0, REAL32),
        "WP_JERK": (0.0, REAL32),
        "WP_PIVOT_ANGLE": (60, INT16),
        "WP_PIVOT_RATE": (60, INT16),
        "WP_PIVOT_DELAY": (0.0, REAL32),
        "CRUISE_SPEED": (ap.cruise_speed_m_s, REAL32),
        "CRUISE_THROTTLE": (50, INT8),
        "SPEED_MAX": (0.0, REAL32),
        "TURN_RADIUS": (cfg.plant.turn_radius_m, REAL32),
        "LOIT_RADIUS": (ap.loit_radius_m, REAL32),
        "LOIT_TYPE": (0, INT8),
        "LOIT_SPEED_GAIN": (0.5, REAL32),
        "GUID_OPTIONS": (0, INT32),
        "GUID_TIMEOUT": (3.0, REAL32),
        "RTL_SPEED": (0.0, REAL32),
        "MIS_DONE_BEHAVE": (0, INT8),
        "MIS_RESTART": (0, INT8),  # AUTO resumes the mission (1: restarts it)
        "FS_ACTION": (ap.fs_action, INT8),
        "FS_TIMEOUT": (ap.fs_timeout_s, REAL32),
        "FS_GCS_ENABLE": (ap.fs_gcs_enable, INT8),
        "FS_GCS_TIMEOUT": (ap.fs_gcs_timeout_s, REAL32),
        "FS_THR_ENABLE": (0, INT8),  # the mock has no RC receiver
        "FS_OPTIONS": (0, INT32),
        "FS_EKF_ACTION": (1, INT8),
        "FS_CRASH_CHECK": (0, INT8),
        "ARMING_CHECK": (1, INT32),
        "ARMING_REQUIRE": (1, INT8),
        "FENCE_ENABLE": (0, INT8),
        "FENCE_ACTION": (1, INT8),
        "FENCE_TYPE": (6, INT8),
        "ATC_ACCEL_MAX": (1.0, REAL32),
        "ATC_DECEL_MAX": (0.0, REAL32),
        "ATC_TURN_MAX_G": (cfg.plant.turn_max_g, REAL32),
        "ATC_STR_ANG_P": (2.0, REAL32),
        "ATC_STR_RAT_MAX": (cfg.plant.r_max_deg_s, REAL32),
        "ATC_STR_ACC_MAX": (120.0, REAL32),
        "ATC_STOP_SPEED": (0.1, REAL32),
        "ATC_BRAKE": (1, INT8),
        "PSC_POS_P": (0.2, REAL32),
        "PSC_VEL_P": (1.0, REAL32),
        "STICK_MIXING": (0, INT8),
        # The simulator's tide (libraries/SITL/SITL.cpp), set over MAVLink as on real SITL:
        # speed m/s and the direction it comes FROM, applied only while armed (sim/dynamics.py).
        "SIM_TIDE_SPEED": (cfg.tide_speed_m_s, REAL32),
        "SIM_TIDE_DIR": (cfg.tide_dir_deg, REAL32),
    }
    for i in range(N_SERIAL_STREAM_SETS):
        for group in _STREAM_GROUPS:
            rate = 10 if group == "PARAMS" else (0 if group == "ADSB" else ap.stream_rate_hz)
            table[f"SR{i}_{group}"] = (rate, INT16)
    return table


class ParamTable:
    """Name -> (value, MAV_PARAM_TYPE), in a fixed (sorted) order for PARAM_VALUE indices."""

    def __init__(self, cfg: SimConfig) -> None:
        self._values: dict[str, list[float | int]] = {
            name: [float(v), t] for name, (v, t) in sorted(_defaults(cfg).items())
        }
        self._names = list(self._values)
        self.version = 0  # bumped by every successful set, so readers can cache derived values
        self._index = {name: i for i, name in enumerate(self._names)}

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def __getitem__(self, name: str) -> float:
        return float(self._values[name][0])

    def index(self, name: str) -> int:
        return self._index[name]

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def type_of(self, name: str) -> int:
        return int(self._values[name][1])

    def set(self, name: str, value: float) -> bool:
        """Store ``value`` (rounded for integer types); False for unknown names or non-finite."""
        entry = self._values.get(name)
        if entry is None or not math.isfinite(value):
            return False
        entry[0] = float(value) if entry[1] == REAL32 else float(round(value))
        self.version += 1
        return True

    def stream_rates(self, link_index: int) -> dict[str, float]:
        """The SRn_* group rates (Hz) for link number ``link_index`` (links past SR3 use SR3)."""
        i = min(link_index, N_SERIAL_STREAM_SETS - 1)
        return {g: self[f"SR{i}_{g}"] for g in _STREAM_GROUPS}
