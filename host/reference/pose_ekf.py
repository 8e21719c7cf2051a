"""Float64 reference of the fused pose filter (firmware/core/src/pose_ekf.c), written from the
model in codegen/pose_ekf.py with dense NumPy matrices: x+ = f(x, u), P+ = F P F' + Q, and the
textbook EKF update K = P H' S^-1, x += K y, P = (I - K H) P. The C code exploits the sparsity
of F and H; this one does not, so the two agree only if both implement the same math.

State x = [p_x, p_y, v_x, v_y, phi, b, b_ax, b_ay, d] (d: the wheels' heading minus the true
heading); the covariance covers x[2:] (the position is the velocity's integral and no sensor
measures it).

    ekf = PoseEkfRef(codegen.pose_ekf.design_from_config(cfg), pose0)
    ekf.predict(gyro_z, accel_body_xy, mag_yaw)   # every IMU sample
    ekf.update(v, w, dt_c, tick)                  # every control step
"""
from __future__ import annotations

import math

import numpy as np

PX, PY, VX, VY, PHI, BIAS, BAX, BAY, DW = range(9)
N, M = 9, 7
C0 = VX                     # covariance index = state index - C0


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def rot(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def transition(d, x, gyro_z, accel_body):
    """f(x, u) and its Jacobian F (M x M, over x[2:]) for one IMU period."""
    dt = d.dt_s
    phi = x[PHI]
    ab = np.asarray(accel_body[:2], float) - x[[BAX, BAY]]
    a = rot(phi) @ ab
    xn = x.copy()
    xn[PX:PY + 1] += dt * x[VX:VY + 1] + 0.5 * dt * dt * a
    xn[VX:VY + 1] += dt * a
    xn[PHI] += dt * (gyro_z - x[BIAS])
    F = np.eye(M)
    drot = np.array([[-math.sin(phi), -math.cos(phi)], [math.cos(phi), -math.sin(phi)]])
    F[0:2, PHI - C0] = dt * (drot @ ab)
    F[0:2, BAX - C0:BAY - C0 + 1] = -dt * rot(phi)
    F[PHI - C0, BIAS - C0] = -dt
    return xn, F, a


def process_noise(d) -> np.ndarray:
    """Q per predict (d's random walk comes with the wheel update: it depends on the wheels)."""
    return np.diag([d.q_vel_m2_s2, d.q_vel_m2_s2, d.q_head_rad2, d.q_bias_rad2_s2,
                    d.q_accel_bias_m2_s4, d.q_accel_bias_m2_s4, 0.0])


def mid_heading(x, mean_gyro, dt_c):
    """The heading halfway through the control step: the mean velocity's direction."""
    return x[PHI] - 0.5 * dt_c * (mean_gyro - x[BIAS])


def wheel_model(d, x, mean_v, phi_mid=None):
    """h of z = [v, phi_w, v_lat] at the step's mean velocity, and H (3 x M); the velocity
    projected on phi_mid (default: the state's heading)."""
    phi = x[PHI] if phi_mid is None else phi_mid
    c, s = math.cos(phi), math.sin(phi)
    vf = c * mean_v[0] + s * mean_v[1]
    vlat = c * mean_v[1] - s * mean_v[0]
    h = np.array([vf, x[PHI] + x[DW], vlat])
    H = np.zeros((3, M))
    H[0, [VX - C0, VY - C0, PHI - C0]] = [c, s, vlat]
    H[1, [PHI - C0, DW - C0]] = [1.0, 1.0]
    H[2, [VX - C0, VY - C0, PHI - C0]] = [-s, c, -vf]
    return h, H


def wheel_noise(d, v: float, w: float) -> np.ndarray:
    """R of z = [v, phi_w, v_lat]: quantisation plus slip (codegen/pose_ekf.py)."""
    r = d.r_speed_rows(v, w)
    return np.diag([r, d.r_head_rad2, r])


class PoseEkfRef:
    def __init__(self, d, pose0):
        self.d = d
        self.x = np.zeros(N)
        self.x[[PX, PY, PHI]] = pose0
        self.phi_w = float(pose0[2])
        self.P = np.zeros((M, M))
        self.P[:M - 1, :M - 1] = np.diag(np.asarray(d.p0_diag, float))
        k = PHI - C0
        self.P[M - 1, M - 1] = d.p0_diag[k]
        self.P[M - 1, k] = self.P[k, M - 1] = -d.p0_diag[k]
        self.Q = process_noise(d)
        self.sum_mag = 0.0          # since the last magnetometer update
        self.n_mag = 0
        self.mag_run = 0
        self._clear()
        self.event = False
        self.quiet = False
        self.pass_run = self.suspect_run = self.event_updates = 0
        self.acc_pos = np.array(pose0[:2], float)
        self.odo_since = np.zeros(2)
        self.undo = np.zeros(2)
        self.ev_start_pos = np.zeros(2)
        self.ev_start_tick = 0
        self.n_events = 0
        self.n_rest = 0                        # zero-velocity updates applied
        self.last = (0, 0, np.zeros(2))        # start tick, end tick, displacement
        self.d2 = 0.0

    def _clear(self):
        self.sum_v = np.zeros(2)
        self.sum_a = np.zeros(2)
        self.sum_gyro = 0.0
        self.n = 0

    def predict(self, gyro_z: float, accel_body, mag_yaw: float) -> None:
        self.sum_a += np.asarray(accel_body[:2], float) - self.x[[BAX, BAY]]
        self.x, F, _ = transition(self.d, self.x, gyro_z, accel_body)
        self.P = F @ self.P @ F.T + self.Q
        self.sum_v += self.x[VX:VY + 1]
        self.sum_gyro += gyro_z
        self.sum_mag += _wrap(mag_yaw - self.x[PHI])
        self.n_mag += 1
        self.n += 1

    def _kalman(self, H, y, R):
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        dx = K @ y
        self.x[C0:] += dx
        self.P = (np.eye(M) - K @ H) @ self.P
        self.P = 0.5 * (self.P + self.P.T)
        return dx

    def _reanchor(self):
        """d := phi_w - phi while an event is open: d's error is minus the heading's."""
        k, j = PHI - C0, DW - C0
        self.x[DW] = self.phi_w - self.x[PHI]
        row = -self.P[k].copy()
        row[j] = self.P[k, k]
        self.P[j, :] = row
        self.P[:, j] = row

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
            self.x[VX:VY + 1] -= self.undo
            self.undo = np.zeros(2)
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

    def update(self, v: float, w: float, dt_c: float, tick: int) -> None:
        d = self.d
        if self.n == 0:
            return
        n = self.n
        x = self.x
        mid = mid_heading(x, self.sum_gyro / n, dt_c)
        self.odo_since += v * dt_c * np.array([math.cos(mid), math.sin(mid)])
        self.phi_w += w * dt_c
        self.P[DW - C0, DW - C0] += d.q_wheel_heading(v, w, dt_c)
        z = np.array([v, self.phi_w, 0.0])
        h, H = wheel_model(d, x, self.sum_v / n, mid)
        y = z - h
        y[1] = _wrap(y[1])
        R = wheel_noise(d, v, w)
        S = H @ self.P @ H.T + R
        phi0 = x[PHI]
        accept = self._decide(float(y @ np.linalg.solve(S, y)), tick)
        self.quiet = accept and not self.event and self.d2 <= d.quiet_chi2
        if accept:
            dx = self._kalman(H, y, R)
            # the step's displacement moves with its mean velocity
            x[PX:PY + 1] += dx[0:2] * dt_c
            self.undo = np.zeros(2) if self.quiet else self.undo + dx[0:2]
            if self.quiet:
                self.acc_pos = x[PX:PY + 1].copy()
                self.odo_since = np.zeros(2)
        elif self.event:
            self._reanchor()
            self._rest(dt_c)
        # magnetometer, once per mag_steps: the mean innovation of its samples, each less the
        # wheel updates' heading changes since; white noise r / n plus the local field's
        # direction error (codegen/pose_ekf.py)
        self.sum_mag -= self.n_mag * (x[PHI] - phi0)
        self.mag_run += 1
        if self.mag_run >= d.mag_steps:
            m = self.n_mag
            self._kalman(self._e(PHI), np.array([self.sum_mag / m]),
                         np.array([[d.r_mag_rad2 / m + d.r_mag_field_rad2]]))
            self.sum_mag, self.n_mag, self.mag_run = 0.0, 0, 0
        self._clear()

    def _rest(self, dt_c: float) -> None:
        """While an event holds the wheels back: v = 0 when the step shows neither force nor
        turn and the mean velocity is consistent with zero (codegen/pose_ekf.py)."""
        d, n, x = self.d, self.n, self.x
        a = self.sum_a / n
        w = self.sum_gyro / n - x[BIAS]
        kb = BIAS - C0
        t_imu = n * (a @ a) / d.r_accel_m2_s4 + w * w / (d.r_rate_rad2_s2 / n + self.P[kb, kb])
        self.still_imu = t_imu
        if t_imu > d.still_imu_chi2:
            return
        vm = self.sum_v / n
        Pv = self.P[0:2, 0:2] + d.r_still_m2_s2 * np.eye(2)
        if float(vm @ np.linalg.solve(Pv, vm)) > d.still_v_chi2:
            return
        H = np.zeros((2, M))
        H[0, VX - C0] = H[1, VY - C0] = 1.0
        dx = self._kalman(H, -vm, d.r_still_m2_s2 * np.eye(2))
        x[PX:PY + 1] += dx[0:2] * dt_c
        self.n_rest += 1

    @staticmethod
    def _e(k: int) -> np.ndarray:
        H = np.zeros((1, M))
        H[0, k - C0] = 1.0
        return H

    @property
    def pose(self) -> np.ndarray:
        return self.x[[PX, PY, PHI]].copy()
