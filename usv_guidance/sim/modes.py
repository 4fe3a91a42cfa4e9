"""Rover's mode numbers (Rover/mode.h) and the mode properties the mock needs."""

from __future__ import annotations

__all__ = ["MODE_NAMES", "MODE_NUMBERS", "MANUAL", "ACRO", "STEERING", "HOLD", "LOITER",
           "SIMPLE", "AUTO", "RTL", "SMART_RTL", "GUIDED", "INITIALISING", "ENTERABLE",
           "AUTOPILOT_MODES", "MANUAL_INPUT", "NEEDS_POSITION", "NEEDS_VELOCITY", "NOT_ARMABLE"]

MODE_NAMES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW",
              7: "SIMPLE", 8: "DOCK", 9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL",
              15: "GUIDED", 16: "INITIALISING"}
MODE_NUMBERS = {v: k for k, v in MODE_NAMES.items()}
MANUAL, ACRO, STEERING, HOLD, LOITER, SIMPLE, AUTO, RTL, SMART_RTL, GUIDED, INITIALISING = (
    0, 1, 3, 4, 5, 7, 10, 11, 12, 15, 16)
# The mock can enter these (FOLLOW, DOCK and CIRCLE need features it does not have)
ENTERABLE = frozenset({MANUAL, ACRO, STEERING, HOLD, LOITER, SIMPLE, AUTO, RTL, SMART_RTL,
                       GUIDED})
AUTOPILOT_MODES = frozenset({AUTO, GUIDED, LOITER, RTL, SMART_RTL, 6, 8, 9})  # GUIDED_ENABLED
MANUAL_INPUT = frozenset({MANUAL, ACRO, STEERING, INITIALISING})  # MANUAL_INPUT_ENABLED
NEEDS_POSITION = frozenset({AUTO, GUIDED, LOITER, RTL, SMART_RTL})
NEEDS_VELOCITY = frozenset({ACRO, STEERING})
NOT_ARMABLE = frozenset({RTL, SMART_RTL, INITIALISING})
