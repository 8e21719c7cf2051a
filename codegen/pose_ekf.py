"""Design of the fused pose filter (feedback "ekf", issue 10; firmware/core/src/pose_ekf.c).

State x = [p_x, p_y, v_x, v_y, phi, b, b_ax, b_ay]: nav position and velocity, heading, gyro z
bias, body-frame accelerometer x/y bias. The
config's [pose_ekf] table gives sensor noise figures in their own units; this module turns them
into the per-step covariances the filter adds and the gate thresholds:

* predict at T_s = rates.imu_dt_s with u = (body accel x/y, gyro z): the covariance covers
  [v_x, v_y, phi, b, b_ax, b_ay] (the position is the velocity's integral, measured by nothing),
  Q = diag((s_a T_s)^2, (s_a T_s)^2, (s_g T_s)^2, s_bw^2 T_s, s_ab^2 T_s, s_ab^2 T_s) (white
  accelerometer and gyro noise per sample s_a, s_g, bias random walks s_bw, s_ab);
* wheel update at the control period T_c from the rim speeds v_right, v_left (std s_w each) as
  z = [v, w L/2, 0] (mean, half difference, no side slip): R = diag(s_w^2/2, s_w^2/2 + g,
  s_lat^2), uncorrelated, where g = L^2/4 s_g^2 / n is the gyro noise of the mean turn rate (n =
  T_c / T_s samples) that enters h;
* the magnetometer heading with yaw_kf.r, the thesis's var(v^m), per sample;
* a chi-square gate at probability gate_probability for 3 degrees of freedom (scipy.stats.chi2)
  opens a push/slip event; updates between suspect_probability and the gate are held back, and
  an event closes after end_updates in a row below suspect_probability; the event is counted
  from the last update below quiet_probability, whose later wheel corrections are undone.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy.stats import chi2

from . import config as cc
from .errors import ConfigError

KEYS = ("accel_noise_std_m_s2", "gyro_noise_std_rad_s", "gyro_bias_walk_rad_s_sqrt_s",
        "accel_bias_walk_m_s2_sqrt_s",
        "wheel_speed_std_m_s", "lateral_speed_std_m_s",
        "zupt_speed_std_m_s", "gate_probability", "suspect_probability", "quiet_probability",
        "rest_speed_m_s", "rest_accel_m_s2", "end_updates", "max_event_s", "p0_diag")


@dataclass(frozen=True)
class PoseEkfDesign:
    dt_s: float
    control_dt_s: float
    q_vel_m2_s2: float
    q_head_rad2: float
    q_bias_rad2_s2: float
    q_accel_bias_m2_s4: float
    r_wheel: np.ndarray          # variances of z = [v, w L/2, v_lat]
    r_mag_rad2: float
    r_zupt_m2_s2: float
    r_zaru_rad2_s2: float
    gate_chi2: float
    suspect_chi2: float
    quiet_chi2: float
    rest_speed_m_s: float
    rest_accel_m_s2: float
    half_base_m: float
    p0_diag: np.ndarray
    end_updates: int
    max_event_updates: int

    def as_dict(self) -> dict[str, Any]:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                for k, v in self.__dict__.items()}


def design(tables: Mapping, wheel_base_m: float, dt_s: float, control_dt_s: float) -> PoseEkfDesign:
    """The design from the [pose_ekf] table; ConfigError naming the key on a bad value."""
    w = "pose_ekf"
    t = cc.require_table(tables, "pose_ekf")
    cc.reject_unknown(t, KEYS, w)

    def num(key, **b):
        return cc.require_number(t, key, w, **b)

    s_a = num("accel_noise_std_m_s2", minimum=0.0, maximum=10.0)
    s_g = num("gyro_noise_std_rad_s", minimum=0.0, maximum=1.0)
    s_bw = num("gyro_bias_walk_rad_s_sqrt_s", minimum=0.0, maximum=1.0)
    s_ab = num("accel_bias_walk_m_s2_sqrt_s", minimum=0.0, maximum=1.0)
    s_w = num("wheel_speed_std_m_s", exclusive_minimum=0.0, maximum=10.0)
    s_lat = num("lateral_speed_std_m_s", exclusive_minimum=0.0, maximum=10.0)
    r_mag = cc.require_number(cc.require_table(tables, "yaw_kf"), "r", "yaw_kf",
                              exclusive_minimum=0.0)
    s_z = num("zupt_speed_std_m_s", exclusive_minimum=0.0, maximum=10.0)
    p_gate = num("gate_probability", exclusive_minimum=0.5, exclusive_maximum=1.0)
    p_sus = num("suspect_probability", exclusive_minimum=0.5, exclusive_maximum=1.0)
    p_q = num("quiet_probability", exclusive_minimum=0.0, exclusive_maximum=1.0)
    if p_q > p_sus:
        raise ConfigError(f"{w}.quiet_probability", f"must be <= suspect_probability ({p_sus:g})")
    if p_sus > p_gate:
        raise ConfigError(f"{w}.suspect_probability", f"must be <= gate_probability ({p_gate:g})")
    end = cc.require_int(t, "end_updates", w, minimum=1, maximum=100)
    max_s = num("max_event_s", exclusive_minimum=0.0, maximum=600.0)
    p0 = np.array(cc.require_number_list(t, "p0_diag", w, length=6, minimum=0.0, maximum=1e4))
    n = max(1, int(round(control_dt_s / dt_s)))
    hb = 0.5 * wheel_base_m
    g = hb * hb * s_g * s_g / n          # mean-rate gyro noise through L/2
    # z = [v, w L/2] = T [v_right, v_left], T = [[1/2, 1/2], [1/2, -1/2]]: T diag(s_w^2) T' =
    # diag(s_w^2 / 2, s_w^2 / 2); the gyro noise of h's turn rate adds g to the second
    r_wheel = np.array([0.5 * s_w * s_w, 0.5 * s_w * s_w + g, s_lat * s_lat])
    max_updates = int(round(max_s / control_dt_s))
    if max_updates > 65535:
        raise ConfigError(f"{w}.max_event_s", "too long for the 16-bit update counter")
    return PoseEkfDesign(
        dt_s=dt_s, control_dt_s=control_dt_s, q_vel_m2_s2=(s_a * dt_s) ** 2,
        q_head_rad2=(s_g * dt_s) ** 2, q_bias_rad2_s2=s_bw * s_bw * dt_s,
        q_accel_bias_m2_s4=s_ab * s_ab * dt_s, r_wheel=r_wheel,
        r_mag_rad2=r_mag, r_zupt_m2_s2=s_z * s_z, r_zaru_rad2_s2=s_g * s_g,
        gate_chi2=float(chi2.ppf(p_gate, 3)), suspect_chi2=float(chi2.ppf(p_sus, 3)),
        quiet_chi2=float(chi2.ppf(p_q, 3)),
        rest_speed_m_s=num("rest_speed_m_s", minimum=0.0, maximum=1.0),
        rest_accel_m_s2=num("rest_accel_m_s2", minimum=0.0, maximum=10.0),
        half_base_m=hb, p0_diag=p0, end_updates=end, max_event_updates=max(1, max_updates))


def design_from_config(cfg: "cc.Config", dt_s: float | None = None) -> PoseEkfDesign:
    return design(cfg.tables, cfg.robot.wheel_base_m,
                  cfg.rates.imu_dt_s if dt_s is None else dt_s, cfg.rates.control_dt_s)


def context(d) -> dict[str, Any]:
    """Template variables of pose_ekf_params.h (d: codegen.design.Design)."""
    return {"e": design_from_config(d.config)}
