"""Telemetry schedule of one link: ArduPilot's stream groups and per-message intervals.

Each link (ArduPilot "channel") has its own intervals. Defaults come from the SRn_* group rates
(1 Hz per group for Rover); HEARTBEAT is 1 Hz on every link regardless. REQUEST_DATA_STREAM sets
a whole group (dropping per-message overrides inside it, as ArduPilot re-initialises the
group's intervals), SET_MESSAGE_INTERVAL one message. Times are integer microseconds of sim time.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["LinkStreams", "GROUP_MESSAGES", "STREAM_IDS", "STREAMABLE", "HEARTBEAT_ID"]

HEARTBEAT_ID = 0

# Group -> MAVLink message ids the mock can produce, in ArduPilot's send order within a group.
GROUP_MESSAGES: dict[str, tuple[int, ...]] = {
    "RAW_SENS": (),
    # SYS_STATUS, MISSION_CURRENT, GPS_RAW_INT, NAV_CONTROLLER_OUTPUT, FENCE_STATUS,
    # POSITION_TARGET_GLOBAL_INT
    "EXT_STAT": (1, 42, 24, 62, 162, 87),
    "RC_CHAN": (36, 65),  # SERVO_OUTPUT_RAW, RC_CHANNELS
    "RAW_CTRL": (34,),  # RC_CHANNELS_SCALED (Rover's SERVO_OUT)
    "POSITION": (33, 32),  # GLOBAL_POSITION_INT, LOCAL_POSITION_NED
    "EXTRA1": (30,),  # ATTITUDE
    "EXTRA2": (74,),  # VFR_HUD
    "EXTRA3": (2, 193),  # SYSTEM_TIME, EKF_STATUS_REPORT
}

# MAV_DATA_STREAM id -> group (0 = ALL, handled by the caller).
STREAM_IDS: dict[int, str] = {1: "RAW_SENS", 2: "EXT_STAT", 3: "RC_CHAN", 4: "RAW_CTRL",
                              6: "POSITION", 10: "EXTRA1", 11: "EXTRA2", 12: "EXTRA3"}

# Messages that may be given an interval (grouped ones plus these extras), i.e. the ids that
# have an ArduPilot ap_message mapping in the mock.
# HEARTBEAT, GPS_GLOBAL_ORIGIN, BATTERY_STATUS, AUTOPILOT_VERSION, HOME_POSITION,
# EXTENDED_SYS_STATE
_EXTRA_STREAMABLE = (0, 49, 147, 148, 242, 245)
STREAMABLE: frozenset[int] = frozenset(
    [m for msgs in GROUP_MESSAGES.values() for m in msgs] + list(_EXTRA_STREAMABLE)
)
_GROUP_OF = {m: g for g, msgs in GROUP_MESSAGES.items() for m in msgs}
_MAX_INTERVAL_US = 60_000_000


class LinkStreams:
    """Which messages are due on one link, and when."""

    def __init__(self, group_rates_hz: Mapping[str, float], now_us: int) -> None:
        self._group_rate = {g: float(group_rates_hz.get(g, 0.0)) for g in GROUP_MESSAGES}
        self._override: dict[int, int] = {}  # msg id -> interval us (0 = off)
        self._interval: dict[int, int] = {}
        self._next: dict[int, int] = {}
        self._now = now_us
        self._rebuild()

    # ------------------------------------------------------------------ queries
    def interval_us(self, msg_id: int) -> int:
        """Current interval (0 = not streaming)."""
        return self._interval.get(msg_id, 0)

    def default_interval_us(self, msg_id: int) -> int:
        if msg_id == HEARTBEAT_ID:
            return 1_000_000
        group = _GROUP_OF.get(msg_id)
        return _rate_to_us(self._group_rate[group]) if group else 0

    def due(self, now_us: int) -> list[int]:
        """Message ids due at ``now_us`` (each at most once per call), in a fixed order."""
        self._now = now_us
        out = []
        for msg_id, interval in self._interval.items():
            nxt = self._next[msg_id]
            if now_us >= nxt:
                out.append(msg_id)
                nxt += interval
                self._next[msg_id] = nxt if nxt > now_us else now_us + interval
        return out

    # ------------------------------------------------------------------ changes
    def set_group_rate(self, group: str, rate_hz: float) -> None:
        """REQUEST_DATA_STREAM for one group."""
        self._group_rate[group] = rate_hz
        for m in GROUP_MESSAGES[group]:
            self._override.pop(m, None)
        self._rebuild()

    def set_interval(self, msg_id: int, interval_us: int) -> None:
        """SET_MESSAGE_INTERVAL semantics after validation: 0 default, -1 off, else clamped."""
        if interval_us == 0:
            self._override.pop(msg_id, None)
        elif interval_us < 0:
            self._override[msg_id] = 0
        else:
            self._override[msg_id] = min(max(interval_us, 1000), _MAX_INTERVAL_US)
        self._rebuild()

    def _rebuild(self) -> None:
        wanted: dict[int, int] = {}
        for msg_id in sorted(STREAMABLE):
            iv = self._override.get(msg_id, self.default_interval_us(msg_id))
            if iv > 0:
                wanted[msg_id] = iv
        for msg_id in wanted:
            if msg_id not in self._next or self._interval.get(msg_id) != wanted[msg_id]:
                self._next[msg_id] = self._now  # (re)start now
        self._interval = wanted
        self._next = {m: self._next[m] for m in wanted}


def _rate_to_us(rate_hz: float) -> int:
    if rate_hz <= 0:
        return 0
    return min(max(int(1_000_000 / rate_hz), 1000), _MAX_INTERVAL_US)
