"""The ``service:`` section of the config: :class:`ServiceConfig`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from ..planner.factory import PLANNERS
from ..schema import bounded as _f  # short names: ServiceConfig's fields are mostly these
from ..schema import bounded as _i

__all__ = ["ServiceConfig"]


@dataclass(frozen=True)
class ServiceConfig:
    """The ``service:`` section of the config (comments on each key in configs/default.yaml)."""

    autopilot_sysid: int = _i(1, 1, 255, "the autopilot's MAV_SYSID")
    autopilot_compid: int = _i(1, 1, 255, "the autopilot's component (1 = AUTOPILOT1)")
    source_sysid: int = _i(1, 1, 255, "our system id (a companion shares the vehicle's)")
    source_compid: int = _i(191, 1, 255, "MAV_COMP_ID_ONBOARD_COMPUTER")
    planner: str = field(default="improved", metadata={"choices": PLANNERS})
    clock: Literal["autopilot", "wall"] = "autopilot"
    heartbeat_rate_hz: float = _f(1.0, 0.1, 10.0)
    telemetry_rate_hz: float = _f(10.0, 0.5, 50.0)
    setpoint_rate_hz: float = _f(5.0, 1.0, 50.0)
    setpoint_frame: Literal["local_ned", "global_int"] = "local_ned"
    setpoint_mode: Literal["position", "velocity"] = "position"
    lookahead_m: float = _f(8.0, 0.5, 500.0)
    cruise_speed_m_s: float = _f(2.0, 0.1, 20.0, exclusive=True)
    max_speed_m_s: float = _f(3.0, 0.1, 20.0, exclusive=True)
    obstacle_margin_m: float = _f(3.0, 0.0, 100.0)
    hull_radius_m: float = _f(1.0, 0.0, 100.0, help="a reported position this close is a contact")
    fail_under_margin: bool = False  # a pass under obstacle_margin_m fails the mission too
    assist_margin_m: float = _f(5.0, 0.0, 100.0, help="AUTO-assist takes over below this")
    assist_lookahead_m: float = _f(15.0, 1.0, 5000.0)  # as AssistRules and default.yaml
    assist_lookahead_s: float = _f(7.0, 0.0, 3600.0)
    slow_zone_m: float = _f(15.0, 0.0, 1000.0, exclusive=True)
    min_speed_m_s: float = _f(0.75, 0.1, 20.0, exclusive=True)
    geofence_radius_m: float = _f(0.0, 0.0, 100000.0, help="0 = off; around the EKF origin")
    geofence_polygon_ned: tuple[tuple[float, float], ...] = ()
    use_autopilot_fence: bool = True
    charts: tuple[str, ...] = ()  # charts (GeoJSON/.shp/.gpkg/ENC), about the EKF origin
    chart_margin_m: float = _f(3000.0, 0.0, 100000.0, help="clip charts to boat+goals grown by")
    stale_timeout_s: float = _f(2.0, 0.1, 60.0, exclusive=True)
    connect_timeout_s: float = _f(30.0, 0.1, 3600.0, exclusive=True)
    command_timeout_s: float = _f(1.0, 0.05, 30.0, exclusive=True)
    command_retries: int = _i(5, 1, 20)
    ready_timeout_s: float = _f(0.0, 0.0, 86400.0, help="0 = wait for GUIDED+armed forever")
    readiness_timeout_s: float = _f(
        120.0, 0.0, 86400.0,
        help="how long a just-booted autopilot may take to set GUIDED and arm; 0 = forever")
    leg_no_progress_s: float = _f(
        1200.0, 0.0, 86400.0,
        help="a leg fails after this much autopilot time without a new closest approach to its "
             "goal; 0 = never")
    resume_on_guided: bool = False
    resume_after_stale_hold: bool = True
    start_on_guided: bool = True
    end_action: Literal["loiter", "hold", "rtl", "none"] = "loiter"
    exit_action: Literal["hold", "none"] = "hold"
    shutdown_timeout_s: float = _f(5.0, 0.1, 120.0, exclusive=True)
    statustext: bool = True
    named_value_float: bool = True
    fsync_events: bool = False
    tlog: bool = True
    signing_key_file: str = ""
    signing_required: bool = False

    def __post_init__(self) -> None:
        poly = self.geofence_polygon_ned
        if poly and len(poly) < 3:
            raise ValueError(f"geofence_polygon_ned: expected at least 3 vertices, got {len(poly)}")
        if self.max_speed_m_s < self.cruise_speed_m_s:
            raise ValueError(
                f"cruise_speed_m_s {self.cruise_speed_m_s} exceeds max_speed_m_s "
                f"{self.max_speed_m_s}"
            )
