"""The simulator's tide, SIM_TIDE_SPEED / SIM_TIDE_DIR, as real SITL has it: set over MAVLink,
the direction it comes from, applied only while armed (libraries/SITL/SIM_Sailboat.cpp)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.sim.dynamics import tide_velocity

from .helpers import Gcs, make

HOLD = 4
REAL32 = mav.MAV_PARAM_TYPE_REAL32


@pytest.mark.parametrize(("from_deg", "expect"), [
    (0.0, (-1.0, 0.0)),  # from the north: flows south
    (90.0, (0.0, -1.0)),  # from the east: flows west
    (270.0, (0.0, 1.0)),
    (45.0, (-math.sqrt(0.5), -math.sqrt(0.5))),
])
def test_tide_comes_from_its_direction(from_deg, expect):
    n, e = tide_velocity(1.0, from_deg, armed=True)
    assert n == pytest.approx(expect[0], abs=1e-12)
    assert e == pytest.approx(expect[1], abs=1e-12)
    assert tide_velocity(1.0, from_deg, armed=False) == (0.0, 0.0)


def _set(gcs: Gcs, name: str, value: float) -> float:
    gcs.clear()
    gcs.send(mav.MAVLink_param_set_message(gcs.ap.sysid, 1, name.encode(), value, REAL32))
    echo = [m for m in gcs.take("PARAM_VALUE") if m.param_id == name]
    assert echo, f"no PARAM_VALUE echo for {name}"
    return echo[-1].param_value


def _position(ap) -> tuple[float, float]:
    return ap.plant.state.n, ap.plant.state.e


def test_boat_drifts_with_the_tide_only_while_armed():
    ap, gcs = make()
    assert _set(gcs, "SIM_TIDE_SPEED", 0.8) == pytest.approx(0.8)
    assert _set(gcs, "SIM_TIDE_DIR", 270.0) == pytest.approx(270.0)  # from the west
    gcs.run(5.0)
    assert math.hypot(*_position(ap)) < 0.01  # disarmed: the tide is off, as on real SITL
    assert gcs.mode(HOLD) == 0
    assert gcs.arm() == 0
    n0, e0 = _position(ap)
    gcs.run(20.0)
    n1, e1 = _position(ap)
    # HOLD on a boat leaves the motor idle: it drifts east at the tide's speed
    assert (e1 - e0) / 20.0 == pytest.approx(0.8, rel=0.02)
    assert abs(n1 - n0) < 0.2
    vn, ve = ap.plant.vn, ap.plant.ve
    assert (vn, ve) == pytest.approx((0.0, 0.8), abs=0.02)  # ground velocity carries it
