"""A small, deterministic plant for the core's closed-loop tests: unicycle kinematics integrated
exactly between 50 Hz samples, ideal wheel tracking, encoder quantisation and simple IMU models
(gyro bias + noise, accelerometer with gravity, magnetometer field rotated by the true yaw).
The full simulator with the thesis disturbances lives in host/sim; this one exists so the core
and its reference can be compared without it."""
from __future__ import annotations

import numpy as np

from host.reference.motion import unicycle_advance


def closed_loop(apps, n_steps: int, seed: int = 0, yaw_kick_at: int | None = 500,
                gyro_bias: float = 0.01, mag_field=(20.0, 0.0, -40.0)):
    """Runs every app in ``apps`` on the same sensor stream and the plant driven by apps[0].

    Returns (outputs per app as structured arrays, true poses (n, 3))."""
    prm = apps[0].params
    dt, L, r, cpr = prm.imu_dt_s, prm.wheel_base_m, prm.wheel_radius_m, prm.counts_per_rev
    rng = np.random.default_rng(seed)
    B = np.asarray(mag_field, float)
    pose = np.asarray(prm.trajectory_start, float).copy()
    wheel_counts = np.zeros(2)
    v = w = 0.0
    outs = [[] for _ in apps]
    truth = np.zeros((n_steps, 3))
    for k in range(n_steps):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        mag = np.array([c * B[0], -s * B[0], B[2]]) + rng.normal(0.0, 2.0, 3)
        imu = np.r_[rng.normal(0.0, 0.01, 2), w + gyro_bias + rng.normal(0.0, 0.005),
                    rng.normal(0.0, 0.05, 2) + [0.0, v * w], 9.8 + rng.normal(0.0, 0.05), mag]
        enc = np.floor(wheel_counts).astype(np.int64)
        truth[k] = pose
        recs = [a.step(imu, enc, pose) for a in apps]
        for o, rec in zip(outs, recs):
            o.append(rec)
        if recs[0]["control_ran"]:
            v, w = float(recs[0]["v_m_s"]), float(recs[0]["w_rad_s"])
        pose = unicycle_advance(pose, v, w, dt)
        if yaw_kick_at is not None and k == yaw_kick_at:
            pose[2] += 0.5          # the thesis's angular disturbance: wheels do not see it
        wheel_counts += np.array([v + 0.5 * w * L, v - 0.5 * w * L]) / r * dt / (2 * np.pi) * cpr
    return [np.array(o) for o in outs], truth
