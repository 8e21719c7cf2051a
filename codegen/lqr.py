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

import dataclasses
import functools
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
    [0], nw = 1), the designs at (v_r, 0): the schedule follows the speed only. Two things
    change with the speed above the fixed design's v_r_m_s (below it every point is the plain
    LQR of [lqr]'s Q, R, the fixed gain at v_r_m_s):

    1. schedule_scale: for w_r = 0, A(s v) = s A(v); with R fixed, Q -> s^2 Q gives P -> s P
       and K(s v) = s K(v): the closed loop of the thesis's weights (tuned at 0.1 m/s) per
       metre of path, at every speed ("distance"). The lateral error is kinematic in v_r
       (de_y/dt = v_r e_phi at w_r = 0), the along-track one is not (de_x/dt = -dv): "lateral"
       (shipped) scales only alpha_y and alpha_phi by (v_r / v_r_m_s)^2, so the lateral loop
       is the same per metre (K_y, K_phi times v_r / v_r_m_s without lag; damping 1/sqrt(2)
       of the fixed design) while the along-track loop keeps its design, which the drive lag
       limits and not the path. Measured why: with AGM feedback a harder along-track
       reaction to a push is added by the accelerometer integration to the push it measures
       ("distance": +32 % RMS on the disturbed s-curve-fast, README). With the same Q at
       every speed ("none") the lateral gains grow only as sqrt(v_r).
    2. schedule_drive_lag_s > 0: the wheels reach a commanded speed with a first-order lag
       (sim.wheels.tau_s simulates 0.2 s), and the core commands at 10 Hz. The continuous LQR
       of the scaled weights ignores both; in that loop its damping falls to 0.09 at 0.4 m/s
       (the fixed gain's to 0.12; at 0.1 m/s it is 0.69). Each point above v_r_m_s is
       therefore the static 2x3 gain that minimises the same LQ cost on the ZOH-sampled model
       with the lag (:func:`lag_aware_gain`, started from the LQR gain): damping 0.28-0.69 over
       the grid (0.19-0.69 over (v_r, w_r)), at lateral gains about half the lag-free ones
       (13.3 instead of 28.3 at 0.4 m/s: the lag cannot be hurried) and K_x 0.83.

    With over_w true each point is designed at its own w_r, with the same two steps: the LTI
    model (3.5) of a reference that turns at w_r forever, for which the LQR corrects the
    lateral error through the speed (|K[0, 1]| about 4-8 at |w_r| >= 0.2 rad/s) and lets the
    frame's rotation turn it into along-track error. That pays off only after about a quarter
    turn of the reference (pi / (2 |w_r|): 16 s at 0.1 rad/s), longer than the arcs between
    the sign changes of the test trajectories, and its speed corrections saturate at v_max
    (0.1 m/s of headroom at 0.3 m/s): see the report's verdict (README).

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
    scale: str = "none"
    drive_lag_s: float = 0.0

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
    """K of design_lqr at one schedule point (the same _riccati_gain, without design_lqr's
    checks and record: a schedule needs nv * nw of them)."""
    A, B = error_model(v_r, w_r)
    if discrete:
        A, B = discretize(A, B, dt_s)
    try:
        K, _ = _riccati_gain(A, B, Q, R, discrete)
    except (ValueError, np.linalg.LinAlgError):
        K = np.full((B.shape[1], A.shape[0]), np.nan)
    if not (np.all(np.isfinite(K)) and is_stable(np.linalg.eigvals(A - B @ K), discrete)):
        raise ConfigError("lqr.q_diag", f"no stabilizing scheduled gain at (v_r, w_r) = "
                          f"({v_r:g}, {w_r:g})")
    return clean_roundoff(K)


# ------------------------------------------------------------------ drive-lag-aware static gain
GAIN_DIGITS = 6         # significant digits of a lag-aware gain: a stable, readable header


def lagged_model(v_r: float, w_r: float, lag_s: float, dt_s: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The error model (3.5) behind a first-order drive lag, ZOH-sampled at dt_s.

    State z = [e (3), d (2)], d = [dv, dw] the speed deviations the wheels actually deliver,
    lagging the commanded u' = K e by lag_s: de/dt = A e - B d, dd/dt = (u' - d) / lag_s, i.e.
    F = [[A, -B], [0, -I/lag]], G = [[0], [I/lag]]. Returns (Fd, Gd, C) with C = [I3, 0] the
    part the controller sees (it feeds back e only: a static output feedback u' = K C z)."""
    import scipy.linalg as sl

    A, B = error_model(v_r, w_r)
    F = np.block([[A, -B], [np.zeros((2, 3)), -np.eye(2) / lag_s]])
    G = np.vstack([np.zeros((3, 2)), np.eye(2) / lag_s])
    M = sl.expm(np.block([[F, G], [np.zeros((2, 7))]]) * dt_s)
    C = np.hstack([np.eye(3), np.zeros((3, 2))])
    return M[:5, :5], M[:5, 5:], C


def lagged_cost(K: np.ndarray, Fd: np.ndarray, Gd: np.ndarray, C: np.ndarray, Q: np.ndarray,
                R: np.ndarray, dt_s: float) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """LQ cost of u' = K C z on the sampled lagged model: J = trace(P X0), X0 = C^T C (a unit
    initial tracking error, the lag states at rest), P the cost-to-go of the per-step cost
    dt (e^T Q e + u'^T R u'). Returns (J, gradient dJ/dK, P, L) with L the state
    correlation (L = Acl L Acl^T + X0); J = inf when the loop is not stable."""
    import scipy.linalg as sl

    Acl = Fd + Gd @ K @ C
    if not np.max(np.abs(np.linalg.eigvals(Acl))) < 1.0:
        return float("inf"), np.full_like(K, np.nan), None, None
    Qz = C.T @ Q @ C * dt_s
    Rd = R * dt_s
    P = sl.solve_discrete_lyapunov(Acl.T, Qz + C.T @ K.T @ Rd @ K @ C)
    L = sl.solve_discrete_lyapunov(Acl, C.T @ C)
    grad = 2.0 * (Rd @ K @ C @ L @ C.T + Gd.T @ P @ Acl @ L @ C.T)
    return float(np.trace(P @ C.T @ C)), grad, P, L


def lag_aware_gain(v_r: float, w_r: float, Q: np.ndarray, R: np.ndarray, lag_s: float,
                   dt_s: float, K0, *, tol: float = 1e-8,
                   max_iter: int = 500) -> np.ndarray:
    """The 2x3 static gain minimising :func:`lagged_cost` (static output feedback LQR: the
    controller feeds back e, not the lag states), from the first stabilising start of K0 (one
    2x3 gain or a sequence of them, tried in order).

    Deterministic: the Anderson-Moore iteration (stationarity of J solved for K with P and L
    frozen, K+ = -(Rd + Gd^T P Gd)^-1 Gd^T P Fd L C^T (C L C^T)^-1) used as a direction
    K+ - K, which is a descent direction (<grad, K+ - K> = -2 tr(D^T M D N), M, N > 0; Makila &
    Toivonen 1987), with an Armijo backtracking step that keeps the loop stable. Stops when the
    gradient is below tol relative to the cost or a step no longer lowers it. The iteration
    keeps the structure of its start: at w_r = 0 the mirror-symmetric gain (K_vy = K_vphi =
    K_wx = 0, a left offset corrected like a right one), which is the minimum among such gains;
    at the top speeds it is a saddle of the full 6-entry cost (at 0.4 m/s a pair of mirrored
    asymmetric gains costs 0.5 % less: not worth a controller that treats left and right
    differently). The gain is rounded to GAIN_DIGITS significant digits, so the rendered
    header does not depend on the last bits of LAPACK."""
    Fd, Gd, C = lagged_model(v_r, w_r, lag_s, dt_s)
    Rd = R * dt_s
    starts = [K0] if np.ndim(K0) == 2 else list(K0)
    for K in starts:
        K = np.array(K, float)
        J, grad, P, L = lagged_cost(K, Fd, Gd, C, Q, R, dt_s)
        if np.isfinite(J):
            break
    else:
        raise ConfigError("lqr.schedule_drive_lag_s", f"the LQR gain at (v_r, w_r) = "
                          f"({v_r:g}, {w_r:g}) does not stabilise the loop with a "
                          f"{lag_s:g} s drive lag sampled at {dt_s:g} s, so no lag-aware gain "
                          "can start from it; use a smaller lag or control period")
    for _ in range(max_iter):
        if np.linalg.norm(grad) <= tol * max(J, 1e-300):
            break
        CLC = C @ L @ C.T
        K_am = -np.linalg.solve(Rd + Gd.T @ P @ Gd, Gd.T @ P @ Fd @ L @ C.T) @ np.linalg.inv(CLC)
        D = K_am - K
        slope = float(np.sum(grad * D))         # < 0: a descent direction
        step = 1.0
        while step > 1e-12:
            J1, g1, P1, L1 = lagged_cost(K + step * D, Fd, Gd, C, Q, R, dt_s)
            if J1 <= J + 1e-4 * step * slope:
                break
            step *= 0.5
        else:
            break                               # no further decrease: at the minimum
        done = J - J1 <= 1e-15 * J              # round-off level: the minimum
        K, J, grad, P, L = K + step * D, J1, g1, P1, L1
        if done:
            break
    K = np.array([[float(f"{x:.{GAIN_DIGITS}g}") for x in row] for row in K])
    # checked, not assumed: the rounded gain still stabilises the lagged loop
    if not np.isfinite(lagged_cost(K, Fd, Gd, C, Q, R, dt_s)[0]):
        raise ConfigError("lqr.schedule_drive_lag_s", f"the lag-aware gain at (v_r, w_r) = "
                          f"({v_r:g}, {w_r:g}) does not stabilise the loop once rounded")
    return clean_roundoff(K)


def schedule_weights(Q: np.ndarray, v_r: float, v_design: float, scale: str) -> np.ndarray:
    """Q at the schedule point v_r above the fixed design's speed v_design (see LqrSchedule):
    "distance" scales all of it by (v_r / v_design)^2 (the same closed loop per metre of path),
    "lateral" only the lateral and heading weights (alpha_y, alpha_phi: the same lateral loop
    per metre, the along-track loop as designed), "none" keeps it."""
    if v_r <= v_design or scale == "none":
        return Q
    s2 = (v_r / v_design) ** 2
    if scale == "distance":
        return Q * s2
    if scale == "lateral":
        return Q * np.diag([1.0, s2, s2])
    raise ConfigError("lqr.schedule_scale", f"unknown scale {scale!r}")


def design_schedule(cfg: LqrCfg, v_max_m_s: float, w_max_rad_s: float,
                    control_dt_s: float) -> LqrSchedule:
    """The gain table of [lqr] schedule_* (see _design_schedule), designed once per process for
    the same inputs (the lag-aware table takes about a second; a report or a sweep asks for the
    same one many times); each caller gets its own arrays."""
    s = _design_schedule(cfg, float(v_max_m_s), float(w_max_rad_s), float(control_dt_s))
    return dataclasses.replace(s, v_m_s=s.v_m_s.copy(), w_rad_s=s.w_rad_s.copy(), K=s.K.copy())


@functools.lru_cache(maxsize=32)
def _design_schedule(cfg: LqrCfg, v_max_m_s: float, w_max_rad_s: float,
                     control_dt_s: float) -> LqrSchedule:
    """The gain table of [lqr] schedule_* over the [limits] (see LqrSchedule for what is
    scheduled and why): at and below lqr.v_r_m_s the LQR at each point with [lqr]'s Q, R (the
    fixed gain at (v_r_m_s, 0)); above it Q scaled by schedule_scale and, with
    schedule_drive_lag_s > 0, the drive-lag-aware gain of :func:`lag_aware_gain`."""
    if not cfg.schedule_v_min_m_s < v_max_m_s:
        raise ConfigError("lqr.schedule_v_min_m_s", f"must be < limits.v_max_m_s = "
                          f"{v_max_m_s:g}")
    scale = cfg.schedule_scale
    lag = float(cfg.schedule_drive_lag_s)
    if scale != "none" and not cfg.v_r_m_s > 0.0:
        raise ConfigError("lqr.schedule_scale", f"{scale!r} scales Q by (v_r / "
                          f"lqr.v_r_m_s)^2 and needs lqr.v_r_m_s > 0, got {cfg.v_r_m_s:g}")
    v = np.linspace(cfg.schedule_v_min_m_s, v_max_m_s, cfg.schedule_v_points)
    # over v_r only: one column, the (v_r, 0) designs (the core then interpolates linearly)
    w = (np.linspace(-w_max_rad_s, w_max_rad_s, cfg.schedule_w_points) if cfg.schedule_w
         else np.zeros(1))
    Q = np.diag(np.asarray(cfg.q_diag, float))
    R = np.diag(np.asarray(cfg.r_diag, float))
    K = np.zeros((len(v), len(w), 2, 3))
    dt = control_dt_s if cfg.discrete else None
    for i, vr in enumerate(v):
        above = float(vr) > cfg.v_r_m_s
        Qi = schedule_weights(Q, float(vr), cfg.v_r_m_s, scale)
        # from w_r = 0 outwards: where the LQR gain of an endless fast arc does not stabilise
        # the lagged loop, the lag-aware gain of the neighbour towards w_r = 0 is the start
        for j in sorted(range(len(w)), key=lambda j: (abs(w[j]), w[j])):
            wr = float(w[j])
            K[i, j] = _fast_gain(float(vr), wr, Qi, R, cfg.discrete, dt)
            if above and lag > 0.0:
                near = [K[i, k] for k in (j + 1, j - 1) if 0 <= k < len(w)
                        and abs(w[k]) < abs(wr)]
                K[i, j] = lag_aware_gain(float(vr), wr, Qi, R, lag, control_dt_s,
                                         [K[i, j]] + near)
    return LqrSchedule(enabled=bool(cfg.schedule), v_m_s=v, w_rad_s=w, K=K,
                       discrete=bool(cfg.discrete), over_w=bool(cfg.schedule_w),
                       scale=scale, drive_lag_s=lag)


def schedule_json(s: LqrSchedule) -> dict:
    """The gain table as plain JSON data (``python -m codegen --json``: lqr_schedule)."""
    return {"enabled": s.enabled, "over_w": s.over_w, "scale": s.scale,
            "drive_lag_s": s.drive_lag_s, "discrete": s.discrete,
            "v_m_s": [float(x) for x in s.v_m_s], "w_rad_s": [float(x) for x in s.w_rad_s],
            "K": [[[[float(x) for x in row] for row in s.K[i, j]] for j in range(len(s.w_rad_s))]
                  for i in range(len(s.v_m_s))],
            "K_layout": "K[i][j] at (v_m_s[i], w_rad_s[j]), 2x3, u = u_r + K e",
            "convention": CONVENTION}


def schedule_from_config(cfg, control_dt_s: float | None = None) -> LqrSchedule:
    """design_schedule with a whole codegen Config."""
    return design_schedule(cfg.lqr, cfg.limits.v_max_m_s, cfg.limits.w_max_rad_s,
                           cfg.rates.control_dt_s if control_dt_s is None else control_dt_s)
