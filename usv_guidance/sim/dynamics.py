"""The boat in the water: a second-order surge and first-order yaw-rate plant, and its disturbances.

The plant step and the disturbance/sensor-error states of
6.1/6.4: a Gauss-Markov current, a GPS Ornstein-Uhlenbeck error plus white noise, and a compass
bias plus white noise. Everything is scalar float math on a fixed tick; no wall clock.

RNG: one integer seed feeds ``numpy.random.SeedSequence``, which spawns one child stream per
noise source in a fixed order. Each stream is drawn exactly once per tick whether or not its
source is enabled, so switching one source on never shifts the others.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .config import DisturbanceConfig, PlantConfig

__all__ = ["BoatState", "Plant", "Disturbances", "tide_velocity", "drift_ground_speed",
           "wrap_2pi", "G", "DT_US"]

G = 9.80665
DT_US = 20_000  # one 50 Hz tick of the autopilot and the plant
_TWO_PI = 2.0 * math.pi


def tide_velocity(speed_m_s: float, from_deg: float, armed: bool) -> tuple[float, float]:
    """ArduPilot SITL's tide as a (north, east) ground velocity, m/s.

    As ``Sailboat::update`` (libraries/SITL/SIM_Sailboat.cpp): ``-speed * (cos, sin)`` of
    SIM_TIDE_DIR, the direction the tide comes from, added to the water-relative velocity only
    while armed (a disarmed boat does not drift on real SITL either). ``Disturbances``'
    ``current_dir_deg`` is the other convention, the direction the current flows to.
    """
    if not armed or speed_m_s == 0.0:
        return 0.0, 0.0
    d = math.radians(from_deg)
    return -math.cos(d) * speed_m_s, -math.sin(d) * speed_m_s


def drift_ground_speed(drift_n: float, drift_e: float, psi: float) -> float:
    """The water's velocity along the heading: what Rover's speed loop makes up for.

    AR_AttitudeControl::get_throttle_out_speed closes the loop on the AHRS forward speed, the
    speed over ground along the heading, so a boat told 2 m/s makes 2 m/s over ground into a
    head tide (its integrator settles within a second or two: real SITL runs speed_step in a
    1 m/s head tide in 20.5 s, 20.7 s in still water). The plant's surge ``u`` is through the
    water, so the mock subtracts this from the desired speed while its speed loop runs.
    """
    return drift_n * math.cos(psi) + drift_e * math.sin(psi)


def wrap_2pi(a: float) -> float:
    """Angle wrapped to [0, 2 pi)."""
    return a % _TWO_PI


@dataclass
class BoatState:
    """True state: position [n, e] m from the frame origin, heading psi rad (0 = north,
    clockwise), surge u m/s through the water, yaw rate r rad/s (+ = starboard)."""

    n: float = 0.0
    e: float = 0.0
    psi: float = 0.0
    u: float = 0.0
    r: float = 0.0


class Plant:
    """Section 6.2, fitted to real SITL (docs/fidelity.md): second-order surge (Rover's speed loop
    overshoots), a yaw-rate lag, Rover's turn limits, exact arc kinematics."""

    def __init__(self, cfg: PlantConfig, state: BoatState, dt: float) -> None:
        self.cfg = cfg
        self.state = state
        self.dt = dt
        # surge: Rover's speed PID closed around the hull, a second-order response (natural
        # period tau_u, damping zeta_u < 1 overshoots as real SITL does)
        self._wn = 1.0 / cfg.tau_u_s
        self._du = 0.0  # surge acceleration
        self._kr = 1.0 - math.exp(-dt / cfg.tau_r_s)
        self._r_max = math.radians(cfg.r_max_deg_s)
        self._a_lat = cfg.turn_max_g * G
        # velocity over ground of the last step (water velocity + drift), NED m/s
        self.vn = 0.0
        self.ve = 0.0

    def rate_limit(self, u: float) -> float:
        """Largest |r| the hull can turn at surge u: no turning at rest (rudder boat)."""
        return min(self._r_max, abs(u) / self.cfg.turn_radius_m, self._a_lat / max(abs(u), 1.0))

    def step(self, u_cmd: float, r_cmd: float, drift_n: float, drift_e: float) -> None:
        """Advance one tick with commanded surge/yaw rate and an earth-frame drift (m/s)."""
        s = self.state
        cfg = self.cfg
        dt = self.dt
        u_c = min(max(u_cmd, cfg.u_min_m_s), cfg.u_max_m_s)
        wn, z = self._wn, cfg.zeta_u
        # semi-implicit Euler, sub-stepped so a short tau_u stays stable at 50 Hz
        n_sub = max(4, math.ceil(dt * wn * 20.0))
        h = dt / n_sub
        for _ in range(n_sub):
            self._du += (wn * wn * (u_c - s.u) - 2.0 * z * wn * self._du) * h
            s.u += self._du * h
        r_lim = self.rate_limit(s.u)
        s.r += (min(max(r_cmd, -r_lim), r_lim) - s.r) * self._kr
        s.r = min(max(s.r, -r_lim), r_lim)
        psi0 = s.psi
        if abs(s.r) > 1e-6:
            psi1 = psi0 + s.r * dt
            dn = (s.u / s.r) * (math.sin(psi1) - math.sin(psi0))
            de = (s.u / s.r) * (math.cos(psi0) - math.cos(psi1))
        else:
            psi1 = psi0
            dn = s.u * dt * math.cos(psi0)
            de = s.u * dt * math.sin(psi0)
        s.n += dn + drift_n * dt
        s.e += de + drift_e * dt
        s.psi = wrap_2pi(psi1)
        self.vn = s.u * math.cos(s.psi) + drift_n
        self.ve = s.u * math.sin(s.psi) + drift_e


