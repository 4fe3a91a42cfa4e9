"""A peer's odd messages must never raise inside the autopilot: random field values for every
message type it handles (seeded), decoded from real MAVLink 2 bytes."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from usv_guidance.sim.autopilot import _HANDLERS

from .helpers import POS_ONLY, VEL_ONLY, Gcs, guided_armed, make

_INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
               "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1),
               "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**63 - 1),
               "int64_t": (-(2**63), 2**63 - 1)}


def _value(ftype: str, length: int, rng: np.random.Generator):
    if ftype == "char":
        return bytes(rng.integers(32, 127, size=max(length, 1)).tolist())
    if ftype in ("float", "double"):
        return float(rng.choice([0.0, 1.0, -1.0, 1e9, -1e9, float("nan"), float("inf"),
                                 rng.normal() * 100]))
    lo, hi = _INT_RANGES[ftype]
    return int(rng.choice([lo, hi, 0, 1, int(rng.integers(lo, hi, endpoint=True))]))


def random_message(cls, rng: np.random.Generator, targeted: bool):
    args: list = []
    for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths,
                                   strict=True):
        if targeted and name == "target_system":
            args.append(1)
        elif targeted and name == "target_component":
            args.append(int(rng.choice([0, 1])))
        elif length and ftype != "char":
            args.append([_value(ftype, length, rng) for _ in range(length)])
        else:
            args.append(_value(ftype, length, rng))
    return cls(*args)


_CLASSES = sorted({c for c in mav.mavlink_map.values() if c.msgname in _HANDLERS},
                  key=lambda c: c.msgname)


@pytest.mark.parametrize("cls", _CLASSES, ids=[c.msgname for c in _CLASSES])
def test_random_fields_never_raise(cls):
    rng = np.random.default_rng(abs(hash(cls.msgname)) % 2**32)
    ap, gcs = make()
    gcs.mode(15)
    for i in range(60):
        msg = random_message(cls, rng, targeted=i % 4 != 0)
        try:
            gcs.send(msg)
        except (ValueError, OverflowError, TypeError, struct.error):
            continue  # pymavlink itself refused to pack it: never on the wire
        if i % 10 == 0:
            gcs.run(0.2)
    gcs.run(1.0)  # and the boat still runs and talks
    assert gcs.take("HEARTBEAT")
    assert np.isfinite([ap.state.n, ap.state.e, ap.state.psi, ap.state.u, ap.state.r]).all()


_COMMAND_IDS = [16, 20, 176, 178, 179, 192, 224, 246, 300, 400, 410, 510, 511, 512, 520, 611]


@pytest.mark.parametrize("kind", ["long", "int"])
def test_random_command_params_always_get_an_ack(kind):
    rng = np.random.default_rng(7)
    ap, gcs = make()
    weird = [0.0, 1.0, -1.0, 2.0, 15.0, 1e9, -1e9, float("nan"), float("inf"), 0.5]
    for i in range(400):
        cmd = int(rng.choice(_COMMAND_IDS))
        p = [float(rng.choice(weird)) for _ in range(7)]
        gcs.clear()
        if kind == "long":
            gcs.send(mav.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        else:
            x, y = (int(rng.integers(-2**31, 2**31)) for _ in range(2))
            gcs.send(mav.MAVLink_command_int_message(1, 1, int(rng.choice([0, 3, 5, 6])), cmd,
                                                     0, 0, *p[:4], x, y, p[6]))
        acks = [m for m in gcs.inbox if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert len(acks) == 1, (cmd, p)
        if cmd == 246 and acks[0].result == 0:
            gcs.run(2.5)  # a reboot: deaf while it boots
        elif i % 20 == 0:
            gcs.run(0.5)
    gcs.run(3.0)
    assert gcs.take("HEARTBEAT")
    assert np.isfinite([ap.state.n, ap.state.e, ap.state.psi, ap.state.u, ap.state.r]).all()


def test_many_links_and_peers():
    ap, gcs = make()
    others = [Gcs(ap, sysid=s) for s in (2, 200, 254)]
    for g in [gcs, *others]:
        assert g.mode(4) == 0
    gcs.run(1.0)
    for g in others:
        g.collect()
        assert g.take("HEARTBEAT")


def test_absurd_values_where_they_are_used():
    """Targets off the globe, NaN speeds and huge offsets are refused, not flown."""
    ap, gcs = guided_armed()
    gcs.local(POS_ONLY, x=1e9, y=0)  # 9000 degrees north: off the globe
    gcs.local(POS_ONLY, x=float("nan"), y=0)
    gcs.local(VEL_ONLY, vx=float("inf"), vy=0)
    assert ap.guided.sub == "loiter"
    gcs.local(POS_ONLY, x=50, y=0)
    assert gcs.long(178, 1, float("nan")) == 4  # FAILED, speed unchanged
    assert gcs.long(178, 1, 1e9) == 0  # accepted (ArduPilot has no upper bound)...
    gcs.run(5)
    assert 0 < ap.state.u <= 10.0  # ...but the hull tops out at its u_max
