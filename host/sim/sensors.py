"""Sensor models of 4.2 and 5.2: gyro (4.15) with constant + random-walk bias and white noise,
accelerometer (4.8) seeing gravity, the robot's own acceleration and the pushes, plus bias and
noise, magnetometer (4.19, 4.26) with soft/hard iron and heavy noise, optional IMU mount tilt
(4.7), and x4 quadrature encoders quantised to whole counts.

Two optional effects (issue 8), both off by default so the thesis runs are unchanged bit for bit:
- a slope (sim.slope): the robot drives on a plane tilted by R_s (SimConfig.slope_matrix, plane
  coordinates -> nav). The plant's pose is in the plane's coordinates and the body is
  R_s R_z(phi) in nav, so the gyro is unchanged (the body turns about the plane normal only),
  the accelerometer sees gravity in plane coordinates, R_s^T [0, 0, g], rotated into the body
  with the heading, and the magnetometer the Earth field R_s^T B_nav likewise;
- a motor field (sim.motor_field): body-frame field K_right w_right + K_left w_left (uT, true
  wheel speeds at the sample instant) added to the Earth field before the mount and soft iron.

All noise of a run is drawn up front from one seeded generator (fast, and the same stream for
the C core and the reference), in a fixed order so a seed always means the same noise.
Each sample i is the sensor output at t = i dt: the gyro gives the mean rate over
((i-1) dt, i dt] (what an integrating MEMS rate sensor with a decimation filter reports), the
accelerometer the mean acceleration over the same interval plus gravity, the magnetometer the
field at t.
"""
from __future__ import annotations

import math

import numpy as np

from .config import SimConfig


