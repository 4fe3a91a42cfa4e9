"""The console's one line per event: readable, rounded, with units (issue 20 item 4)."""

from __future__ import annotations

from usv_guidance.cli.console import describe


def test_an_escape_reads_as_a_trap_and_where_the_boat_goes():
    line = describe({"type": "escape", "kind": "trap_detected", "time_boot_s": 395.66,
                     "position_ned": [481.33, 492.33], "enclosure": 0.4828,
                     "virtual_target": [513.77, 414.26], "cause": "local_minimum"})
    assert line == ("[  395.7 s] trap (local_minimum) at 481 N 492 E m, enclosure 0.48: "
                    "virtual target 85 m @ 293")


def test_warnings_say_so_and_figures_are_rounded():
    line = describe({"type": "clearance", "zone": "contact", "clearance_m": 0.987,
                     "position_ned": [372.1, 500.8], "time_boot_s": 475.6})
    assert line == "[  475.6 s] WARNING hull contact: 1.0 m from an obstacle at 372 N 501 E m"
    assert describe({"type": "mode_change", "to": "MANUAL", "by": "pilot",
                     "time_boot_s": 12.0}) == "[   12.0 s] mode MANUAL (by pilot)"
    assert describe({"type": "mission_complete", "legs": 2, "duration_s": 950.86,
                     "time_boot_s": None}) == "[    -    ] mission complete: 2 leg(s) in 951 s"


def test_records_not_for_people_stay_in_the_log_only():
    assert describe({"type": "telemetry", "rate_hz": 10.0}) is None
    assert describe({"type": "setpoint"}) is None
    # a field of an unexpected shape never breaks the console: the type is still shown
    assert describe({"type": "leg_reached", "leg": 1, "of": 2, "position_ned": "x",
                     "time_boot_s": 1.0}) == "[    1.0 s] leg_reached"
