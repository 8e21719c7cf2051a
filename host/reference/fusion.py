"""Kalman filters, attitude and accelerometer conditioning in float64 (5.1-5.24, 4.9-4.23)."""
from __future__ import annotations

import numpy as np


def wrap_pi(a):
    """Angle to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


class KalmanFilter:
    """Linear KF (5.1.1). steady=True applies the fixed gain K_ss, as the thesis firmware does."""

    def __init__(self, model, x0=None):
        self.A = np.asarray(model.A, float)
        self.B = np.asarray(model.B, float).reshape(self.A.shape[0], -1)
        self.C = np.asarray(model.C, float)
        self.Q = np.asarray(model.Q, float)
        self.R = np.atleast_2d(np.asarray(model.R, float))
        self.K = np.asarray(model.K_ss, float).reshape(self.A.shape[0], -1)
        self.steady = bool(model.steady)
        n = self.A.shape[0]
        self.x = np.zeros(n) if x0 is None else np.asarray(x0, float).copy()
        self.P = np.asarray(model.P0, float).copy()

    def predict(self, u=None):
        self.x = self.A @ self.x
        if u is not None and self.B.size:
            self.x = self.x + self.B @ np.atleast_1d(u)
        if not self.steady:
            self.P = self.A @ self.P @ self.A.T + self.Q

    def innovation(self, y):
        return np.atleast_1d(y) - self.C @ self.x

    def update(self, innov):
        if not self.steady:
            S = self.C @ self.P @ self.C.T + self.R
            self.K = self.P @ self.C.T @ np.linalg.inv(S)
            P = (np.eye(len(self.x)) - self.K @ self.C) @ self.P
            self.P = 0.5 * (P + P.T)
        self.x = self.x + self.K @ np.atleast_1d(innov)


def calibrate(calib, gyro, accel, mag):
    """(4.24), (4.25), (4.30)."""
    return (np.asarray(gyro) + calib.gyro_offset_rad_s,
            np.asarray(accel) + calib.accel_offset_m_s2,
            calib.mag_soft_iron_inv @ (np.asarray(mag) - calib.mag_hard_iron))


def accel_roll_pitch(a):
    """Roll (4.11) and pitch (4.13), quadrant-safe."""
    ax, ay, az = a
    return np.arctan2(ay, az), np.arctan2(-ax, np.hypot(ay, az))


def _deroll_depitch(v, roll, pitch):
    """R_theta R_psi v, the de-rotation of (4.21)."""
    Rpsi = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    Rth = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
    return Rth @ Rpsi @ np.asarray(v, float)


def mag_yaw(mag, roll, pitch):
    """Tilt-compensated yaw (4.23) with atan2 for the full circle."""
    b = _deroll_depitch(mag, roll, pitch)
    return np.arctan2(-b[1], b[0])


def level_accel(accel, roll, pitch, g):
    """Gravity-free specific force in the level frame (4.9, 4.14)."""
    lv = _deroll_depitch(accel, roll, pitch)
    lv[2] -= g
    return lv


class YawFusion:
    """(5.19) with the wrap of Appendix A."""

    def __init__(self, model, yaw0):
        self.kf = KalmanFilter(model, [wrap_pi(yaw0), 0.0])
        self.dt = float(np.asarray(model.B).ravel()[0])
        self.gyro_only = float(wrap_pi(yaw0))

    def step(self, gyro_z, mag_yaw_rad):
        self.gyro_only = float(wrap_pi(self.gyro_only + self.dt * gyro_z))
        self.kf.predict([gyro_z])
        self.kf.x[0] = wrap_pi(self.kf.x[0])
        self.kf.update([wrap_pi(mag_yaw_rad - self.kf.x[0])])
        self.kf.x[0] = wrap_pi(self.kf.x[0])
        return float(self.kf.x[0])


class TiltFusion:
    """(5.21): states [theta, b_theta, psi, b_psi], inputs [gyro_y, gyro_x]. The accelerometer
    update is skipped while |a - g_body(predicted attitude)| > reject (the body accelerates);
    after recovery_s of consecutive skips (in samples of the model's T_s = B[0, 0]) every sample
    with | |a| - g | <= reject is taken again until the first test passes (the recovery). Roll
    and pitch start from the first sample with | |a| - g | <= reject (any sample if reject is
    0), the biases from 0. Mirrors firmware/core/src/tilt_fusion.c in float64."""

    def __init__(self, model, gravity, reject, recovery_s):
        self.kf = KalmanFilter(model)
        self.g, self.reject = gravity, reject
        ts = float(np.asarray(model.B, float).ravel()[0])
        if not (recovery_s > 0.0 and ts > 0.0):
            raise ValueError("recovery_s and the model's T_s must be > 0")
        self.recovery_samples = max(1, int(recovery_s / ts + 0.5))
        self.rejected = 0
        self.reject_run = 0
        self.recovering = False
        self.primed = False

    def _residual_ok(self, accel):
        th, psi = self.kf.x[0], self.kf.x[2]
        g_body = self.g * np.array([-np.sin(th), np.sin(psi) * np.cos(th), np.cos(psi) * np.cos(th)])
        return np.linalg.norm(np.asarray(accel) - g_body) <= self.reject

    def _accept(self, accel):
        if not self.reject > 0:
            return True
        norm_ok = abs(np.linalg.norm(accel) - self.g) <= self.reject
        if not self.primed:
            return norm_ok
        if self._residual_ok(accel):
            self.reject_run, self.recovering = 0, False
            return True
        if self.recovering:
            return norm_ok
        self.reject_run += 1
        if self.reject_run >= self.recovery_samples:
            self.recovering = True
        return False

    def step(self, gyro, accel):
        self.kf.predict([gyro[1], gyro[0]])
        if not self._accept(accel):
            self.rejected += 1
            return float(self.kf.x[2]), float(self.kf.x[0])
        roll_a, pitch_a = accel_roll_pitch(accel)
        if not self.primed:
            self.kf.x[0], self.kf.x[2] = pitch_a, roll_a
            self.primed = True
        else:
            self.kf.update([wrap_pi(pitch_a - self.kf.x[0]), wrap_pi(roll_a - self.kf.x[2])])
        return float(self.kf.x[2]), float(self.kf.x[0])


class AccelAxis:
    """(5.23) with the discriminator and the zero-velocity update of 6.1.2."""

    def __init__(self, model, discriminator, zvu_buffer):
        self.kf = KalmanFilter(model)
        self.d = discriminator
        self.n = zvu_buffer
        self.recent = []

    def step(self, a):
        a = 0.0 if abs(a) < self.d else a
        self.kf.predict()
        self.kf.update(self.kf.innovation([a]))
        self.recent = (self.recent + [a])[-self.n:]
        if len(self.recent) == self.n and all(v == 0.0 for v in self.recent):
            self.kf.x[1] = 0.0
        return float(self.kf.x[0])
