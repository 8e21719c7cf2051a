"""Float64 reference of the 3-D attitude estimator "qkf", written from its definition (codegen/
attitude.py and the header comment of firmware/core/src/qkf.c), not from the C code:

* quaternions in Hamilton convention [w, x, y, z], q rotates body vectors into the navigation
  frame (NWU, z up): v_n = q v_b q*;
* propagation by the exact exponential map q <- q (x) Exp((w - b) T_s);
* corrections as exact rotations about navigation axes, q <- Exp(d) (x) q, and the same
  rotation applied to the low-passed navigation-frame accelerometer;
* vectors are rotated by the quaternion sandwich, angles are atan2 of exact quantities;
* each loop's gains from the covariance recursion of its two-state [angle error, bias] model
  written as matrices (P <- A P A' + Q, K = P C' / (C P C' + R), P <- (I - K C) P).

The C estimator uses second-order series and first-order corrections with a renormalisation;
both agree to well below the sensors' resolution, which is what tests/test_qkf.py checks over
whole recordings. Plain Python floats (math), so a 30 s recording at 286 Hz takes about a
second.
"""
from __future__ import annotations

import math


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def qexp(v):
    """Unit quaternion of the rotation vector v (rad)."""
    th = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if th < 1e-12:
        return (1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2])
    s = math.sin(0.5 * th) / th
    return (math.cos(0.5 * th), s * v[0], s * v[1], s * v[2])


def qnorm(q):
    n = math.sqrt(sum(c * c for c in q))
    return tuple(c / n for c in q)


def rotate(q, v):
    """q v q* for a 3-vector v."""
    p = qmul(qmul(q, (0.0, v[0], v[1], v[2])), (q[0], -q[1], -q[2], -q[3]))
    return p[1:]


def rotate_inv(q, v):
    return rotate((q[0], -q[1], -q[2], -q[3]), v)


def from_euler(roll, pitch, yaw):
    """Z-Y-X: q_z(yaw) (x) q_y(pitch) (x) q_x(roll)."""
    qz = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
    qy = (math.cos(0.5 * pitch), 0.0, math.sin(0.5 * pitch), 0.0)
    qx = (math.cos(0.5 * roll), math.sin(0.5 * roll), 0.0, 0.0)
    return qmul(qz, qmul(qy, qx))


def to_euler(q):
    """Z-Y-X roll, pitch, yaw of q (rad), from the rotated axes."""
    xb = rotate(q, (1.0, 0.0, 0.0))
    yb = rotate(q, (0.0, 1.0, 0.0))
    zb = rotate(q, (0.0, 0.0, 1.0))
    yaw = math.atan2(xb[1], xb[0])
    pitch = math.asin(max(-1.0, min(1.0, -xb[2])))
    roll = math.atan2(yb[2], zb[2])
    return roll, pitch, yaw


