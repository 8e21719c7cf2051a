"""The whole design from one validated config: LQR, Klancar, the three Kalman filters,
calibration and trajectories, plus its JSON form (``python -m codegen --json``)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import __version__, attitude, kalman, klancar, lqr
from .config import Config, check_soft_iron
from .errors import ConfigError
from .trajectories import Trajectory, normalise


@dataclass(frozen=True)
class Design:
    config: Config
    lqr: lqr.LqrDesign
    klancar: klancar.KlancarParams
    klancar_at_lqr_point: klancar.KlancarGains  # gains at (lqr.v_r_m_s, lqr.w_r_rad_s)
    yaw_kf: kalman.KfDesign
    tilt_kf: kalman.KfDesign
    accel_kf: kalman.KfDesign
    trajectories: tuple[Trajectory, ...]
    generator_version: str = __version__
    lqr_schedule: lqr.LqrSchedule | None = None   # gain table over (v_r, w_r), lqr.schedule

    @property
    def input_hash(self) -> str:
        return self.config.input_hash


def build_design(cfg: Config) -> Design:
    """Run every design function on the config.

    Raises
    ------
    ConfigError
        naming the key whose value makes a design impossible (uncontrollable LQR operating
        point, unstable closed loop, no steady-state Kalman gain in steady mode).
    """
    dt = cfg.rates.imu_dt_s
    kp = klancar.params_from_config(cfg.klancar)
    d = Design(
        config=cfg,
        lqr=lqr.design_from_config(cfg.lqr, cfg.rates.control_dt_s),
        klancar=kp,
        klancar_at_lqr_point=klancar.scheduled_gains(kp, cfg.lqr.v_r_m_s, cfg.lqr.w_r_rad_s),
        yaw_kf=kalman.design_yaw(cfg.yaw_kf, dt),
        tilt_kf=kalman.design_tilt(cfg.tilt_kf, dt),
        accel_kf=kalman.design_accel(cfg.accel_kf, dt),
        trajectories=tuple(normalise(t, i) for i, t in enumerate(cfg.trajectories)),
        lqr_schedule=lqr.schedule_from_config(cfg),
    )
    validate_design(d)
    return d


def validate_design(d: Design) -> None:
    """Last line of defence before anything is written: refuse an unstable LQR loop, a steady
    Kalman gain with unstable error dynamics, a soft-iron matrix that is not symmetric PD, or a
    non-finite number anywhere."""
    if not lqr.is_stable(np.linalg.eigvals(d.lqr.A - d.lqr.B @ d.lqr.K), d.lqr.discrete):
        raise ConfigError("lqr.q_diag", "closed loop A - B K is not stable")
    for name, kd in (("yaw_kf", d.yaw_kf), ("tilt_kf", d.tilt_kf)):
        if kd.steady:
            m = kd.model
            if kd.solution is None:
                raise ConfigError(f"{name}.mode", "steady mode without a steady-state gain")
            e = np.linalg.eigvals(m.A @ (np.eye(m.n) - kd.solution.K @ m.C))
            if not np.all(np.abs(e) < 1.0):
                raise ConfigError(f"{name}.q", "steady-state filter error dynamics unstable")
    check_soft_iron(d.config.calibration.mag_soft_iron_inv, "calibration.mag_soft_iron_inv")
    attitude.design_from_config(d.config)       # [fusion]: raises ConfigError on a bad key
    arrays = [d.lqr.K, d.yaw_kf.K, d.tilt_kf.K]
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ConfigError("lqr", "a designed gain is not finite")


# --------------------------------------------------------------------------------------------
# JSON
# --------------------------------------------------------------------------------------------

def _m(a: np.ndarray) -> Any:
    return np.asarray(a, dtype=float).tolist()


def _eig(e: np.ndarray) -> list[list[float]]:
    return [[float(np.real(x)), float(np.imag(x))] for x in np.asarray(e)]


def _kf_json(kd: kalman.KfDesign, mode: str) -> dict[str, Any]:
    m = kd.model
    out: dict[str, Any] = {
        "model": {"A": _m(m.A), "B": _m(m.B), "C": _m(m.C), "Q": _m(m.Q), "R": _m(m.R),
                  "n": m.n, "m": m.m, "p": m.p},
        "dt_s": m.dt_s, "mode": mode, "steady": kd.steady, "P0": _m(kd.P0),
        "observability_rank": kd.observability_rank,
    }
    sol = kd.solution
    if sol is None:
        out.update({"K": None, "K_predictor": None, "P": None, "P_posterior": None,
                    "error_eigenvalues": None,
                    "note": "no steady state: observability rank "
                            f"{kd.observability_rank} < {m.n}; recursive filter only"})
        return out
    flat = m.m == 1         # single-output filters: gains as plain vectors [k_1, ..., k_n]
    out.update({
        "K": _m(sol.K[:, 0]) if flat else _m(sol.K),
        "K_predictor": _m(sol.K_predictor[:, 0]) if flat else _m(sol.K_predictor),
        "P": _m(sol.P), "P_posterior": _m(sol.P_post),
        "error_eigenvalues": _eig(sol.E),
        "note": kalman.PREDICTOR_NOTE,
    })
    return out


def design_json(d: Design) -> dict[str, Any]:
    """The design as plain JSON-serialisable data (see ``python -m codegen --json``)."""
    cfg = d.config
    kg = d.klancar_at_lqr_point
    return {
        "generator_version": d.generator_version,
        "config": cfg.source_name,
        "input_hash": cfg.input_hash,
        "robot": {"wheel_base_m": cfg.robot.wheel_base_m,
                  "wheel_radius_m": cfg.robot.wheel_radius_m,
                  "encoder_ppr": cfg.robot.encoder_ppr,
                  "encoder_quadrature": cfg.robot.encoder_quadrature,
                  "encoder_counts_per_rev": cfg.robot.counts_per_rev,
                  "gravity_m_s2": cfg.robot.gravity_m_s2},
        "rates": {"imu_dt_s": cfg.rates.imu_dt_s, "control_dt_s": cfg.rates.control_dt_s,
                  "decimation": cfg.rates.decimation},
        "limits": {"v_max_m_s": cfg.limits.v_max_m_s, "w_max_rad_s": cfg.limits.w_max_rad_s},
        "lqr": {"K": _m(d.lqr.K), "S": _m(d.lqr.S), "E": _eig(d.lqr.E),
                "convention": lqr.CONVENTION, "A": _m(d.lqr.A), "B": _m(d.lqr.B),
                "Q": _m(d.lqr.Q), "R": _m(d.lqr.R), "v_r_m_s": d.lqr.v_r_m_s,
                "w_r_rad_s": d.lqr.w_r_rad_s, "discrete": d.lqr.discrete, "dt_s": d.lqr.dt_s},
        # the gain table the core interpolates with lqr.schedule (grid, gains, how designed)
        "lqr_schedule": lqr.schedule_json(d.lqr_schedule),
        "klancar": {"zeta": d.klancar.zeta, "g": d.klancar.g, "convention": klancar.CONVENTION,
                    "schedule": "w_n = sqrt(w_r^2 + g v_r^2), K_x = K_phi = 2 zeta w_n, "
                                "K_y = g v_r",
                    "at_lqr_operating_point": {
                        "v_r_m_s": cfg.lqr.v_r_m_s, "w_r_rad_s": cfg.lqr.w_r_rad_s,
                        "w_n": kg.w_n, "K_x": kg.k_x, "K_y": kg.k_y, "K_phi": kg.k_phi,
                        "poles": _eig(klancar.design_poles(d.klancar, kg.w_n))}},
        "yaw_kf": _kf_json(d.yaw_kf, cfg.yaw_kf.mode),
        "tilt_kf": dict(_kf_json(d.tilt_kf, cfg.tilt_kf.mode),
                        accel_reject_m_s2=cfg.tilt_kf.accel_reject_m_s2,
                        accel_recovery_s=cfg.tilt_kf.accel_recovery_s),
        "accel_kf": dict(_kf_json(d.accel_kf, "recursive"),
                         discriminator_m_s2=cfg.accel_kf.discriminator_m_s2,
                         zvu_buffer=cfg.accel_kf.zvu_buffer),
        "calibration": {"accel_offset_m_s2": list(cfg.calibration.accel_offset_m_s2),
                        "gyro_offset_rad_s": list(cfg.calibration.gyro_offset_rad_s),
                        "mag_hard_iron": list(cfg.calibration.mag_hard_iron),
                        "mag_soft_iron_inv": [list(r) for r in cfg.calibration.mag_soft_iron_inv],
                        "mag_heading_offset_rad": cfg.calibration.mag_heading_offset_rad,
                        "convention": "a_c = a_m + accel_offset, w_c = w_m + gyro_offset, "
                                      "B_c = mag_soft_iron_inv (B_m - mag_hard_iron)"},
        "trajectories": {t.name: {"id": t.index, "ident": t.ident, "v_m_s": t.v_m_s,
                                  "start": list(t.start), "duration_s": t.duration_s,
                                  "segments": [list(s) for s in t.segments],
                                  "segment_fields": ["turn_rad", "duration_s", "v_m_s",
                                                     "w_rad_s"]}
                         for t in d.trajectories},
        "firmware": {"default_trajectory": cfg.firmware.default_trajectory,
                     "default_controller": cfg.firmware.default_controller,
                     "default_feedback": cfg.firmware.default_feedback},
        "fusion": _fusion_json(cfg),
    }


def _fusion_json(cfg: Config) -> dict[str, Any]:
    """[fusion]: the estimator and qkf's design at the IMU rate (codegen/attitude.py)."""
    from dataclasses import asdict
    q = attitude.design_from_config(cfg)
    return {"estimator": attitude.fusion_config(cfg).estimator, "qkf": asdict(q)}
