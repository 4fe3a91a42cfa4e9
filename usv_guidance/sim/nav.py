"""Rover's navigation controllers as the mock emulates them (AR_WPNav, AR_PosControl,
AR_AttitudeControl).

* GUIDED targets: AR_WPNav's position-controller input shaping, as Rover runs it for GUIDED
  (set_desired_location_expect_fast_update): a jerk-limited 2-D shaped target (AP_Math
  shape_pos_vel_accel_xy) starting at the boat with its velocity, AR_PosControl tracking it
  (sqrt-P on position, P on velocity, the target's acceleration fed forward).
* AUTO/RTL legs: a shaped target sliding along the leg at <= WP_SPEED with accel
  ATC_ACCEL_MAX (Rover uses S-curves there), tracked the same way.
* Both end in a desired forward speed (floored while a turn is needed) and a turn rate from
  lateral acceleration.
* Loiter (mode_loiter.cpp): drift inside LOIT_RADIUS, else drive back (reversing with
  LOIT_TYPE 0 when the point is behind) at a speed proportional to the distance.
* Heading-and-speed, turn-rate-and-speed and stop: GUIDED's velocity/heading sub-modes.

Every controller writes ``u_des`` (m/s) and ``r_des`` (rad/s), slew-limited like
AR_AttitudeControl: speed at ATC_ACCEL_MAX (not the first target after a stop), turn rate at
ATC_STR_ACC_MAX, lateral G at ATC_TURN_MAX_G. Inputs are the autopilot's own (EKF) view of the
boat, never the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..planner.geometry import wrap_pi
from .dynamics import G
from .params import ParamTable

__all__ = ["Navigator", "NavLimits", "Estimate", "sqrt_controller"]

_HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class NavLimits:
    """The parameters the controllers read, snapshotted from the table once per tick."""

    wp_speed: float  # waypoint speed in force: WP_SPEED or a DO_CHANGE_SPEED override
    default_speed: float  # WP_SPEED itself (get_speed_default(): loiter, velocity targets)
    wp_radius: float
    accel: float
    jerk: float  # WP_JERK, or the acceleration limit when 0 (AR_WPNav::init)
    stop_speed: float  # ATC_STOP_SPEED: at or below it the boat counts as stopped
    pos_p: float
    vel_p: float
    turn_g: float
    turn_radius: float
    ang_p: float
    rat_max: float
    acc_max: float
    loit_radius: float
    loit_gain: float
    loit_type: int

    @classmethod
    def from_params(cls, p: ParamTable, speed_override: float | None = None) -> NavLimits:
        accel = p["ATC_ACCEL_MAX"]
        if p["WP_ACCEL"] > 0:
            accel = min(accel, p["WP_ACCEL"])
        return cls(
            wp_speed=speed_override if speed_override is not None else p["WP_SPEED"],
            default_speed=p["WP_SPEED"],
            wp_radius=p["WP_RADIUS"],
            accel=max(accel, 1e-3),
            jerk=p["WP_JERK"] if p["WP_JERK"] > 0 else max(accel, 1e-3),
            stop_speed=p["ATC_STOP_SPEED"],
            pos_p=p["PSC_POS_P"],
            vel_p=p["PSC_VEL_P"],
            turn_g=p["ATC_TURN_MAX_G"],
            turn_radius=max(p["TURN_RADIUS"], 1e-3),
            ang_p=p["ATC_STR_ANG_P"],
            rat_max=math.radians(p["ATC_STR_RAT_MAX"]),
            acc_max=math.radians(p["ATC_STR_ACC_MAX"]),
            loit_radius=p["LOIT_RADIUS"],
            loit_gain=p["LOIT_SPEED_GAIN"],
            loit_type=int(p["LOIT_TYPE"]),
        )


@dataclass(frozen=True)
class Estimate:
    """The autopilot's (EKF) view: position m, velocity over ground m/s (NED), heading rad."""

    n: float
    e: float
    vn: float
    ve: float
    psi: float

    @property
    def speed(self) -> float:
        return math.hypot(self.vn, self.ve)


def sqrt_controller(error: float, p: float, accel: float, dt: float = 0.0) -> float:
    """AP_Math's sqrt controller: linear near zero, constant-deceleration far away; with
    ``dt`` > 0 never more than the error in one step."""
    if accel <= 0 or p <= 0:
        v = error * p
    else:
        linear = accel / (p * p)
        mag = abs(error)
        v = p * mag if mag <= linear else math.sqrt(2.0 * accel * (mag - 0.5 * linear))
        v = math.copysign(v, error)
    if dt > 0:
        v = min(max(v, -abs(error) / dt), abs(error) / dt)
    return v