class AxisKF:
    """Covariance of one [angle error, bias] axis: A = [[1, -dt], [0, 1]], C = [1, 0]."""

    def __init__(self, dt, p0_angle, p0_bias):
        self.A = ((1.0, -dt), (0.0, 1.0))
        self.P = [[p0_angle, 0.0], [0.0, p0_bias]]

    def gains(self, q_angle, q_bias, r, measured, angle_only=False):
        """Predict, then update with the measurement of the angle (variance r). angle_only: the
        gain is [K0, 0] (the bias is measured otherwise, still), P by the Joseph form
        P <- (I - K C) P (I - K C)' + K r K'."""
        A, P = self.A, self.P
        AP = [[sum(A[i][k] * P[k][j] for k in range(2)) for j in range(2)] for i in range(2)]
        P = [[sum(AP[i][k] * A[j][k] for k in range(2)) for j in range(2)] for i in range(2)]
        P[0][0] += q_angle
        P[1][1] += q_bias
        K = (0.0, 0.0)
        if measured:
            S = P[0][0] + r
            K = (P[0][0] / S, 0.0 if angle_only else P[1][0] / S)
            IKC = [[1.0 - K[0], 0.0], [-K[1], 1.0]]
            M = [[sum(IKC[i][k] * P[k][j] for k in range(2)) for j in range(2)] for i in range(2)]
            P = [[sum(M[i][k] * IKC[j][k] for k in range(2)) + K[i] * r * K[j]
                  for j in range(2)] for i in range(2)]
        self.P = P
        return K

    def bias_measured(self, r):
        """Still: the gyro sample is a measurement of the bias (H = [0, 1], variance r). Only
        the bias is corrected (gain [0, k], k = P11 / (P11 + r)), so by the Joseph form
        P <- (I - K H) P (I - K H)' + K r K' the angle variance stays, the angle-bias
        covariance and the bias variance scale by 1 - k. Returns k."""
        P = self.P
        k = P[1][1] / (P[1][1] + r)
        P[0][1] *= 1.0 - k
        P[1][0] *= 1.0 - k
        P[1][1] *= 1.0 - k
        return k


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Qkf:
    """One estimator; p: the qkf_params_t fields (host.core.params.ParamSet.qkf)."""

    def __init__(self, p: dict, heading_offset_rad: float = 0.0):
        self.p = dict(p)
        self.offset = heading_offset_rad
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.bias = [0.0, 0.0, 0.0]
        self.started = False
        self.rest = False
        self.mag_disturbed = False
        self.acc_gated = False
        self.mag_heading_err = 0.0
        self.moving = False      # the caller's motion flag (wheel encoders): no rest while set
        self.rate_known = False  # the caller knows the body z rate (encoders): known_rate_z
        self.known_rate_z = 0.0
        self.still = False
        self.gyro_clipped = False   # the last gyro sample was at its range
        self.clip_off = False       # a reading beyond the range: the range is not this gyro's
        self.hard_iron = [0.0, 0.0, 0.0]   # adopted change of the magnetometer offset, body
        self.hi_cand = [0.0, 0.0, 0.0]     # candidate, learnt while the field is rejected
        self.hi_turn = 0.0                 # rad turned while learning it
        self.acc_var = 0.0      # low-passed horizontal spread of R(q) a about its low-pass
        self.mag_lp = [0.0, 0.0]  # low-pass of the horizontal R(q) (m - h)
        self.mag_var = 0.0      # low-passed product of consecutive deviations from mag_lp
        self.mag_dev = [0.0, 0.0]

    # -- pieces -------------------------------------------------------------------------------
    def _field(self, mn):
        """(norm, sine of the dip) of a navigation-frame field."""
        n = math.sqrt(mn[0] ** 2 + mn[1] ** 2 + mn[2] ** 2)
        return n, (mn[2] / n if n > 0.0 else 0.0)

    def _start(self, a, m):
        roll = math.atan2(a[1], a[2])
        pitch = math.atan2(-a[0], math.hypot(a[1], a[2]))
        level = rotate(from_euler(roll, pitch, 0.0), m)      # tilt-compensated field
        yaw = _wrap(math.atan2(-level[1], level[0]) - self.offset)
        self.q = from_euler(roll, pitch, yaw)
        self.lp = list(rotate(self.q, a))
        mn = rotate(self.q, m)
        self.ref = self._field(mn)
        self.mag_lp = [mn[0], mn[1]]
        self.mag_lp_a = 1.0
        self.field_lp = self.ref
        self.ref_n = 0
        self.cand = self.ref
        self.cand_n = 0
        self.gyr_lp = [0.0, 0.0, 0.0]
        self.acc_lp = list(a)
        self.rest_n = 0
        self.rejected = 0
        p = self.p
        self.kf_acc = AxisKF(p["dt_s"], p["r_acc"], p["p0_bias"])
        self.kf_mag = AxisKF(p["dt_s"], p["r_mag"], p["p0_bias"])
        self.started = True

    def _rest(self, g, a):
        p = self.p
        al = p["rest_lp_alpha"]
        self.gyr_lp = [l + al * (x - l) for l, x in zip(self.gyr_lp, g)]
        self.acc_lp = [l + al * (x - l) for l, x in zip(self.acc_lp, a)]
        dg = math.dist(g, self.gyr_lp)
        lg = math.hypot(*self.gyr_lp)
        da = math.dist(a, self.acc_lp)
        known = self.rate_known and abs(self.known_rate_z) < p["rest_gyro_rad_s"]
        quiet = ((not self.moving or known) and dg < p["rest_gyro_rad_s"]
                 and lg < p["rest_gyro_rad_s"] and da < p["rest_accel_m_s2"])
        self.rest_n = min(self.rest_n + 1, p["rest_samples"]) if quiet else 0
        self.still = self.rest_n >= p["rest_samples"]
        self.rest = self.still and not self.moving

    def _matches(self, shape, ref, scale=1.0):
        """Norm within the relative tolerance; dip within its tolerance, in the sine of the dip
        by the midpoint rule: |d sin(dip)| <= tol cos(mean dip)."""
        p = self.p
        cos_ref = math.sqrt(max(0.0, 1.0 - (0.5 * (shape[1] + ref[1])) ** 2))
        return (shape[0] > 0.0 and abs(shape[0] - ref[0]) <= scale * p["mag_norm_tol"] * ref[0]
                and abs(shape[1] - ref[1]) <= scale * p["mag_dip_tol_rad"] * cos_ref)

    def _heading(self, mn):
        """Heading innovation: the angle about z from the horizontal field to north."""
        p = self.p
        north = -self.offset                    # the field's heading in the navigation frame
        self.mag_heading_err = err = _wrap(north - math.atan2(mn[1], mn[0]))
        # innovation: sin of the error up to 90 deg, 2 - sin beyond (monotonic, no atan2 in C)
        e = (math.sin(err) if abs(err) <= math.pi / 2
             else math.copysign(2.0 - math.sin(abs(err)), err))
        lpa = p["mag_lp_alpha"]
        raw = self._field(mn)
        raw_ok = abs(raw[0] - self.ref[0]) <= p["mag_sample_tol"] * p["mag_norm_tol"] * self.ref[0]
        shape = self.field_lp = tuple(l + lpa * (x - l) for l, x in zip(self.field_lp, raw))
        al = p["mag_ref_alpha"]
        if raw_ok and self._matches(shape, self.ref):
            self.mag_disturbed = False
            self.cand_n = 0
            # start-up: the mean of the accepted field until that is slower than the low-pass
            if self.ref_n * al < 1.0:
                self.ref_n += 1
                a = min(1.0, max(al, 1.0 / self.ref_n))
            else:
                a = al
            self.ref = tuple(r + a * (s - r) for r, s in zip(self.ref, shape))
            return e
        self.mag_disturbed = True
        if self._matches(shape, self.cand):
            self.cand = tuple(r + al * (s - r) for r, s in zip(self.cand, shape))
            self.cand_n += 1
            if self.cand_n >= p["mag_new_samples"]:
                self.ref = self.cand
        else:
            self.cand, self.cand_n = shape, 0
        return 0.0

    def _hard_iron(self, m, w_norm):
        """Rejected field: the body-frame part of it (less the candidate offset) that the
        reference (norm, dip, north) does not explain is low-passed into the candidate, which
        is adopted once the sensor turned hard_iron_turn_rad and it explains the field."""
        p = self.p
        n, sdip = self.ref
        h = n * math.sqrt(max(0.0, 1.0 - sdip * sdip))
        north = -self.offset
        mn = rotate(self.q, [mi - ci for mi, ci in zip(m, self.hi_cand)])
        r = (mn[0] - h * math.cos(north), mn[1] - h * math.sin(north), mn[2] - n * sdip)
        rb = rotate_inv(self.q, r)
        self.hi_cand = [x + p["k_hard_iron"] * y for x, y in zip(self.hi_cand, rb)]
        self.hi_turn += w_norm * p["dt_s"]
        if (self.hi_turn >= p["hard_iron_turn_rad"]
                and math.hypot(*r) <= p["mag_norm_tol"] * n):
            self.hard_iron, self.hi_turn = list(self.hi_cand), 0.0
            # the field the spread is measured on changed: low-pass and spread restart
            self.mag_lp_a, self.mag_var, self.mag_dev = 1e9, 0.0, [0.0, 0.0]

    def _clip(self, g):
        """A gyro at its range: the propagation is unreliable, both angle variances grow by
        q_clip; a reading beyond the range turns the check off (not this gyro's range)."""
        p = self.p
        lim, peak = p.get("gyro_clip_rad_s", 0.0), max(abs(x) for x in g)
        self.gyro_clipped = False
        if peak < lim or not lim > 0.0 or self.clip_off:
            return
        if peak > p["gyro_beyond_rad_s"]:
            self.clip_off = True
            return
        self.gyro_clipped = True
        self.kf_acc.P[0][0] += p["q_clip"]
        self.kf_mag.P[0][0] += p["q_clip"]
        # the references' spread was measured through the propagation: it restarts
        self.acc_var = self.mag_var = 0.0

    # -- one sample ---------------------------------------------------------------------------
    def step(self, gyro, accel, mag):
        g, a, m = [float(x) for x in gyro], [float(x) for x in accel], [float(x) for x in mag]
        if not self.started:
            self._start(a, m)
            return self.q
        p = self.p
        dt = p["dt_s"]
        gk = g[:2] + [g[2] - self.known_rate_z if self.rate_known else g[2]]
        self._rest(gk, a)
        self._clip(g)
        w = [gi - bi for gi, bi in zip(g, self.bias)]
        self.q = qmul(self.q, qexp([wi * dt for wi in w]))

        # inclination: low-pass of the navigation-frame specific force
        an = rotate(self.q, a)
        al = p["acc_lp_alpha"]
        va = p.get("ref_var_alpha", 0.0)
        # the spread of each reference about its low-pass: a vector fixed in the world, seen
        # by an attitude that follows it, stays at the sensor's noise
        spread = (an[0] - self.lp[0]) ** 2 + (an[1] - self.lp[1]) ** 2
        if not self.gyro_clipped:       # (measured through a propagation known wrong)
            self.acc_var += va * (spread - self.acc_var)
        self.lp = [l + al * (x - l) for l, x in zip(self.lp, an)]
        n = math.hypot(*self.lp)
        off = abs(n - p["gravity_m_s2"]) > p["acc_gate_m_s2"]
        self.acc_gated = off and self.rejected < p["acc_recover_samples"]
        ex = ey = 0.0
        if self.acc_gated:
            self.rejected += 1
        else:
            if not off:
                self.rejected = 0
            # rotation taking lp/|lp| to z: axis lp x z, sin of the angle = |lp x z| / |lp|
            ex, ey = self.lp[1] / n, -self.lp[0] / n
        mc = [mi - hi for mi, hi in zip(m, self.hard_iron)]
        mn = rotate(self.q, mc)
        if not self.gyro_clipped:
            dx, dy = mn[0] - self.mag_lp[0], mn[1] - self.mag_lp[1]
            self.mag_lp_a = max(va, self.mag_lp_a / (1.0 + self.mag_lp_a))   # the mean, then va
            self.mag_lp = [self.mag_lp[0] + self.mag_lp_a * dx,
                           self.mag_lp[1] + self.mag_lp_a * dy]
            self.mag_var += va * (dx * self.mag_dev[0] + dy * self.mag_dev[1] - self.mag_var)
            self.mag_dev = [dx, dy]
        ez = self._heading(mn)
        if p.get("k_hard_iron", 0.0) > 0.0:
            if self.mag_disturbed:
                self._hard_iron(m, math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))
            else:
                self.hi_cand, self.hi_turn = list(self.hard_iron), 0.0

        # per-axis Kalman gains; the gyro's scale-factor error adds up coherently over a turn:
        # the angle variance grows in proportion to the rate about the loop's axes
        # (codegen/attitude.py): heading with the vertical part of R(q) (w - b), inclination
        # with the horizontal part
        wn = rotate(self.q, w)
        qa_z = p["q_angle"] * (1.0 + p["rate_gain"] * abs(wn[2]))
        qa_h = p["q_angle"] * (1.0 + p["rate_gain"] * math.hypot(wn[0], wn[1]))
        # each reference's measurement variance grows with its measured spread
        # (at rest the rest detector has checked the accelerometer's spread: its noise alone)
        ra = (p["r_acc_rest"] if self.rest
              else p["r_acc"] + p.get("acc_var_gain", 0.0) * self.acc_var)
        h2 = self.mag_lp[0] ** 2 + self.mag_lp[1] ** 2
        x = self.mag_var
        rm = p["r_mag"] + (p.get("mag_var_gain", 0.0) * x / h2 if x > 0.0 and h2 > 0.0 else 0.0)
        ka = self.kf_acc.gains(qa_h, p["q_bias"], ra, not self.acc_gated, self.still)
        km = self.kf_mag.gains(qa_z, p["q_bias"], rm, not self.mag_disturbed, self.still)
        d = (ka[0] * ex, ka[0] * ey, km[0] * ez)
        db = rotate_inv(self.q, (ka[1] * ex, ka[1] * ey, km[1] * ez))
        bmax = p["bias_max_rad_s"]
        self.bias = [max(-bmax, min(bmax, b + x)) for b, x in zip(self.bias, db)]
        if self.still:
            # the gyro less the known rate measures the bias: a Kalman update per nav axis
            # (horizontal axes with the inclination loop's covariance, vertical the heading's)
            kh = self.kf_acc.bias_measured(p["r_rest_bias"])
            kz = self.kf_mag.bias_measured(p["r_rest_bias"])
            nu = rotate(self.q, [g_i - b for g_i, b in zip(gk, self.bias)])
            db = rotate_inv(self.q, (kh * nu[0], kh * nu[1], kz * nu[2]))
            self.bias = [max(-bmax, min(bmax, b + x)) for b, x in zip(self.bias, db)]
        dq = qexp(d)
        self.q = qnorm(qmul(dq, self.q))
        self.lp = list(rotate(dq, self.lp))
        return self.q
