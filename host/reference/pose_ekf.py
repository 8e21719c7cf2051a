"""Float64 reference of the fused pose filter (firmware/core/src/pose_ekf.c), written from the
model in codegen/pose_ekf.py with dense NumPy matrices: x+ = f(x, u), P+ = F P F' + Q, and the
textbook EKF update K = P H' S^-1, x += K y, P = (I - K H) P. The C code exploits the sparsity
of F and H; this one does not, so the two agree only if both implement the same math.

    ekf = PoseEkfRef(codegen.pose_ekf.design_from_config(cfg), pose0)
    ekf.predict(gyro_z, accel_body_xy, mag_yaw)   # every IMU sample
    ekf.update(v, w, dt_c, tick)                  # every control step
"""
from __future__ import annotations

import math

import numpy as np

PX, PY, VX, VY, PHI, BIAS, BAX, BAY = range(8)
N = 8


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PoseEkfRef:
    def __init__(self, d, pose0):
        self.d = d
        self.x = np.zeros(N)
        self.x[[PX, PY, PHI]] = pose0
        self.P = np.diag(np.asarray(d.p0_diag, float))
        self.Q = np.diag([d.q_pos_m2, d.q_pos_m2, d.q_vel_m2_s2, d.q_vel_m2_s2, d.q_head_rad2,
                          d.q_bias_rad2_s2, d.q_accel_bias_m2_s4, d.q_accel_bias_m2_s4])
        self.R = np.asarray(d.r_wheel, float).reshape(3, 3)
        self._clear()
        self.event = False
        self.pass_run = self.suspect_run = self.event_updates = 0
        self.acc_pos = np.array(pose0[:2], float)
        self.odo_since = np.zeros(2)
        self.ev_start_pos = np.zeros(2)
        self.ev_start_tick = 0
        self.n_events = 0
        self.last = (0, 0, np.zeros(2))        # start tick, end tick, displacement
        self.d2 = 0.0
        self.undo = np.zeros(4)
        self.quiet = False

    def _clear(self):
        self.sum_v = np.zeros(2)
        self.sum_gyro = 0.0
        self.sum_mag = 0.0
        self.max_a2 = 0.0
        self.n = 0

    def predict(self, gyro_z: float, accel_body, mag_yaw: float) -> None:
        dt = self.d.dt_s
        x = self.x
        phi = x[PHI]
        Rz = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        ab = np.asarray(accel_body[:2], float) - x[[BAX, BAY]]
        a = Rz @ ab
        F = np.eye(N)
        F[PX, VX] = F[PY, VY] = dt
        F[PHI, BIAS] = -dt
        dR = np.array([[-math.sin(phi), -math.cos(phi)], [math.cos(phi), -math.sin(phi)]])
        F[VX:VY + 1, PHI] = dt * (dR @ ab)
        F[VX:VY + 1, BAX:BAY + 1] = -dt * Rz
        x[PX:PY + 1] += dt * x[VX:VY + 1] + 0.5 * dt * dt * a
        x[VX:VY + 1] += dt * a
        x[PHI] += dt * (gyro_z - x[BIAS])
        self.P = F @ self.P @ F.T + self.Q
        self.sum_v += x[VX:VY + 1]
        self.sum_gyro += gyro_z
        self.sum_mag += _wrap(mag_yaw - x[PHI])
        self.max_a2 = max(self.max_a2, float(a @ a))
        self.n += 1

    def _kalman(self, H, y, R):
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x += K @ y
        self.P = (np.eye(N) - K @ H) @ self.P
        self.P = 0.5 * (self.P + self.P.T)

    def _decide(self, d2: float, tick: int) -> bool:
        d = self.d
        self.d2 = d2
        if self.event:
            self.event_updates += 1
            self.pass_run = self.pass_run + 1 if d2 <= d.suspect_chi2 else 0
            if self.pass_run >= d.end_updates or self.event_updates >= d.max_event_updates:
                disp = (self.x[PX:PY + 1] - self.ev_start_pos) - self.odo_since
                self.last = (self.ev_start_tick, tick, disp.copy())
                self.event = False
                self.n_events += 1
                return True
            return False
        if d2 > d.gate_chi2:
            self.x[PX:VY + 1] -= self.undo
            self.undo = np.zeros(4)
            self.event = True
            self.ev_start_tick = tick
            self.ev_start_pos = self.acc_pos.copy()
            self.pass_run = self.event_updates = self.suspect_run = 0
            return False
        if d2 > d.suspect_chi2 and self.suspect_run < d.end_updates:
            self.suspect_run += 1
            return False
        self.suspect_run = 0
        return True

    def _decide_quiet(self, d2: float, tick: int) -> bool:
        accept = self._decide(d2, tick)
        self.quiet = accept and not self.event and d2 <= self.d.quiet_chi2
        return accept

    def update(self, v: float, w: float, dt_c: float, tick: int) -> None:
        d = self.d
        if self.n == 0:
            return
        n = self.n
        x = self.x
        hb = d.half_base_m
        z = np.array([v + hb * w, v - hb * w, 0.0])
        phi = x[PHI]
        c, s = math.cos(phi), math.sin(phi)
        self.odo_since += v * dt_c * np.array([c, s])
        vm = self.sum_v / n
        rate = self.sum_gyro / n - x[BIAS]
        vf = c * vm[0] + s * vm[1]
        vlat = c * vm[1] - s * vm[0]
        h = np.array([vf + hb * rate, vf - hb * rate, vlat])
        H = np.zeros((3, N))
        H[0, [VX, VY, PHI, BIAS]] = [c, s, vlat, -hb]
        H[1, [VX, VY, PHI, BIAS]] = [c, s, vlat, hb]
        H[2, [VX, VY, PHI]] = [-s, c, -vf]
        y = z - h
        S = H @ self.P @ H.T + self.R
        if self._decide_quiet(float(y @ np.linalg.solve(S, y)), tick):
            before = x[PX:VY + 1].copy()
            self._kalman(H, y, self.R)
            corr = x[PX:VY + 1] - before
            self.undo = np.zeros(4) if self.quiet else self.undo + corr
            if self.quiet:
                self.acc_pos = x[PX:PY + 1].copy()
                self.odo_since = np.zeros(2)
            if (abs(z[0]) < d.rest_speed_m_s and abs(z[1]) < d.rest_speed_m_s
                    and self.max_a2 < d.rest_accel_m_s2 ** 2):
                for k, yk, r in ((VX, -x[VX], d.r_zupt_m2_s2), (VY, -x[VY], d.r_zupt_m2_s2),
                                 (BIAS, self.sum_gyro / n - x[BIAS], d.r_zaru_rad2_s2 / n)):
                    H1 = np.zeros((1, N))
                    H1[0, k] = 1.0
                    self._kalman(H1, np.array([yk]), np.array([[r]]))
        H1 = np.zeros((1, N))
        H1[0, PHI] = 1.0
        self._kalman(H1, np.array([self.sum_mag / n]), np.array([[d.r_mag_rad2 / n]]))
        self._clear()

    @property
    def pose(self) -> np.ndarray:
        return self.x[[PX, PY, PHI]].copy()
