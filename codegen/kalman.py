"""Kalman filter models of the sensor fusion (5.19)-(5.24) and their steady-state gains (5.15).

Three models, all discrete at the IMU period T_s:

* yaw (5.19): x = [phi, b_phi], u = gyro z rate, y = magnetometer yaw; Q (5.20) = q diag(T_s^2/2,
  T_s), R = var(v^m).
* tilt (5.21): x = [theta, b_theta, psi, b_psi], u = gyro rates, y = accelerometer pitch and roll;
  Q (5.22) block-diagonal, R = diag(r_diag).
* accel (5.23): x = [p, v, a] along one navigation axis, y = a; Q (5.24) (Brown & Hwang's
  Wiener-process covariance). Its observability matrix has rank 1, so the unstable p, v modes are
  not observable: no steady-state gain exists and the filter runs recursively only.

Two gains, and which one the thesis used
----------------------------------------
The DARE (5.15) gives the steady a-priori covariance P. From it,

* the measurement-update gain (5.12) ``K = P C^T (C P C^T + R)^-1``, used as x = x^- + K (y - C x^-);
* the one-step predictor gain ``L = A K``, used as x^-_{k+1} = A x^-_k + B u + L (y - C x^-_k).
  This is what ``control.dlqe`` returns.

With Table 1 (q = 0.01, R = 0.025, T_s = 0.02 s) the update gain is [0.05869, -0.08678] and the
predictor gain [0.06043, -0.08678]. The thesis's Appendix A hard-codes K = [0.0604, -0.0868],
i.e. the PREDICTOR gain, and then applies it as an update gain after the predict step. The
firmware here uses the update form; the headers carry both (``*_KF_K_INIT`` = update,
``YAW_KF_K_PREDICTOR_INIT`` = thesis form, documentation only), and so does ``--json``
(``"K"`` / ``"K_predictor"``).

The functions take ``dt_s`` as a parameter so the host can re-derive the matrices for logs
recorded at other rates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import AccelKfCfg, TiltKfCfg, YawKfCfg
from .dare import solve_discrete_are
from .errors import ConfigError
from .numeric import clean_roundoff

PREDICTOR_NOTE = ("K is the measurement-update gain P C^T (C P C^T + R)^-1 (5.12) at the DARE "
                  "(5.15) solution, applied as x = x^- + K (y - C x^-) (the firmware's form); "
                  "K_predictor = A K is the one-step predictor gain (what control.dlqe "
                  "returns) and is the form of the thesis's Appendix A gain [0.0604, -0.0868], "
                  "which its code applies as an update gain.")


@dataclass(frozen=True)
class KfModel:
    """Discrete linear model x+ = A x + B u + w, y = C x + v with E[ww'] = Q, E[vv'] = R.

    ``B`` has shape (n, 0) when the model has no input (accel).
    """
    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    dt_s: float

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.C.shape[0]

    @property
    def p(self) -> int:
        return self.B.shape[1]


@dataclass(frozen=True)
class SteadyState:
    """Steady-state solution of (5.15).

    Attributes
    ----------
    P : ndarray (n, n)
        a-priori covariance, the DARE solution.
    P_post : ndarray (n, n)
        a-posteriori covariance (I - K C) P.
    K : ndarray (n, m)
        measurement-update gain (5.12).
    K_predictor : ndarray (n, m)
        one-step predictor gain A K (control.dlqe's L).
    E : ndarray (n,)
        eigenvalues of the error dynamics A (I - K C) = A - L C (inside the unit circle).
    """
    P: np.ndarray
    P_post: np.ndarray
    K: np.ndarray
    K_predictor: np.ndarray
    E: np.ndarray


@dataclass(frozen=True)
class KfDesign:
    """A model with its initial covariance, mode and (when it exists) steady-state solution."""
    model: KfModel
    P0: np.ndarray
    steady: bool                    # the firmware runs the constant-gain form
    observability_rank: int
    solution: SteadyState | None    # None for the accel model

    @property
    def K(self) -> np.ndarray:
        """Steady update gain (n x m); zeros when no steady state exists."""
        if self.solution is None:
            return np.zeros((self.model.n, self.model.m))
        return self.solution.K


def _check_dt(dt_s: float) -> float:
    dt = float(dt_s)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ConfigError("rates.imu_dt_s", f"sampling time must be > 0, got {dt_s!r}")
    return dt


def yaw_model(q: float, r: float, dt_s: float) -> KfModel:
    """Gyro + magnetometer yaw model (5.19) with Q of (5.20) and R = r.

    Parameters
    ----------
    q : float
        process-noise tuning (>= 0).
    r : float
        magnetometer yaw variance var(v^m), rad^2 (> 0).
    dt_s : float
        sampling time T_s.
    """
    ts = _check_dt(dt_s)
    A = np.array([[1.0, -ts], [0.0, 1.0]])
    B = np.array([[ts], [0.0]])
    C = np.array([[1.0, 0.0]])
    Q = q * np.diag([ts * ts / 2.0, ts])
    R = np.array([[float(r)]])
    return KfModel("yaw", A, B, C, Q, R, ts)


def tilt_model(q: float, r_diag, dt_s: float) -> KfModel:
    """Gyro + accelerometer pitch/roll model (5.21) with Q of (5.22), states
    [theta, b_theta, psi, b_psi], outputs [theta, psi], inputs [w_theta, w_psi].

    Parameters
    ----------
    q : float
        process-noise tuning (>= 0).
    r_diag : sequence of 2 floats
        variances of the accelerometer pitch and roll, rad^2 (> 0).
    dt_s : float
        sampling time T_s.
    """
    ts = _check_dt(dt_s)
    a1 = np.array([[1.0, -ts], [0.0, 1.0]])
    A = np.block([[a1, np.zeros((2, 2))], [np.zeros((2, 2)), a1]])
    B = np.array([[ts, 0.0], [0.0, 0.0], [0.0, ts], [0.0, 0.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    Q = q * np.diag([ts * ts / 2.0, ts, ts * ts / 2.0, ts])
    R = np.diag(np.asarray(r_diag, dtype=float))
    return KfModel("tilt", A, B, C, Q, R, ts)


def accel_model(q: float, r: float, dt_s: float) -> KfModel:
    """Accelerometer double-integration model (5.23), states [p, v, a], y = a, Q of (5.24).

    Parameters
    ----------
    q : float
        process-noise tuning (>= 0).
    r : float
        accelerometer noise variance, (m/s^2)^2 (> 0).
    dt_s : float
        sampling time T_s.
    """
    ts = _check_dt(dt_s)
    A = np.array([[1.0, ts, ts * ts / 2.0], [0.0, 1.0, ts], [0.0, 0.0, 1.0]])
    B = np.zeros((3, 0))
    C = np.array([[0.0, 0.0, 1.0]])
    Q = q * np.array([[ts**5 / 20.0, ts**4 / 8.0, ts**3 / 6.0],
                      [ts**4 / 8.0, ts**3 / 3.0, ts**2 / 2.0],
                      [ts**3 / 6.0, ts**2 / 2.0, ts]])
    R = np.array([[float(r)]])
    return KfModel("accel", A, B, C, Q, R, ts)


def observability_rank(model: KfModel) -> int:
    """Rank of [C; C A; ...; C A^(n-1)]."""
    blocks = [model.C]
    for _ in range(model.n - 1):
        blocks.append(blocks[-1] @ model.A)
    return int(np.linalg.matrix_rank(np.vstack(blocks)))


def steady_state(model: KfModel) -> SteadyState:
    """Solve the filter DARE (5.15) for the a-priori P and form both gains.

    Raises
    ------
    ValueError
        when no stabilizing solution exists (unobservable unstable modes, or Q too small to
        excite them); callers turn it into a ConfigError naming their key.
    """
    A, C, Q, R = model.A, model.C, model.Q, model.R
    rank = observability_rank(model)
    if rank < model.n:
        raise ValueError(f"observability matrix has rank {rank} < {model.n}: no steady state")
    try:
        # The filter DARE is the control DARE of the dual system (A^T, C^T).
        P = solve_discrete_are(A.T, C.T, Q, R)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"the Riccati equation (5.15) has no stabilizing solution: {exc}"
                         ) from None
    P = 0.5 * (P + P.T)
    S = C @ P @ C.T + R
    K = np.linalg.solve(S.T, (P @ C.T).T).T      # P C^T S^-1 without an explicit inverse
    L = A @ K
    E = np.linalg.eigvals(A - L @ C)
    if not (np.all(np.isfinite(P)) and np.all(np.abs(E) < 1.0 - 1e-12)):
        raise ValueError("the Riccati solution does not give stable error dynamics "
                         f"(|eig(A - L C)| = {np.abs(E)})")
    P_post = (np.eye(model.n) - K @ C) @ P
    return SteadyState(P=clean_roundoff(P), P_post=clean_roundoff(0.5 * (P_post + P_post.T)),
                       K=clean_roundoff(K), K_predictor=clean_roundoff(L), E=E)


def _design(model: KfModel, p0_diag, mode: str, key: str) -> KfDesign:
    rank = observability_rank(model)
    try:
        sol = steady_state(model)
    except ValueError as exc:
        if mode == "steady":
            raise ConfigError(f"{key}.q", f"mode = \"steady\" needs a steady-state gain, but "
                              f"{exc}; use q > 0 or mode = \"recursive\"") from None
        sol = None
    return KfDesign(model=model, P0=np.diag(np.asarray(p0_diag, dtype=float)),
                    steady=(mode == "steady"), observability_rank=rank, solution=sol)


def design_yaw(cfg: YawKfCfg, dt_s: float) -> KfDesign:
    """[yaw_kf] design at sampling time ``dt_s``."""
    return _design(yaw_model(cfg.q, cfg.r, dt_s), cfg.p0_diag, cfg.mode, "yaw_kf")


def design_tilt(cfg: TiltKfCfg, dt_s: float) -> KfDesign:
    """[tilt_kf] design at sampling time ``dt_s``."""
    return _design(tilt_model(cfg.q, cfg.r_diag, dt_s), cfg.p0_diag, cfg.mode, "tilt_kf")


def design_accel(cfg: AccelKfCfg, dt_s: float) -> KfDesign:
    """[accel_kf] design: always recursive, no steady state (rank-1 observability, (5.23))."""
    model = accel_model(cfg.q, cfg.r, dt_s)
    return KfDesign(model=model, P0=np.diag(np.asarray(cfg.p0_diag, dtype=float)),
                    steady=False, observability_rank=observability_rank(model), solution=None)
