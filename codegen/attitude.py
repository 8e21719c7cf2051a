"""Design of the 3-D attitude estimator "qkf" (firmware/core/src/qkf.c) from the [fusion] config.

The estimator carries the thesis's per-axis [angle, gyro bias] Kalman filter (5.19, 5.21) as a
quaternion. Per navigation axis the model is, at the sample time T_s,

    x = [angle error, bias],  A = [[1, -T_s], [0, 1]],  C = [1, 0],
    Q = diag(n_g^2 T_s, n_b^2 T_s),  R = n_y^2 / T_s,

with n_g the gyro's angle random walk (noise density, rad/s/sqrt(Hz)), n_b the bias
instability as a random walk (rad/s/sqrt(s)) and n_y the density of the measurement's angle
noise. The firmware propagates this covariance per loop (the two horizontal axes share one, the
vertical has one) from P0 = diag(one measurement, p0_bias); it settles on the steady-state
update gain K = P C^T (C P C^T + R)^-1 of the DARE solution (tau_* below, and the
tests check it). Because every term is a density, the filter's time constants do not change
with the sample rate: host.core.params.load(imu_dt_s=...) re-derives the figures for a log's own
rate.

Measurement densities:
* inclination (accelerometer, low-passed): n_y^2 = (n_a^2 + n_motion^2) / g^2, the sensor's
  noise density plus the platform's non-gravitational acceleration that survives the low-pass;
  at rest only the sensor's n_a (a faster gain, k_acc_angle_rest);
* heading (magnetometer): n_y = n_m / B_h, the field noise density (sensor plus local
  inhomogeneity) over the horizontal field.
While the gyro is still (at rest, or agreeing with the encoders' rate) each reading less
that rate is a measurement of the bias with the variance of one sample's white noise,
r_rest_bias = n_g^2 / T_s: a Kalman update of the bias rows, so the bias becomes the average
of the still samples weighted by what the covariance already knows (a fixed low-pass would
copy whatever slow motion the rest detector cannot see into the bias within its time
constant; the average lets it cancel out).
The gyro's scale-factor and misalignment errors are not white noise: an error sigma_s (a
fraction of the rate) turns into the angle error sigma_s theta over a rotation by theta, the
same sign all along. With the error coherent over turns of theta_c (the angle a turn lasts
before it reverses or changes axis), a rotation at |w| makes |w| / theta_c independent turns
per second, each of variance (sigma_s theta_c)^2: the angle variance grows by
sigma_s^2 theta_c |w| per second, in proportion to the rate, not to its square. The angle
process noise is n_g^2 (1 + rate_gain |w|) T_s with rate_gain = sigma_s^2 theta_c / n_g^2.
A sample at the gyro's range ([board] gyro_range_dps x gyro_clip_fraction) under-reports the
rate by an unknown amount: with that excess rate's 1 sigma gyro_clip_excess x the range, its
angle variance grows by q_clip = (gyro_clip_excess range T_s)^2, so the loops lean on the
accelerometer and magnetometer until the covariance settles again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, asdict
from typing import Any, Mapping

import numpy as np

from .config import (Config, reject_unknown, require_number, require_string)
from .dare import solve_discrete_are
from .errors import ConfigError

from .enums import ESTIMATORS  # noqa: E402  index = estimator_kind_t (codegen/enums.py)

_NUMBERS = (
    "gyro_noise_density_rad_s_sqrt_hz", "gyro_bias_walk_rad_s_sqrt_s", "gyro_scale_error",
    "gyro_scale_turn_rad",
    "gyro_bias_init_rad_s",
    "accel_noise_density_m_s2_sqrt_hz", "motion_accel_density_m_s2_sqrt_hz", "accel_lowpass_s",
    "accel_gate_m_s2", "accel_recover_s", "mag_noise_density_uT_sqrt_hz", "mag_horizontal_uT",
    "mag_lowpass_s", "mag_norm_tol", "mag_dip_tol_rad", "mag_sample_tol", "mag_ref_tau_s",
    "mag_new_field_s", "rest_gyro_rad_s", "rest_accel_m_s2", "rest_lowpass_s", "rest_time_s",
    "bias_max_rad_s", "gyro_clip_fraction", "gyro_clip_excess", "mag_hard_iron_tau_s",
    "mag_hard_iron_turn_rad", "reference_spread_tau_s", "accel_spread_weight", "mag_spread_corr_s",
)
_POSITIVE = {"gyro_noise_density_rad_s_sqrt_hz", "gyro_bias_walk_rad_s_sqrt_s",
             "accel_lowpass_s", "mag_noise_density_uT_sqrt_hz", "mag_horizontal_uT",
             "mag_ref_tau_s", "rest_lowpass_s", "mag_lowpass_s", "gyro_bias_init_rad_s",
             "accel_noise_density_m_s2_sqrt_hz", "reference_spread_tau_s"}


@dataclass(frozen=True)
class FusionCfg:
    estimator: str
    gyro_noise_density_rad_s_sqrt_hz: float
    gyro_bias_walk_rad_s_sqrt_s: float
    gyro_scale_error: float
    gyro_scale_turn_rad: float
    gyro_bias_init_rad_s: float
    accel_noise_density_m_s2_sqrt_hz: float
    motion_accel_density_m_s2_sqrt_hz: float
    accel_lowpass_s: float
    accel_gate_m_s2: float
    accel_recover_s: float
    mag_noise_density_uT_sqrt_hz: float
    mag_horizontal_uT: float
    mag_lowpass_s: float
    mag_norm_tol: float
    mag_dip_tol_rad: float
    mag_sample_tol: float
    mag_ref_tau_s: float
    mag_new_field_s: float
    rest_gyro_rad_s: float
    rest_accel_m_s2: float
    rest_lowpass_s: float
    rest_time_s: float
    bias_max_rad_s: float
    gyro_clip_fraction: float
    gyro_clip_excess: float
    mag_hard_iron_tau_s: float
    mag_hard_iron_turn_rad: float
    reference_spread_tau_s: float
    accel_spread_weight: float
    mag_spread_corr_s: float


def fusion_config(cfg: Config) -> FusionCfg:
    """The validated [fusion] table (ConfigError names the dotted key)."""
    w = "fusion"
    t = cfg.tables.get(w)
    if not isinstance(t, Mapping):
        raise ConfigError(w, "missing table [fusion]")
    reject_unknown(t, ("estimator",) + _NUMBERS, w)
    vals: dict[str, Any] = {"estimator": require_string(t, "estimator", w, ESTIMATORS)}
    for k in _NUMBERS:
        v = require_number(t, k, w, minimum=0.0)
        if k in _POSITIVE and not v > 0.0:
            raise ConfigError(f"{w}.{k}", f"must be > 0, got {v!r}")
        vals[k] = v
    return FusionCfg(**vals)


def steady_gain(dt_s: float, angle_density: float, bias_walk: float, meas_density: float
                ) -> tuple[float, float]:
    """[angle, bias] steady-state update gain of one axis (DARE of the model above)."""
    A = np.array([[1.0, -dt_s], [0.0, 1.0]])
    C = np.array([[1.0, 0.0]])
    Q = np.diag([angle_density ** 2 * dt_s, bias_walk ** 2 * dt_s])
    R = np.array([[meas_density ** 2 / dt_s]])
    P = solve_discrete_are(A.T, C.T, Q, R)
    K = P @ C.T / float((C @ P @ C.T + R)[0, 0])
    return float(K[0, 0]), float(K[1, 0])


@dataclass(frozen=True)
class QkfDesign:
    """qkf_params_t, field for field (firmware/core/include/qkf.h), plus documentation."""
    dt_s: float
    gravity_m_s2: float
    q_angle: float
    rate_gain: float
    q_bias: float
    r_acc: float
    r_acc_rest: float
    r_mag: float
    p0_bias: float
    acc_lp_alpha: float
    acc_gate_m_s2: float
    acc_recover_samples: int
    rest_gyro_rad_s: float
    rest_accel_m_s2: float
    rest_lp_alpha: float
    rest_samples: int
    r_rest_bias: float
    bias_max_rad_s: float
    mag_lp_alpha: float
    mag_norm_tol: float
    mag_dip_tol_rad: float
    mag_sample_tol: float
    mag_ref_alpha: float
    mag_new_samples: int
    gyro_clip_rad_s: float
    gyro_beyond_rad_s: float
    q_clip: float
    k_hard_iron: float
    hard_iron_turn_rad: float
    ref_var_alpha: float
    acc_var_gain: float
    mag_var_gain: float
    # documentation only: steady-state [angle, bias] gains and loop time constants
    K_acc: tuple[float, float]
    K_acc_rest: tuple[float, float]
    K_mag: tuple[float, float]
    tau_acc_s: float
    tau_mag_s: float

    def c_params(self) -> dict[str, float | int]:
        d = asdict(self)
        for k in ("K_acc", "K_acc_rest", "K_mag", "tau_acc_s", "tau_mag_s"):
            d.pop(k)
        return d


def _alpha(dt_s: float, tau_s: float) -> float:
    return 1.0 - math.exp(-dt_s / tau_s)


#: A reading above this multiple of the configured range cannot come from a gyro with that
#: range (full scales read at most a few % beyond their nominal value: the FXAS21002C's 500 dps
#: reads to 512 dps): the range is not the gyro's, and qkf turns its clip check off.
GYRO_BEYOND_FACTOR = 1.1


def clip_params(f: FusionCfg, dt_s: float, gyro_range_rad_s: float) -> dict[str, float]:
    """The clipped-gyro fields of qkf_params_t for a gyro of this full scale (0: unknown)."""
    clip = f.gyro_clip_fraction * gyro_range_rad_s
    excess = f.gyro_clip_excess * gyro_range_rad_s      # 1 sigma of the rate beyond the range
    return {"gyro_clip_rad_s": clip, "gyro_beyond_rad_s": GYRO_BEYOND_FACTOR * gyro_range_rad_s,
            "q_clip": (excess * dt_s) ** 2 if clip > 0.0 else 0.0}


def scale_rate_gain(f: FusionCfg) -> float:
    """rate_gain (s/rad): the scale-factor error's angle variance per second, per rad/s of
    rate, sigma_s^2 theta_c |w|, over the gyro's white-noise angle variance per second n_g^2."""
    return f.gyro_scale_error ** 2 * f.gyro_scale_turn_rad / f.gyro_noise_density_rad_s_sqrt_hz ** 2


