"""Differential-drive plant: unicycle kinematics (2.4, 2.6) with a first-order wheel speed lag,
wheel slip (constant, and the windows of a disturbance set), and the external disturbances
(the wheels do not see them).

Integration: within a control period the wheel commands are held, so each wheel speed follows
w(t) = c + (w0 - c) exp(-t / tau) exactly; the plant splits every IMU sample into `substeps`
sub-steps, takes the exact mean wheel speeds over each sub-step and moves along the closed-form
arc for them (chord v h sinc, heading at the sub-step midpoint). Wheel angles (for the encoders)
and speeds at the sample instants are exact.

On a slope (sim.slope) nothing here changes: the wheels roll in the plane and hold the robot
when commanded to stand, so the pose, velocities and pushes are all in the plane's coordinates
(nav X/Y unrolled onto the slope, SimConfig.slope_matrix maps them into nav); the sensors and
host/sim/log.py carry the tilt.
"""
from __future__ import annotations

import math

import numpy as np

from .config import SimConfig
from .disturbances import DisturbanceTable


class Plant:
    """Holds the true state and writes per-sample truth into run-length arrays.

    Arrays (index i = IMU sample i, t = i dt):
      pose[i] = x_m, y_m, phi_rad (unwrapped), wheel_angle_rad[i] = right, left,
      wheel_rad_s[i] = right, left (true wheel angular speeds), vel_nav[i] = true nav
      velocity (wheels and pushes), ground_v[i] = forward ground speed.
    """

    def __init__(self, cfg: SimConfig, n_samples: int, pose0: np.ndarray,
                 dist: DisturbanceTable, wheel0_rad_s=(0.0, 0.0)):
        self.cfg = cfg
        self.n = n_samples
        self.dt = cfg.imu_dt_s
        self.S = cfg.substeps
        self.h = self.dt / self.S
        self.tau = cfg.wheel_tau_s
        self.r = cfg.wheel_radius_m
        self.L = cfg.wheel_base_m
        self.grip = 1.0 - np.asarray(cfg.wheel_slip, dtype=float)       # right, left
        self.rgrip = self.r * self.grip
        self.dist = dist
        self.pose = np.zeros((n_samples, 3))
        self.wheel_angle_rad = np.zeros((n_samples, 2))
        self.wheel_rad_s = np.zeros((n_samples, 2))
        self.vel_nav = np.zeros((n_samples, 2))
        self.ground_v = np.zeros(n_samples)
        self.pose[0] = pose0
        self.wheel_rad_s[0] = wheel0_rad_s
        self.ground_v[0] = 0.5 * self.r * (self.wheel_rad_s[0] @ self.grip)
        self.vel_nav[0] = (self.ground_v[0] * np.array([math.cos(pose0[2]), math.sin(pose0[2])])
                           + dist.kick_vel[0])
        self.i = 0                      # last sample written
        self._tables: dict[int, tuple] = {}

    def _table(self, m: int):
        """Exponential factors for a period of m samples (cached: m is the decimation)."""
        tb = self._tables.get(m)
        if tb is None:
            M = m * self.S
            j = np.arange(M)
            e0 = np.exp(-j * self.h / self.tau)
            e1 = np.exp(-(j + 1) * self.h / self.tau)
            mean_fac = (self.tau / self.h) * (e0 - e1)        # mean of exp over each sub-step
            t_smp = (np.arange(m) + 1) * self.dt
            e_smp = np.exp(-t_smp / self.tau)
            ang_fac = self.tau * (1.0 - e_smp)                # integral of exp up to each sample
            tb = (mean_fac, t_smp, e_smp, ang_fac)
            self._tables[m] = tb
        return tb

    def advance(self, wheel_cmd_rad_s, m: int) -> int:
        """Applies the held wheel command for m samples; returns the number actually written
        (fewer at the end of the run)."""
        i0 = self.i
        m = min(m, self.n - 1 - i0)
        if m <= 0:
            return 0
        mean_fac, t_smp, e_smp, ang_fac = self._table(m)
        S = self.S
        c = np.asarray(wheel_cmd_rad_s, dtype=float)
        w0 = self.wheel_rad_s[i0]
        dw = w0 - c
        # exact mean wheel speed per sub-step (M, 2), ground rim speeds after slip
        rim = (c + mean_fac[:, None] * dw) * self.rgrip
        j0 = i0 * S
        if self.dist.any_slip:
            rim = rim * self.dist.grip[j0:j0 + m * S]
        v = 0.5 * (rim[:, 0] + rim[:, 1])
        dphi = (rim[:, 0] - rim[:, 1]) * (self.h / self.L)
        if self.dist.any_turn:
            dphi = dphi + self.dist.turn_inc[j0:j0 + m * S]
        x0, y0, phi0 = self.pose[i0]
        phi_end = phi0 + np.cumsum(dphi)
        phi_mid = phi_end - 0.5 * dphi
        # chord of the arc, v h sin(dphi/2)/(dphi/2), by its series: |dphi| < 0.05 rad per
        # sub-step here, so the dropped dphi^4/1920 term is below 4e-9 relative
        chord = v * self.h * (1.0 - dphi * dphi * (1.0 / 24.0))
        dx = chord * np.cos(phi_mid)
        dy = chord * np.sin(phi_mid)
        if self.dist.any_kick:
            kick = self.dist.kick_inc[j0:j0 + m * S]
            dx = dx + kick[:, 0]
            dy = dy + kick[:, 1]
        xs = x0 + np.cumsum(dx)[S - 1::S]
        ys = y0 + np.cumsum(dy)[S - 1::S]
        phis = phi_end[S - 1::S]
        sl = slice(i0 + 1, i0 + 1 + m)
        self.pose[sl, 0] = xs
        self.pose[sl, 1] = ys
        self.pose[sl, 2] = phis
        self.wheel_angle_rad[sl] = (self.wheel_angle_rad[i0] + t_smp[:, None] * c
                                    + ang_fac[:, None] * dw)
        wsm = c + e_smp[:, None] * dw
        self.wheel_rad_s[sl] = wsm
        gv = (0.5 * self.r * (wsm @ self.grip) if not self.dist.any_slip else
              0.5 * self.r * np.sum(wsm * self.grip * self.dist.grip_smp[sl], axis=1))
        self.ground_v[sl] = gv
        vn = self.vel_nav[sl]
        vn[:, 0] = gv * np.cos(phis)
        vn[:, 1] = gv * np.sin(phis)
        if self.dist.any_kick:
            vn += self.dist.kick_vel[sl]
        self.i = i0 + m
        return m
