"""LQR gain for the linearized tracking-error model (3.5)-(3.9).

Model. Linearizing (2.16) at e = 0 with u = u_r + u' (u_r the feedforward of (2.18)) gives

    de/dt = A e - B u',    A = [[0, w_r, 0], [-w_r, 0, v_r], [0, 0, 0]],   B = [[1, 0], [0, 0], [0, 1]]

The thesis writes this as de/dt = A e + B (-K e) (3.5): with the feedback u' = K e the closed
loop is A - B K, which is exactly the loop the standard LQR on (A, B) stabilizes. So

    u = u_r + K e,   e = R(phi)^T (p_r - p)   (2.12),     K = R^-1 B^T P   (P from (3.8))

(the thesis's (3.9) prints K = -R^-1 B P, a misprint). The thesis defaults
(Q = diag(1, 50, 0), R = I, v_r = 0.1 m/s, w_r = 0) give K = [[1, 0, 0], [0, 7.0711, 1.1892]].

With ``discrete=True`` the model is discretized with a zero-order hold at the control period and
the gain comes from the discrete Riccati equation (control.dlqr); the same u = u_r + K e holds,
K then being the gain of the sampled loop.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import LqrCfg
from .errors import ConfigError
from .numeric import clean_roundoff

CONVENTION = "u = u_r + K e, e = R(phi)^T (p_r - p)"


@dataclass(frozen=True)
class LqrDesign:
    """Result of :func:`design_lqr`.

    Attributes
    ----------
    K : ndarray (2, 3)
        state-feedback gain, u = u_r + K e.
    S : ndarray (3, 3)
        Riccati solution (P of (3.8), or of the discrete ARE).
    E : ndarray (3,) complex
        closed-loop eigenvalues of A - B K (continuous) or Ad - Bd K (discrete).
    A, B : ndarray
        the model the gain was designed on (continuous (3.5), or its ZOH discretization).
    Q, R : ndarray
        weights.
    discrete : bool
    dt_s : float or None
        sampling period of the discrete design.
    """
    K: np.ndarray
    S: np.ndarray
    E: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    v_r_m_s: float
    w_r_rad_s: float
    discrete: bool
    dt_s: float | None


def error_model(v_r_m_s: float, w_r_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A and B of the linearized error model (3.5) at the operating point (v_r, w_r).

    Parameters
    ----------
    v_r_m_s, w_r_rad_s : float
        feedforward linear and angular velocity of the reference.

    Returns
    -------
    A : ndarray (3, 3)
    B : ndarray (3, 2)
        with the sign convention of the module docstring: closed loop A - B K for u' = K e.
    """
    A = np.array([[0.0, w_r_rad_s, 0.0],
                  [-w_r_rad_s, 0.0, v_r_m_s],
                  [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0],
                  [0.0, 0.0],
                  [0.0, 1.0]])
    return A, B