def design_qkf(f: FusionCfg, dt_s: float, gravity_m_s2: float,
               gyro_range_rad_s: float = 0.0) -> QkfDesign:
    """Gains and thresholds of qkf at sample time dt_s; gyro_range_rad_s: the gyro's full scale
    ([board] gyro_range_dps; 0: unknown, no clip check)."""
    if not dt_s > 0.0:
        raise ConfigError("rates.imu_dt_s", "must be > 0")
    if not f.gyro_clip_fraction <= 1.0:
        raise ConfigError("fusion.gyro_clip_fraction", "must be in [0, 1] (0: no clip check), "
                          f"got {f.gyro_clip_fraction!r}")
    ng, nb = f.gyro_noise_density_rad_s_sqrt_hz, f.gyro_bias_walk_rad_s_sqrt_s
    acc_d = math.hypot(f.accel_noise_density_m_s2_sqrt_hz, f.motion_accel_density_m_s2_sqrt_hz)
    ka, kab = steady_gain(dt_s, ng, nb, acc_d / gravity_m_s2)
    kar, kar_b = steady_gain(dt_s, ng, nb, f.accel_noise_density_m_s2_sqrt_hz / gravity_m_s2)
    km, kmb = steady_gain(dt_s, ng, nb, f.mag_noise_density_uT_sqrt_hz / f.mag_horizontal_uT)
    for name, k in (("motion_accel_density_m_s2_sqrt_hz", ka),
                    ("mag_noise_density_uT_sqrt_hz", km)):
        if not 0.0 < k < 1.0:
            raise ConfigError(f"fusion.{name}", f"gives an angle gain {k:.3g} outside (0, 1)")
    n = lambda t: max(1, int(round(t / dt_s)))     # noqa: E731
    dens_acc, dens_rest = acc_d / gravity_m_s2, f.accel_noise_density_m_s2_sqrt_hz / gravity_m_s2
    dens_mag = f.mag_noise_density_uT_sqrt_hz / f.mag_horizontal_uT
    return QkfDesign(
        dt_s=dt_s, gravity_m_s2=gravity_m_s2,
        q_angle=ng ** 2 * dt_s, rate_gain=scale_rate_gain(f),
        q_bias=nb ** 2 * dt_s,
        r_acc=dens_acc ** 2 / dt_s, r_acc_rest=dens_rest ** 2 / dt_s, r_mag=dens_mag ** 2 / dt_s,
        p0_bias=f.gyro_bias_init_rad_s ** 2,
        acc_lp_alpha=_alpha(dt_s, f.accel_lowpass_s), acc_gate_m_s2=f.accel_gate_m_s2,
        acc_recover_samples=n(f.accel_recover_s),
        rest_gyro_rad_s=f.rest_gyro_rad_s, rest_accel_m_s2=f.rest_accel_m_s2,
        rest_lp_alpha=_alpha(dt_s, f.rest_lowpass_s), rest_samples=n(f.rest_time_s),
        r_rest_bias=ng ** 2 / dt_s, bias_max_rad_s=f.bias_max_rad_s,
        mag_lp_alpha=_alpha(dt_s, f.mag_lowpass_s),
        mag_norm_tol=f.mag_norm_tol, mag_dip_tol_rad=f.mag_dip_tol_rad,
        mag_sample_tol=f.mag_sample_tol,
        mag_ref_alpha=_alpha(dt_s, f.mag_ref_tau_s), mag_new_samples=n(f.mag_new_field_s),
        **clip_params(f, dt_s, gyro_range_rad_s),
        k_hard_iron=_alpha(dt_s, f.mag_hard_iron_tau_s) if f.mag_hard_iron_tau_s > 0.0 else 0.0,
        hard_iron_turn_rad=f.mag_hard_iron_turn_rad,
        ref_var_alpha=_alpha(dt_s, f.reference_spread_tau_s),
        acc_var_gain=f.accel_spread_weight / (2.0 * gravity_m_s2 ** 2),
        mag_var_gain=f.mag_spread_corr_s / (2.0 * dt_s),
        K_acc=(ka, kab), K_acc_rest=(kar, kar_b), K_mag=(km, kmb),
        tau_acc_s=dt_s / ka, tau_mag_s=dt_s / km,
    )


def design_from_config(cfg: Config, dt_s: float | None = None) -> QkfDesign:
    dt = cfg.rates.imu_dt_s if dt_s is None else float(dt_s)
    return design_qkf(fusion_config(cfg), dt, cfg.robot.gravity_m_s2, gyro_range_rad_s(cfg))


def gyro_range_rad_s(cfg: Config) -> float:
    """The gyro's full scale, [board] gyro_range_dps, in rad/s."""
    from .calibration import sensor_full_scales

    return sensor_full_scales(cfg.tables)[1]


def qkf_context(d) -> dict[str, Any]:
    """Template context of qkf_params.h (d: codegen.design.Design)."""
    f = fusion_config(d.config)
    return {"q": design_from_config(d.config), "f": f,
            "estimator": ESTIMATORS.index(f.estimator), "estimator_name": f.estimator}
