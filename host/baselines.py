"""Yaw baselines on the same IMU stream as the thesis filter (5.19): x-io Fusion AHRS
(imufusion), Madgwick and Mahony (ahrs package), gyro-only integration (5.17) and the
magnetometer alone (4.20/4.23), all with library defaults unless stated.

Frames: body x forward, y left, z up; nav X = magnetic north, Z up, yaw counter-clockwise about
Z -- the NWU convention of imufusion and the frame of ahrs' Madgwick MARG update (gravity
reference [0, 0, 1], field reference in the x-z plane); ahrs' Mahony puts north on +Y instead,
which is undone here. The tests feed
a noise-free rotating stream and check every baseline tracks it, so a convention slip fails.
Input is calibrated (4.24, 4.25, 4.30) first with the config's calibration, as the core does.
"""
from __future__ import annotations

import math

import numpy as np

BASELINES = ("imufusion", "madgwick", "mahony")


def wrap(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def quat_euler(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch, yaw (rad, Z-Y-X) of [w, x, y, z] quaternion(s) rotating body to nav."""
    q = np.atleast_2d(q)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch, quat_yaw(q)


def quat_yaw(q: np.ndarray) -> np.ndarray:
    """Yaw (rad) of [w, x, y, z] quaternion(s) rotating body to nav, Z-Y-X Euler."""
    q = np.atleast_2d(q)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def calibrate(params, imu: np.ndarray) -> np.ndarray:
    """Raw (n, 9) -> calibrated (n, 9) with the ParamSet's offsets and iron correction."""
    out = np.array(imu, dtype=float, copy=True)
    out[:, 0:3] += params.gyro_offset_rad_s
    out[:, 3:6] += params.accel_offset_m_s2
    out[:, 6:9] = (out[:, 6:9] - params.mag_hard_iron) @ np.asarray(params.mag_soft_iron_inv).T
    return out


def accel_roll_pitch(acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll (4.11) and pitch (4.13) of every sample."""
    ax, ay, az = acc[:, 0], acc[:, 1], acc[:, 2]
    return np.arctan2(ay, az), np.arctan2(-ax, np.hypot(ay, az))


def yaw_mag_only(imu: np.ndarray) -> np.ndarray:
    """Tilt-compensated magnetometer yaw (4.23) with the accelerometer's own roll/pitch."""
    roll, pitch = accel_roll_pitch(imu[:, 3:6])
    bx, by, bz = imu[:, 6], imu[:, 7], imu[:, 8]
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    bxh = bx * cp + by * sr * sp + bz * cr * sp
    byh = by * cr - bz * sr
    return np.arctan2(-byh, bxh)


def yaw_gyro_only(imu: np.ndarray, dt_s: float, yaw0_rad: float = 0.0) -> np.ndarray:
    """(5.17): phi_k = phi_{k-1} + T_s w_k, wrapped."""
    return wrap(yaw0_rad + np.cumsum(imu[:, 2]) * dt_s)


def _initial_quaternion(imu: np.ndarray, yaw0_rad: float) -> np.ndarray:
    roll, pitch = accel_roll_pitch(imu[:1, 3:6])
    r, p, y = float(roll[0]) / 2, float(pitch[0]) / 2, yaw0_rad / 2
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), \
        math.sin(y)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def yaw_imufusion(imu: np.ndarray, dt_s: float, gain: float = 0.5,
                  quaternions: bool = False) -> np.ndarray:
    """x-io Fusion AHRS, NWU, default gain 0.5, no rejection, gyro range off."""
    import imufusion

    ahrs = imufusion.Ahrs()
    s = imufusion.AhrsSettings()
    s.convention = imufusion.CONVENTION_NWU
    s.gain = gain
    s.sample_rate = 1.0 / dt_s
    ahrs.set_settings(s)
    gyro_dps = np.degrees(imu[:, 0:3])
    acc_g = imu[:, 3:6] / 9.80665
    mag = np.ascontiguousarray(imu[:, 6:9])
    q = np.zeros((len(imu), 4))
    for i in range(len(imu)):
        ahrs.update(gyro_dps[i], acc_g[i], mag[i])
        q[i] = ahrs.get_quaternion()
    return q if quaternions else quat_yaw(q)


def _ahrs_loop(filt, imu: np.ndarray, dt_s: float, yaw0_rad: float,
               north_yaw_rad: float = 0.0, euler: bool = False):
    """north_yaw_rad: the yaw the filter's own nav frame gives a body facing magnetic north."""
    q = _initial_quaternion(imu, yaw0_rad + north_yaw_rad)
    qs = np.zeros((len(imu), 4))
    gyr, acc, mag = imu[:, 0:3], imu[:, 3:6], imu[:, 6:9]
    for i in range(len(imu)):
        q = np.asarray(filt.updateMARG(q, gyr=gyr[i], acc=acc[i], mag=mag[i], dt=dt_s), float)
        qs[i] = q
    roll, pitch, yaw = quat_euler(qs)
    yaw = wrap(yaw - north_yaw_rad)
    return (roll, pitch, yaw) if euler else yaw


def yaw_madgwick(imu: np.ndarray, dt_s: float, yaw0_rad: float = 0.0, euler: bool = False):
    """Madgwick MARG filter (ahrs.filters.Madgwick, its default gain 0.041 for MARG)."""
    from ahrs.filters import Madgwick

    return _ahrs_loop(Madgwick(frequency=1.0 / dt_s), imu, dt_s, yaw0_rad, euler=euler)


def yaw_mahony(imu: np.ndarray, dt_s: float, yaw0_rad: float = 0.0, euler: bool = False):
    """Mahony filter (ahrs.filters.Mahony, defaults k_P = 1, k_I = 0.3). Its MARG update puts
    the horizontal field on the nav +Y axis (north = Y, ENU), so facing north is yaw +pi/2 there."""
    from ahrs.filters import Mahony

    return _ahrs_loop(Mahony(frequency=1.0 / dt_s), imu, dt_s, yaw0_rad, math.pi / 2,
                      euler=euler)


def run_baseline(name: str, imu: np.ndarray, dt_s: float, yaw0_rad: float = 0.0) -> np.ndarray:
    if name == "imufusion":
        return yaw_imufusion(imu, dt_s)
    if name == "madgwick":
        return yaw_madgwick(imu, dt_s, yaw0_rad)
    if name == "mahony":
        return yaw_mahony(imu, dt_s, yaw0_rad)
    raise ValueError(f"unknown baseline {name!r}")


def attitude(name: str, imu: np.ndarray, dt_s: float, yaw0_rad: float | None = None):
    """Roll, pitch, yaw (rad) of a baseline over a calibrated stream. yaw0 None: the first
    sample's tilt-compensated magnetometer yaw (Fusion initialises itself)."""
    if yaw0_rad is None:
        yaw0_rad = float(yaw_mag_only(imu[:1])[0])
    if name == "imufusion":
        return quat_euler(yaw_imufusion(imu, dt_s, quaternions=True))
    if name == "madgwick":
        return yaw_madgwick(imu, dt_s, yaw0_rad, euler=True)
    if name == "mahony":
        return yaw_mahony(imu, dt_s, yaw0_rad, euler=True)
    raise ValueError(f"unknown baseline {name!r}")


def yaw_table(imu_cal: np.ndarray, dt_s: float, yaw_true: np.ndarray, fused_yaw: np.ndarray,
              yaw0_rad: float = 0.0, skip_s: float = 2.0) -> dict:
    """RMS yaw error (rad) of every estimator on one calibrated stream, after skip_s of
    start-up (Fusion ramps its gain for the first seconds), plus final |error|."""
    est = {
        "thesis KF (5.19)": fused_yaw,
        "gyro only (5.17)": yaw_gyro_only(imu_cal, dt_s, yaw0_rad),
        "magnetometer only (4.23)": yaw_mag_only(imu_cal),
        "x-io Fusion (imufusion)": yaw_imufusion(imu_cal, dt_s),
        "Madgwick (ahrs)": yaw_madgwick(imu_cal, dt_s, yaw0_rad),
        "Mahony (ahrs)": yaw_mahony(imu_cal, dt_s, yaw0_rad),
    }
    k0 = int(round(skip_s / dt_s))
    out = {}
    for name, y in est.items():
        e = wrap(np.asarray(y, float) - yaw_true)[k0:]
        out[name] = {"rmse_rad": float(np.sqrt(np.mean(e * e))),
                     "max_abs_rad": float(np.max(np.abs(e))),
                     "final_abs_rad": float(abs(e[-1]))}
    return out