def discretize(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization of (A, B) at ``dt_s``: expm of the block matrix
    [[A, B], [0, 0]] dt (what control.c2d(method="zoh") computes; tests compare the two)."""
    import scipy.linalg as sl

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sl.expm(M * dt_s)
    return E[:n, :n], E[:n, n:]


def controllability_matrix(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """[B, AB, ..., A^(n-1) B] (control.ctrb)."""
    blocks = [B]
    for _ in range(A.shape[0] - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


def _riccati_gain(A, B, Q, R, discrete: bool):
    """K and the Riccati solution P by SciPy's solvers, the equations python-control's lqr /
    dlqr solve (without slycot they call the same SciPy routines; tests compare the gains).
    SciPy directly: importing python-control costs about 1-2 s of every command's start."""
    import scipy.linalg as sl

    if discrete:
        P = sl.solve_discrete_are(A, B, Q, R)
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    else:
        P = sl.solve_continuous_are(A, B, Q, R)
        K = np.linalg.solve(R, B.T @ P)
    return K, P


def is_stable(E: np.ndarray, discrete: bool, margin: float = 1e-9) -> bool:
    """Continuous: every Re(E) < -margin; discrete: every |E| < 1 - margin."""
    E = np.asarray(E)
    if discrete:
        return bool(np.all(np.abs(E) < 1.0 - margin))
    return bool(np.all(E.real < -margin))


def design_lqr(v_r_m_s: float, w_r_rad_s: float, q_diag, r_diag, *, discrete: bool = False,
               dt_s: float | None = None) -> LqrDesign:
    """LQR gain of the tracking-error model (3.5) at (v_r, w_r).

    Parameters
    ----------
    v_r_m_s, w_r_rad_s : float
        operating point (feedforward velocities).
    q_diag : sequence of 3 floats
        Q = diag(alpha_x, alpha_y, alpha_phi), >= 0.
    r_diag : sequence of 2 floats
        R = diag(r_v, r_w), > 0.
    discrete : bool
        False: continuous design with control.lqr; True: control.dlqr on the ZOH model at dt_s.
    dt_s : float
        control period, required when ``discrete``.

    Returns
    -------
    LqrDesign

    Raises
    ------
    ConfigError
        ``lqr.v_r_m_s`` when (A, B) is not controllable (v_r = w_r = 0); ``lqr.q_diag`` when no
        stabilizing gain exists or the closed loop is not stable.
    """
    A, B = error_model(v_r_m_s, w_r_rad_s)
    Q = np.diag(np.asarray(q_diag, dtype=float))
    R = np.diag(np.asarray(r_diag, dtype=float))
    rank = np.linalg.matrix_rank(controllability_matrix(A, B))
    if rank < A.shape[0]:
        raise ConfigError("lqr.v_r_m_s", f"operating point (v_r, w_r) = ({v_r_m_s:g}, "
                          f"{w_r_rad_s:g}) is not controllable (rank {rank} < 3): the lateral "
                          "error cannot be corrected when the reference stands still; use "
                          "v_r != 0 or w_r != 0")
    if discrete:
        if dt_s is None or not dt_s > 0.0:
            raise ConfigError("rates.control_dt_s", "a discrete LQR design needs dt_s > 0")
        A_use, B_use = discretize(A, B, dt_s)
    else:
        A_use, B_use = A, B
    try:
        K, S = _riccati_gain(A_use, B_use, Q, R, discrete)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigError("lqr.q_diag", f"no stabilizing LQR gain for Q = diag{tuple(q_diag)}: "
                          f"{exc}") from None
    K = clean_roundoff(K)
    S = clean_roundoff(S)
    # Recompute the eigenvalues from the gain actually written, not the solver's copy.
    E = np.linalg.eigvals(A_use - B_use @ K)
    E = E[np.lexsort((E.imag, E.real))]
    if not (np.all(np.isfinite(K)) and is_stable(E, discrete)):
        where = "unit circle" if discrete else "left half plane"
        raise ConfigError("lqr.q_diag", f"closed loop A - B K is not stable (eigenvalues "
                          f"{np.array2string(E, precision=4)} not inside the {where}): Q must "
                          "weight every error that the loop can see")
    return LqrDesign(K=K, S=S, E=E, A=A_use, B=B_use, Q=Q, R=R, v_r_m_s=float(v_r_m_s),
                     w_r_rad_s=float(w_r_rad_s), discrete=bool(discrete),
                     dt_s=float(dt_s) if discrete else None)


def design_from_config(cfg: LqrCfg, control_dt_s: float) -> LqrDesign:
    """:func:`design_lqr` with the [lqr] section and the control period."""
    return design_lqr(cfg.v_r_m_s, cfg.w_r_rad_s, cfg.q_diag, cfg.r_diag,
                      discrete=cfg.discrete, dt_s=control_dt_s)


# ------------------------------------------------------------------------------ gain schedule
@dataclass(frozen=True)
class LqrSchedule:
    """LQR gains over a uniform grid of operating points (the core interpolates: linearly in
    v_r for a one-column table, else bilinearly).

    v_m_s (nv,), w_rad_s (nw,): the grid, v from schedule_v_min_m_s to limits.v_max_m_s, w from
    -limits.w_max_rad_s to +limits.w_max_rad_s (over_w) or the single w_r = 0; K (nv, nw, 2,
    3): the gain at each point, u = u_r + K e as for the fixed gain. enabled: lqr.schedule.
    over_w: lqr.schedule_w.

    What is scheduled. With over_w false (the default) the table has one column (w_rad_s =
    [0], nw = 1), the designs at (v_r, 0): the schedule follows the speed only, which keeps
    the lateral loop of the fixed design (Q, R of [lqr]) at each speed: K_y = sqrt(alpha_y /
    r_w), K_phi = sqrt(2 K_y v_r), damping 1/sqrt(2) at every v_r, where the fixed gain's damping falls from 0.71 at 0.1 m/s
    to 0.41 at 0.3 m/s. With over_w true each point is designed at its own w_r: the LTI model
    (3.5) of a reference that turns at w_r forever, for which the LQR corrects the lateral
    error through the speed (|K[0, 1]| about 4-6 for |w_r| >= 0.1 rad/s) and lets the frame's
    rotation turn it into along-track error. That pays off only after about a quarter turn of
    the reference (pi / (2 |w_r|): 16 s at 0.1 rad/s), longer than the arcs between the sign
    changes of the test trajectories, and its speed corrections saturate at v_max (0.1 m/s of
    headroom at 0.3 m/s): measured worse than the fixed gain on every S-curve (README).

    Consistency with the fixed design: with schedule_v_min_m_s = lqr.v_r_m_s (0.1 m/s) and
    lqr.w_r_rad_s = 0, the first row is the fixed gain, so at and below the thesis's speed
    (every thesis trajectory, turning on the spot) the scheduled core runs the fixed gain.

    Loss of controllability: at v_r = w_r = 0 the error model (3.5) has rank 2 (the lateral
    error cannot be corrected by a standing reference), so no LQR gain exists there. The grid
    therefore starts at v_r = schedule_v_min_m_s > 0, where (A, B) is controllable for every
    w_r, and the core clamps (v_r, w_r) into the grid: below v_min (standing, turning on the
    spot, reversing) it uses the gains of v_min, i.e. it keeps the lateral-error gain of a slow
    forward motion instead of letting it go to zero. The lookup multiplies by the stored
    reciprocal grid steps, so the core never divides.
    """
    enabled: bool
    v_m_s: np.ndarray
    w_rad_s: np.ndarray
    K: np.ndarray
    discrete: bool
    over_w: bool = False

    @property
    def inv_dv(self) -> float:
        return 1.0 / float(self.v_m_s[1] - self.v_m_s[0])

    @property
    def inv_dw(self) -> float:
        """1 / the w_r step; 0 for a one-column table (over v_r only), where the core does
        not look at w_r."""
        if len(self.w_rad_s) < 2:
            return 0.0
        return 1.0 / float(self.w_rad_s[1] - self.w_rad_s[0])


def _fast_gain(v_r: float, w_r: float, Q: np.ndarray, R: np.ndarray, discrete: bool,
               dt_s: float | None) -> np.ndarray:
    """K of design_lqr by SciPy's Riccati solvers directly (the same equations as control.lqr /
    control.dlqr, without their per-call overhead: a schedule needs nv * nw of them)."""
    import scipy.linalg as sl

    A, B = error_model(v_r, w_r)
    if discrete:
        A, B = discretize(A, B, dt_s)
        P = sl.solve_discrete_are(A, B, Q, R)
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        E = np.linalg.eigvals(A - B @ K)
    else:
        P = sl.solve_continuous_are(A, B, Q, R)
        K = np.linalg.solve(R, B.T @ P)
        E = np.linalg.eigvals(A - B @ K)
    if not (np.all(np.isfinite(K)) and is_stable(E, discrete)):
        raise ConfigError("lqr.q_diag", f"no stabilizing scheduled gain at (v_r, w_r) = "
                          f"({v_r:g}, {w_r:g})")
    return clean_roundoff(K)


def design_schedule(cfg: LqrCfg, v_max_m_s: float, w_max_rad_s: float,
                    control_dt_s: float) -> LqrSchedule:
    """The gain table of [lqr] schedule_* over the [limits] (see LqrSchedule for what is
    scheduled and why)."""
    if not cfg.schedule_v_min_m_s < v_max_m_s:
        raise ConfigError("lqr.schedule_v_min_m_s", f"must be < limits.v_max_m_s = "
                          f"{v_max_m_s:g}")
    v = np.linspace(cfg.schedule_v_min_m_s, v_max_m_s, cfg.schedule_v_points)
    # over v_r only: one column, the (v_r, 0) designs (the core then interpolates linearly)
    w = (np.linspace(-w_max_rad_s, w_max_rad_s, cfg.schedule_w_points) if cfg.schedule_w
         else np.zeros(1))
    Q = np.diag(np.asarray(cfg.q_diag, float))
    R = np.diag(np.asarray(cfg.r_diag, float))
    K = np.zeros((len(v), len(w), 2, 3))
    dt = control_dt_s if cfg.discrete else None
    for i, vr in enumerate(v):
        for j, wr in enumerate(w):
            K[i, j] = _fast_gain(float(vr), float(wr), Q, R, cfg.discrete, dt)
    return LqrSchedule(enabled=bool(cfg.schedule), v_m_s=v, w_rad_s=w, K=K,
                       discrete=bool(cfg.discrete), over_w=bool(cfg.schedule_w))


def schedule_from_config(cfg, control_dt_s: float | None = None) -> LqrSchedule:
    """design_schedule with a whole codegen Config."""
    return design_schedule(cfg.lqr, cfg.limits.v_max_m_s, cfg.limits.w_max_rad_s,
                           cfg.rates.control_dt_s if control_dt_s is None else control_dt_s)