def _limit_accel_dir(vel: tuple[float, float], acc: tuple[float, float],
                     acc_max: float) -> tuple[float, float]:
    """shape_vel_accel_xy()'s limit: within ``acc_max``, keeping 1/sqrt(2) of it for the
    component across the target velocity when the along-track part would take more."""
    an, ae = acc
    v = math.hypot(*vel)
    a = math.hypot(an, ae)
    if v <= 0.0:
        return (an, ae) if a <= acc_max else (an / a * acc_max, ae / a * acc_max)
    un, ue = vel[0] / v, vel[1] / v
    along = an * un + ae * ue
    xn, xe = an - along * un, ae - along * ue
    x = math.hypot(xn, xe)
    if along * along <= x * x:
        return (an, ae) if a <= acc_max else (an / a * acc_max, ae / a * acc_max)
    cap = acc_max / math.sqrt(2.0)
    if x > cap:
        xn, xe, x = xn / x * cap, xe / x * cap, cap
    room = math.sqrt(max(acc_max * acc_max - x * x, 0.0))
    along = min(max(along, -room), room)
    return xn + along * un, xe + along * ue


def _slew(value: float, target: float, step: float) -> float:
    return min(max(target, value - step), value + step)


class Navigator:
    """Controller state carried across ticks: the shaped target and the last outputs."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.u_des = 0.0
        self.r_des = 0.0
        self.dest: tuple[float, float] | None = None
        self._pt = (0.0, 0.0)  # shaped target position
        self._s = 0.0  # shaped target speed along its direction (legs)
        self._vt = (0.0, 0.0)  # shaped target velocity and acceleration (GUIDED, 2-D)
        self._at = (0.0, 0.0)
        self.psc = False
        self._speed_idle = True  # Rover's speed controller not running (see _speed)
        self.speed_control = False  # u_des is a speed over ground to hold (not motors off)
        self.wp_active = False
        self.fast = False
        self._leg_from = (0.0, 0.0)
        # reporting (NAV_CONTROLLER_OUTPUT)
        self.wp_dist = 0.0
        self.wp_bearing = 0.0
        self.nav_bearing = 0.0
        self.xtrack = 0.0

    # ------------------------------------------------------------------ waypoints
    def set_destination(self, dest: tuple[float, float], est: Estimate, lim: NavLimits,
                        fast: bool = False, psc: bool = False) -> None:
        """New destination. ``psc``: GUIDED's target, followed by AR_PosControl input shaping
        (set_desired_location_expect_fast_update: a carrot may move every tick); else a leg
        whose shaped target starts at the stopping point unless already active. ``fast``: keep
        speed through it (another waypoint follows): reached once the boat is within
        WP_RADIUS or past the line through it square to the leg."""
        self._leg_from = self._pt if self.wp_active else (est.n, est.e)
        self.fast = fast
        if psc and not (self.wp_active and self.psc):
            # AR_PosControl::init(): the shaped target starts at the boat, moving as it moves
            self._pt = (est.n, est.e)
            self._vt = (est.vn, est.ve)
            self._at = (0.0, 0.0)
        elif not psc and not self.wp_active:
            self._pt = self.stopping_point(est, lim)
            dn, de = dest[0] - self._pt[0], dest[1] - self._pt[1]
            d = math.hypot(dn, de)
            self._s = max(0.0, (est.vn * dn + est.ve * de) / d) if d > 1e-9 else 0.0
        self.psc = psc
        self.dest = dest
        self.wp_active = True

    def stop_wp(self) -> None:
        self.wp_active = False

    @property
    def shaped_target(self) -> tuple[float, float]:
        return self._pt

    def _shape_leg(self, lim: NavLimits) -> tuple[float, float, float, float, float, float]:
        """The leg's shaped target: slides to ``dest`` at <= WP_SPEED, 1-D along the leg."""
        assert self.dest is not None
        dt = self.dt
        dn_, de_ = self.dest
        tn, te = self._pt
        dn, de = dn_ - tn, de_ - te
        d = math.hypot(dn, de)
        vtn = vte = 0.0
        if d > 1e-9:
            s_allowed = lim.wp_speed if self.fast else min(lim.wp_speed,
                                                           math.sqrt(2.0 * lim.accel * d))
            self._s = max(0.0, _slew(self._s, s_allowed, lim.accel * dt))
            step = self._s * dt
            if step >= d:
                tn, te, self._s = dn_, de_, 0.0
            else:
                tn += dn / d * step
                te += de / d * step
                vtn, vte = dn / d * self._s, de / d * self._s
        else:
            tn, te, self._s = dn_, de_, 0.0
        self._pt = (tn, te)
        return tn, te, vtn, vte, 0.0, 0.0

    def _shape_psc(self, lim: NavLimits) -> tuple[float, float, float, float, float, float]:
        """AR_PosControl::input_pos_target(): the target's position, velocity and acceleration
        are projected one tick (update_pos_vel_accel_xy), then pulled toward ``dest`` by
        shape_pos_vel_accel_xy and shape_vel_accel_xy (AP_Math/control.cpp, Rover 4.5-4.7):
        a sqrt controller on position (gain jerk/2accel, accel/2) feeding one on velocity
        (gain jerk/accel, jerk-limited), the acceleration reached at <= WP_JERK."""
        assert self.dest is not None
        dt = self.dt
        (pn, pe), (vn, ve), (an, ae) = self._pt, self._vt, self._at
        pn += vn * dt + 0.5 * an * dt * dt
        pe += ve * dt + 0.5 * ae * dt * dt
        vn += an * dt
        ve += ae * dt
        acc, jerk = lim.accel, lim.jerk
        # velocity to correct position: half the jerk-derived gain and half the accel
        en, ee = self.dest[0] - pn, self.dest[1] - pe
        el = math.hypot(en, ee)
        cn = ce = 0.0
        if el > 0.0:
            c = min(sqrt_controller(el, 0.5 * jerk / acc, 0.5 * acc, dt), lim.wp_speed)
            cn, ce = en / el * c, ee / el * c
        # shape_vel_accel_xy: acceleration to correct velocity, sqrt-limited by jerk
        xn, xe = cn - vn, ce - ve
        xl = math.hypot(xn, xe)
        wan = wae = 0.0
        if xl > 0.0:
            w = sqrt_controller(xl, jerk / acc, jerk, dt)
            wan, wae = xn / xl * w, xe / xl * w
        wan, wae = _limit_accel_dir((cn, ce), (wan, wae), acc)
        dan, dae = wan - an, wae - ae
        dl = math.hypot(dan, dae)
        if dl > jerk * dt:  # shape_accel_xy: jerk limit
            dan, dae = dan / dl * jerk * dt, dae / dl * jerk * dt
        an, ae = an + dan, ae + dae
        self._pt, self._vt, self._at = (pn, pe), (vn, ve), (an, ae)
        return pn, pe, vn, ve, an, ae

    def update_wp(self, est: Estimate, lim: NavLimits) -> bool:
        """One tick toward ``dest``; True once reached (target on it, boat within WP_RADIUS)."""
        assert self.dest is not None
        dn_, de_ = self.dest
        tn, te, vtn, vte, atn, ate = self._shape_psc(lim) if self.psc else self._shape_leg(lim)
        # position controller (AR_PosControl::update)
        en, ee = tn - est.n, te - est.e
        e = math.hypot(en, ee)
        vcn, vce = vtn, vte
        if e > 1e-9:
            v = sqrt_controller(e, lim.pos_p, lim.accel)
            vcn += en / e * v
            vce += ee / e * v
        vc = math.hypot(vcn, vce)
        if vc > lim.wp_speed > 0:
            vcn *= lim.wp_speed / vc
            vce *= lim.wp_speed / vc
            vc = lim.wp_speed
        # velocity P plus the shaped target's acceleration as feed-forward
        acn = lim.vel_p * (vcn - est.vn) + atn
        ace = lim.vel_p * (vce - est.ve) + ate
        c, s = math.cos(est.psi), math.sin(est.psi)
        u_fwd = vcn * c + vce * s
        floor = min(vc, math.sqrt(0.5 * lim.turn_g * G * lim.turn_radius))
        self._speed(max(floor, u_fwd), est, lim)
        lat = -acn * s + ace * c
        self._turn(lat / max(abs(self.u_des), 1.0), est.speed, lim)
        # reporting
        bn, be = dn_ - est.n, de_ - est.e
        self.wp_dist = math.hypot(bn, be)
        self.wp_bearing = math.atan2(be, bn)
        self.nav_bearing = math.atan2(vce, vcn) if vc > 1e-6 else self.wp_bearing
        self.xtrack = 0.0
        if self.fast:
            ln, le = dn_ - self._leg_from[0], de_ - self._leg_from[1]
            past = (est.n - dn_) * ln + (est.e - de_) * le > 0  # beyond the finish line
            # the shaped target finished the leg (AR_WPNav: its S-curve), as Rover 4.7 passes
            return math.hypot(dn_ - tn, de_ - te) < 0.01 or past
        if self.psc:  # update_psc_input_shaping(): target within 1 cm, boat within WP_RADIUS
            return math.hypot(dn_ - tn, de_ - te) < 0.01 and e < lim.wp_radius
        return math.hypot(dn_ - tn, de_ - te) < 0.01 and self.wp_dist < lim.wp_radius

    def stopping_point(self, est: Estimate, lim: NavLimits) -> tuple[float, float]:
        """Current position plus the braking distance along the velocity."""
        v = est.speed
        if v < 1e-6:
            return (est.n, est.e)
        dist = v * v / (2.0 * lim.accel)
        return (est.n + est.vn / v * dist, est.e + est.ve / v * dist)

    # ------------------------------------------------------------------ other sub-modes
    def update_loiter(self, point: tuple[float, float], est: Estimate, lim: NavLimits) -> None:
        """mode_loiter.cpp: drift inside LOIT_RADIUS, drive back outside it."""
        dn, de = point[0] - est.n, point[1] - est.e
        d = math.hypot(dn, de)
        self.wp_dist = d
        if d <= lim.loit_radius:
            self._speed(0.0, est, lim)
            self._turn(0.0, est.speed, lim)
            return
        bearing = math.atan2(de, dn)
        self.wp_bearing = self.nav_bearing = bearing
        err = wrap_pi(bearing - est.psi)
        speed = min(lim.loit_gain * (d - lim.loit_radius), lim.default_speed)
        reverse = lim.loit_type == 2 or (lim.loit_type == 0 and abs(err) > _HALF_PI)
        if reverse:
            err = wrap_pi(bearing + math.pi - est.psi)
            speed = -speed
        speed *= 1.0 - 0.5 * min(abs(err) / _HALF_PI, 1.0)
        self._speed(speed, est, lim)
        self._heading(err, est.speed, lim)

    def update_heading(self, heading: float, speed: float, est: Estimate, lim: NavLimits) -> None:
        """Heading-and-speed: heading P controller, speed slew."""
        self.nav_bearing = heading
        self._speed(speed, est, lim)
        self._heading(wrap_pi(heading - est.psi), est.speed, lim)

    def update_rate(self, rate: float, speed: float, est: Estimate, lim: NavLimits) -> None:
        """Turn-rate-and-speed."""
        self._speed(speed, est, lim)
        self._turn(rate, est.speed, lim)

    def update_stop(self, est: Estimate, lim: NavLimits) -> None:
        """Brake to a stop, no steering."""
        self._speed(0.0, est, lim)
        self._turn(0.0, est.speed, lim)

    def idle(self) -> None:
        """Motors off (HOLD, disarmed, manual modes without a pilot): outputs zero at once."""
        self.u_des = 0.0
        self.r_des = 0.0
        self._speed_idle = True
        self.speed_control = False

    def _speed(self, target: float, est: Estimate, lim: NavLimits) -> None:
        """Mode::calc_throttle(): the desired speed slewed at ATC_ACCEL_MAX from the last one
        (AR_AttitudeControl::get_desired_speed_accel_limited), except when the speed controller
        has not run in the last 0.2 s: a boat stopped with a zero target is held by the stop
        controller instead, so the first target after a stop is taken whole."""
        self.speed_control = True
        if self._speed_idle:
            self.u_des = target
        else:
            self.u_des = _slew(self.u_des, target, lim.accel * self.dt)
        self._speed_idle = self.u_des == 0.0 and est.speed < lim.stop_speed

    # ------------------------------------------------------------------ turn-rate chain
    def _heading(self, err: float, speed: float, lim: NavLimits) -> None:
        rate = lim.ang_p * err
        cap = math.sqrt(2.0 * abs(err) * lim.acc_max)
        self._turn(min(max(rate, -cap), cap), speed, lim)

    def _turn(self, rate: float, speed: float, lim: NavLimits) -> None:
        g_lim = max(lim.turn_g * G / max(speed, 1.0), math.radians(1.0))
        rate = min(max(rate, -g_lim), g_lim)
        rate = min(max(rate, -lim.rat_max), lim.rat_max)
        self.r_des = _slew(self.r_des, rate, lim.acc_max * self.dt)