class _Normals:
    """Standard normal draws from one child stream, taken in blocks for speed (deterministic)."""

    _BLOCK = 1024

    def __init__(self, seq: np.random.SeedSequence) -> None:
        self._rng = np.random.default_rng(seq)
        self._buf: list[float] = []
        self._i = 0

    def draw(self) -> float:
        if self._i >= len(self._buf):
            self._buf = self._rng.standard_normal(self._BLOCK).tolist()
            self._i = 0
        x = self._buf[self._i]
        self._i += 1
        return x


# Fixed order: adding a stream at the end never changes the earlier ones.
_STREAMS = ("gps_n", "gps_e", "gps_wn", "gps_we", "vel_n", "vel_e", "heading",
            "current_n", "current_e")


class Disturbances:
    """Current, GPS and compass errors; ``cfg=None`` is the calm preset (all zero).

    Attributes after each :meth:`step`: ``cn, ce`` current (m/s, NED), ``gps_en, gps_ee`` the
    correlated GPS error (m), ``gps_wn, gps_we`` white GPS error (m), ``vel_wn, vel_we`` GPS
    velocity noise (m/s), ``heading_err`` compass error (rad).
    """

    def __init__(self, cfg: DisturbanceConfig | None, seed: int, dt: float) -> None:
        self.cfg = cfg
        children = np.random.SeedSequence(seed).spawn(len(_STREAMS))
        self._n = {name: _Normals(seq) for name, seq in zip(_STREAMS, children, strict=True)}
        self._draws = [self._n[name] for name in _STREAMS]
        self.dt = dt
        self.cn = self.ce = 0.0
        self.gps_en = self.gps_ee = 0.0
        self.gps_wn = self.gps_we = 0.0
        self.vel_wn = self.vel_we = 0.0
        self.heading_err = 0.0
        if cfg is None:
            self._gps_a = self._gps_b = self._cur_a = self._cur_b = 0.0
            self._mean_n = self._mean_e = 0.0
            return
        # Exact OU discretisation: x <- a x + b w, stationary sigma preserved.
        self._gps_a = math.exp(-dt / cfg.gps_tau_s)
        self._gps_b = cfg.gps_sigma_m * math.sqrt(1.0 - self._gps_a**2)
        self._cur_a = math.exp(-dt / cfg.current_tau_s)
        self._cur_b = cfg.current_sigma_m_s * math.sqrt(1.0 - self._cur_a**2)
        d = math.radians(cfg.current_dir_deg)
        self._mean_n = cfg.current_m_s * math.cos(d)
        self._mean_e = cfg.current_m_s * math.sin(d)
        self.cn, self.ce = self._mean_n, self._mean_e
        self._dn = self._de = 0.0  # current deviation from its mean

    def step(self) -> None:
        """One tick: every stream is drawn once, enabled or not."""
        w = [s.draw() for s in self._draws]
        cfg = self.cfg
        if cfg is None:
            return
        self.gps_en = self._gps_a * self.gps_en + self._gps_b * w[0]
        self.gps_ee = self._gps_a * self.gps_ee + self._gps_b * w[1]
        self.gps_wn = cfg.gps_white_m * w[2]
        self.gps_we = cfg.gps_white_m * w[3]
        self.vel_wn = cfg.gps_vel_sigma_m_s * w[4]
        self.vel_we = cfg.gps_vel_sigma_m_s * w[5]
        self.heading_err = math.radians(cfg.heading_bias_deg + cfg.heading_white_deg * w[6])
        self._dn = self._cur_a * self._dn + self._cur_b * w[7]
        self._de = self._cur_a * self._de + self._cur_b * w[8]
        self.cn = self._mean_n + self._dn
        self.ce = self._mean_e + self._de


class LagBuffer:
    """The true position ``lag_ticks`` ago (GPS latency)."""

    def __init__(self, lag_ticks: int, n: float, e: float) -> None:
        size = lag_ticks + 1
        self._q: deque[tuple[float, float]] = deque([(n, e)] * size, maxlen=size)

    def push(self, n: float, e: float) -> tuple[float, float]:
        self._q.append((n, e))
        return self._q[0]