def mount_matrix(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """M_f of (4.7) with yaw 0: level body frame -> sensor frame."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    return np.array([[cp, 0.0, -sp],
                     [sr * sp, cr, sr * cp],
                     [cr * sp, -sr, cr * cp]])


class SensorSet:
    """Pre-drawn noise for n samples and the per-sample models."""

    def __init__(self, cfg: SimConfig, n_samples: int, seed: int):
        self.cfg = cfg
        self.n = n_samples
        self.dt = cfg.imu_dt_s
        rng = np.random.default_rng(seed)
        # fixed draw order: gyro noise, gyro walk, accel noise, mag noise
        self.gyro_noise = rng.standard_normal((n_samples, 3)) * cfg.gyro_noise_std_rad_s
        walk = rng.standard_normal((n_samples, 3)) * (cfg.gyro_bias_walk * math.sqrt(self.dt))
        walk[0] = 0.0
        self.gyro_bias = cfg.gyro_bias_rad_s + np.cumsum(walk, axis=0)
        self.accel_noise = rng.standard_normal((n_samples, 3)) * cfg.accel_noise_std_m_s2
        self.mag_noise = rng.standard_normal((n_samples, 3)) * cfg.mag_noise_std_uT
        self.g = cfg.gravity_m_s2
        self.B_h = cfg.mag_field_uT * math.cos(cfg.mag_inclination_rad)
        self.B_z = cfg.mag_field_uT * math.sin(cfg.mag_inclination_rad)
        M = mount_matrix(cfg.mount_roll_rad, cfg.mount_pitch_rad)
        self.tilted = bool(cfg.mount_roll_rad or cfg.mount_pitch_rad)
        self.mount = M
        self.mag_lin = cfg.mag_soft_iron @ M            # W M_f: level field -> raw reading
        self.mag_plain = bool(np.array_equal(self.mag_lin, np.eye(3)))
        self.hard = cfg.mag_hard_iron_uT
        self.cpr = cfg.counts_per_rev
        # slope: gravity (specific force at rest) and Earth field in plane coordinates
        self.sloped = cfg.sloped
        Rs = cfg.slope_matrix()
        self.g_plane = Rs.T @ np.array([0.0, 0.0, self.g])
        self.B_plane = Rs.T @ np.array([self.B_h, 0.0, self.B_z])
        self.motor_k = np.asarray(cfg.motor_field_uT_per_rad_s, float)      # 3 x 2: right, left
        self.motor_on = cfg.motor_field_on

    def imu(self, phi: np.ndarray, wz: np.ndarray, a_nav: np.ndarray, i0: int,
            out: np.ndarray, phi_mid: np.ndarray | None = None,
            wheel_rad_s: np.ndarray | None = None) -> None:
        """IMU samples i0.. (len(phi) of them) into out[m, 9].

        phi: true heading at each sample, wz: true mean yaw rate over the interval ending at
        it, a_nav: true mean nav-frame acceleration (x, y) over that interval, phi_mid: heading
        at the middle of the interval (the mean nav acceleration is rotated into the body with
        it, which makes the mean body acceleration of a turn right to O((w dt)^2)).
        On a slope "nav" here is the plane's coordinates (the plant's). wheel_rad_s (m, 2):
        true wheel speeds right, left at each sample, for the motor field (zero if None)."""
        i1 = i0 + len(phi)
        c = np.cos(phi)
        s = np.sin(phi)
        if phi_mid is None:
            cm, sm = c, s
        else:
            cm, sm = np.cos(phi_mid), np.sin(phi_mid)
        # R_z(phi)^T: nav -> level body frame (2.12, 4.19)
        ax = a_nav[:, 0] * cm + a_nav[:, 1] * sm
        ay = -a_nav[:, 0] * sm + a_nav[:, 1] * cm
        if self.sloped:
            # gravity's in-plane part, rotated into the body like the mean acceleration
            gx, gy, gz = self.g_plane
            ax = ax + (gx * cm + gy * sm)
            ay = ay + (-gx * sm + gy * cm)
            M = self.mount
            out[:, 0:3] = np.outer(wz, M[:, 2])
            lvl = np.stack([ax, ay, np.full_like(ax, gz)], axis=1)
            out[:, 3:6] = lvl @ M.T
        elif self.tilted:
            M = self.mount
            out[:, 0:3] = np.outer(wz, M[:, 2])
            lvl = np.stack([ax, ay, np.full_like(ax, self.g)], axis=1)
            out[:, 3:6] = lvl @ M.T
        else:
            out[:, 0:2] = 0.0
            out[:, 2] = wz
            out[:, 3] = ax
            out[:, 4] = ay
            out[:, 5] = self.g
        out[:, 0:3] += self.gyro_bias[i0:i1] + self.gyro_noise[i0:i1]
        out[:, 3:6] += self.cfg.accel_bias_m_s2 + self.accel_noise[i0:i1]
        if self.sloped:
            Bx, By, Bz = self.B_plane
            bx = Bx * c + By * s
            by = -Bx * s + By * c
            bz = np.full_like(bx, Bz)
        else:
            bx = self.B_h * c
            by = -self.B_h * s
            bz = None
        if self.motor_on and wheel_rad_s is not None:
            d = np.asarray(wheel_rad_s, float) @ self.motor_k.T           # (m, 3) body uT
            bx = bx + d[:, 0]
            by = by + d[:, 1]
            bz = (np.full_like(bx, self.B_z) if bz is None else bz) + d[:, 2]
        if bz is not None:
            lvl = np.stack([bx, by, bz], axis=1)
            out[:, 6:9] = lvl @ self.mag_lin.T
        elif self.mag_plain:
            out[:, 6] = bx
            out[:, 7] = by
            out[:, 8] = self.B_z
        else:
            lvl = np.stack([bx, by, np.full_like(bx, self.B_z)], axis=1)
            out[:, 6:9] = lvl @ self.mag_lin.T
        out[:, 6:9] += self.hard + self.mag_noise[i0:i1]

    def imu_from_truth(self, pose: np.ndarray, vel_nav: np.ndarray, i0: int, i1: int,
                       out: np.ndarray, wheel_rad_s: np.ndarray | None = None) -> None:
        """Samples i0..i1-1 (i0 >= 1) from the plant's per-sample truth arrays
        (wheel_rad_s: the plant's whole (n, 2) wheel speed array, for the motor field)."""
        dt = self.dt
        phi = pose[i0:i1, 2]
        prev = pose[i0 - 1:i1 - 1, 2]
        wz = (phi - prev) / dt
        a = (vel_nav[i0:i1] - vel_nav[i0 - 1:i1 - 1]) / dt
        w = None if wheel_rad_s is None else wheel_rad_s[i0:i1]
        self.imu(phi, wz, a, i0, out, 0.5 * (phi + prev), wheel_rad_s=w)

    def encoders(self, wheel_angle_rad: np.ndarray) -> np.ndarray:
        """Cumulative x4 counts (right, left): floor of the wheel angle in counts."""
        return np.floor(wheel_angle_rad * (self.cpr / (2.0 * math.pi))).astype(np.int64)
