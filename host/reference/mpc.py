"""The core's MPC (firmware/core/src/mpc.c) in float64: the same stage model, terminal cost,
Riccati pass and ADMM iterations (so the C core can be checked step by step), and the same
quadratic programme in condensed form (:func:`qp`) for an independent solver
(tests/test_mpc.py: scipy.optimize)."""
from __future__ import annotations

import numpy as np

from codegen.mpc import NU, NX


class MpcState:
    def __init__(self, n: int):
        self.v_a = self.w_a = 0.0
        self.z = np.zeros((n, NU))
        self.y = np.zeros((n, NU))
        self.s = np.zeros((n, 2))
        self.w = np.zeros((n, 2))
        self.iterations = 0
        self.converged = False

    def reset(self):
        self.z[:] = self.y[:] = self.s[:] = self.w[:] = 0.0
        self.iterations, self.converged = 0, False

    def advance_lag(self, d, v_c, w_c):
        self.v_a = d.lag_a * self.v_a + (1.0 - d.lag_a) * v_c
        self.w_a = d.lag_a * self.w_a + (1.0 - d.lag_a) * w_c


def terminal_cost(d, v: float) -> np.ndarray:
    nv = len(d.term_v_m_s)
    f = (v - d.term_v_m_s[0]) * d.inv_dv
    f = 0.0 if not f > 0.0 else min(f, nv - 1.0)
    i = min(int(f), nv - 2)
    f -= i
    return d.term_P[i] + f * (d.term_P[i + 1] - d.term_P[i])


TAIL_MIN_GAP_M_S = 0.01      # mpc.h MPC_TAIL_MIN_GAP_M_S
TAIL_BISECTIONS = 20         # mpc.h MPC_TAIL_BISECTIONS
TAIL_AT_LIMIT_M_S = 1e-3     # mpc.h MPC_TAIL_AT_LIMIT_M_S


def tail_meet(v_n, w_n, v_max, e):
    """mpc.c tail_meet: (t*, a(t*), dh/dt, dh/de_phi) where the reference, going on along the
    arc of (v_n, w_n) from the error e, first is v_max t* away."""
    sp, cp = np.sin(e[2]), np.cos(e[2])
    hi = np.hypot(e[0], e[1]) / max(v_max - v_n, TAIL_MIN_GAP_M_S)
    lo = 0.0
    for i in range(TAIL_BISECTIONS + 1):
        t = 0.5 * (lo + hi) if i < TAIL_BISECTIONS else hi
        sw, cw = np.sin(w_n * t), np.cos(w_n * t)
        if abs(w_n * t) > 1e-4:
            ax, ay = v_n * sw / w_n, v_n * (1.0 - cw) / w_n
        else:
            ax, ay = v_n * t, 0.5 * v_n * w_n * t * t
        pa = np.array([e[0] + cp * ax - sp * ay, e[1] + sp * ax + cp * ay])
        if pa @ pa > v_max * v_max * t * t:
            lo = t
        else:
            hi = t
    dh_t = 2.0 * (pa[0] * v_n * (cp * cw - sp * sw) + pa[1] * v_n * (sp * cw + cp * sw)) \
        - 2.0 * v_max * v_max * t
    dh_phi = 2.0 * (pa[0] * (-sp * ax - cp * ay) + pa[1] * (cp * ax - sp * ay))
    return t, pa, dh_t, dh_phi


def at_speed_limit(z_v, lo_v, hi_v) -> bool:
    """mpc.c mpc_solve: the warm start's last speed command at a limit of the box (within
    MPC_TAIL_AT_LIMIT_M_S)."""
    return bool(z_v >= hi_v - TAIL_AT_LIMIT_M_S or z_v <= lo_v + TAIL_AT_LIMIT_M_S)


def terminal_tail(d, v_n, w_n, v_max, e_b, P):
    """mpc.c terminal_tail: (P_N, g) with the cost beyond the horizon at the speed limit, from
    the predicted terminal error e_b (P: the DARE's P_N; g: the linear term on e)."""
    P = P.copy()
    g = np.zeros(3)
    q, rho2 = d.q_diag[0], e_b[0] ** 2 + e_b[1] ** 2
    if not (v_max > 0.0 and rho2 > 0.0 and q > 0.0):
        return P, g
    t, pa, dh_t, dh_phi = tail_meet(v_n, w_n, v_max, e_b)
    m = t / d.dt_s
    pt = q * (m / 3.0 - 0.5 + 1.0 / (6.0 * m)) if m >= 1.0 else 0.0
    if not (pt > P[0, 0] or pt > P[1, 1]) or not dh_t < 0.0:
        return P, g
    c = -0.5 * q * rho2 * (1.0 / 3.0 - 1.0 / (6.0 * m * m)) / (dh_t * d.dt_s)
    p00, p11 = max(pt, P[0, 0]), max(pt, P[1, 1])
    g[:] = [c * 2.0 * pa[0] + (pt - p00) * e_b[0], c * 2.0 * pa[1] + (pt - p11) * e_b[1],
            c * dh_phi]
    P[0, 0], P[1, 1] = p00, p11
    P[0, 1] = P[1, 0] = 0.0
    return P, g


def stage_lin(v, w, v1, w1, dt_s, a, beta, eb, db):
    """(A, B, c) of one stage linearised at the predicted error eb and mean lag state db
    (firmware/core/src/mpc.c stage_model): the Jacobians of (2.12) there, F = I + M + M^2 / 2,
    G = T (I + M / 2) B_e, M = A_e T, the affine term T (I + M / 2) r with r the model's value
    at the point less its linear part. eb = db = 0: codegen.mpc.stage_model, c's error rows 0."""
    T = dt_s
    s, co = np.sin(eb[2]), np.cos(eb[2])
    wa = w + db[1]
    Ae = np.array([[0.0, wa, -v * s], [-wa, 0.0, v * co], [0.0, 0.0, 0.0]])
    Be = np.array([[-1.0, eb[1]], [0.0, -eb[0]], [0.0, -1.0]])
    f = np.array([wa * eb[1] - (v + db[0]) + v * co, -wa * eb[0] + v * s, -db[1]])
    r = f - Ae @ eb - Be @ db
    Gm = T * (np.eye(3) + Ae * (T / 2.0))
    G = Gm @ Be
    A = np.zeros((NX, NX))
    B = np.zeros((NX, NU))
    A[:3, :3] = np.eye(3) + Ae * T + (Ae @ Ae) * (T * T / 2.0)
    A[:3, 3:], A[3:, 3:] = beta * G, a * np.eye(2)
    B[:3], B[3:] = (1.0 - beta) * G, (1.0 - a) * np.eye(2)
    return A, B, np.r_[Gm @ r, v - v1, w - w1]


def problem(d, e, v_ref, w_ref, v_a, w_a, v_max, w_max, wheel_base, n_run=None, z=None):
    """The stages' (A, B, c, Q), the bounds on u and on M u, x0, P_N and its linear term gN
    (terminal_tail, at the prediction's terminal state, when the warm start ends at the speed
    limit), R and M; stages from n_run on (None: none) hold a zero command. z: the warm start's
    commands (n x 2; None: zero), along whose prediction from x0 the stages are linearised
    (mpc.c build_stages)."""
    n = d.n
    n_run = n if n_run is None else n_run
    half = 0.5 * wheel_base
    z = np.zeros((n, NU)) if z is None else np.asarray(z, float)
    x0 = np.array([e[0], e[1], e[2], v_a - v_ref[0], w_a - w_ref[0]], float)
    x = x0.copy()                                       # the prediction, stage by stage
    A, B, c, lo, hi, slo, shi, Q = [], [], [], [], [], [], [], []
    for k in range(n):
        # the stage's weight on e_phi at its predicted heading error (mpc.c stage_model)
        Q.append(np.diag([d.q_diag[0], d.q_diag[1], d.q_diag[2] * (1.0 - np.cos(x[2])), 0.0,
                          0.0]))
        db = d.lag_beta * x[3:] + (1.0 - d.lag_beta) * z[k]
        Ak, Bk, ck = stage_lin(v_ref[k], w_ref[k], v_ref[k + 1], w_ref[k + 1], d.dt_s,
                               d.lag_a, d.lag_beta, x[:3], db)
        A.append(Ak)
        B.append(Bk)
        c.append(ck)
        x = Ak @ x + Bk @ z[k] + ck
        vm, wm, rim = (v_max, w_max, d.wheel_max_m_s) if k < n_run else (0.0, 0.0, 0.0)
        lo.append([-vm - v_ref[k], -wm - w_ref[k]])
        hi.append([vm - v_ref[k], wm - w_ref[k]])
        rr, rl = v_ref[k] + half * w_ref[k], v_ref[k] - half * w_ref[k]
        slo.append([-rim - rr, -rim - rl])
        shi.append([rim - rr, rim - rl])
    M = np.array([[1.0, half], [1.0, -half]])
    PN, g = terminal_cost(d, v_ref[n]), np.zeros(3)
    if n_run >= n and at_speed_limit(z[n - 1, 0], lo[n - 1][0], hi[n - 1][0]):
        PN, g = terminal_tail(d, v_ref[n], w_ref[n], v_max, x, PN)
    return dict(A=A, B=B, c=c, lo=np.array(lo), hi=np.array(hi), slo=np.array(slo),
                shi=np.array(shi), x0=x0, PN=PN, gN=np.r_[g, 0.0, 0.0], Q=Q,
                R=np.diag(d.r_diag), M=M, n=n)


def solve(d, st: MpcState, e, v_ref, w_ref, v_max, w_max, wheel_base, max_iter=None, tol=None,
          n_run=None):
    """mpc_solve in float64; returns (v_c, w_c) and leaves the iterate in st."""
    for arr in (st.z, st.y, st.s, st.w):
        arr[:-1] = arr[1:].copy()
    pb = problem(d, e, v_ref, w_ref, st.v_a, st.w_a, v_max, w_max, wheel_base, n_run,
                 z=st.z)
    n, rho, M = pb["n"], d.rho, pb["M"]
    iters = d.max_iter if max_iter is None else max_iter
    tol = d.tol if tol is None else tol
    Rt = pb["R"] + rho * (np.eye(NU) + M.T @ M)
    P = pb["PN"]
    K, Qi, h = [None] * n, [None] * n, [None] * n
    for k in reversed(range(n)):
        A, B = pb["A"][k], pb["B"][k]
        h[k] = P @ pb["c"][k]
        Quu = Rt + B.T @ P @ B
        Qi[k] = np.linalg.inv(Quu)
        K[k] = Qi[k] @ (B.T @ P @ A)
        P = pb["Q"][k] + A.T @ P @ A - (B.T @ P @ A).T @ K[k]
        P = 0.5 * (P + P.T)
    st.converged = False
    u = np.zeros((n, NU))
    it = 0
    while it < iters:
        it += 1
        p = pb["gN"].copy()
        dd = [None] * n
        for k in reversed(range(n)):
            t = h[k] + p
            qu = rho * (st.y[k] - st.z[k]) + rho * (M.T @ (st.w[k] - st.s[k])) + pb["B"][k].T @ t
            dd[k] = Qi[k] @ qu
            p = pb["A"][k].T @ t - K[k].T @ qu
        x = pb["x0"].copy()
        for k in range(n):
            u[k] = -K[k] @ x - dd[k]
            x = pb["A"][k] @ x + pb["B"][k] @ u[k] + pb["c"][k]
        z = np.clip(u + st.y, pb["lo"], pb["hi"])
        mu = u @ M.T
        s = np.clip(mu + st.w, pb["slo"], pb["shi"])
        dual = rho * max(np.abs(z - st.z).max(), np.abs(s - st.s).max())
        st.y += u - z
        st.w += mu - s
        st.z, st.s = z, s
        prim = max(np.abs(u - z).max(), np.abs(mu - s).max())
        if max(prim, dual) < tol:
            st.converged = True
            break
    st.iterations = it
    return v_ref[0] + st.z[0, 0], w_ref[0] + st.z[0, 1]


def qp(pb):
    """The MPC's problem in the inputs U = [u_0, ..., u_{n-1}] alone (x eliminated):
    minimise 1/2 U' H U + f' U (with the terminal cost's linear term gN' x_N) subject to
    lo <= U <= hi and slo <= (I x M) U <= shi.
    Returns (H, f, lo, hi, Mbig, slo, shi)."""
    n = pb["n"]
    nx = NX
    # x_k = Phi_k x0 + sum_j Gam_kj u_j + g_k
    Phi = [np.eye(nx)]
    Gam = [np.zeros((nx, NU * n))]
    g = [np.zeros(nx)]
    for k in range(n):
        A, B, c = pb["A"][k], pb["B"][k], pb["c"][k]
        Phi.append(A @ Phi[-1])
        G = A @ Gam[-1]
        G[:, NU * k:NU * (k + 1)] += B
        Gam.append(G)
        g.append(A @ g[-1] + c)
    H = np.zeros((NU * n, NU * n))
    f = np.zeros(NU * n)
    x0 = pb["x0"]
    for k in range(1, n + 1):
        W = pb["PN"] if k == n else pb["Q"][k]
        off = Phi[k] @ x0 + g[k]
        H += 2 * Gam[k].T @ W @ Gam[k] * 0.5
        f += Gam[k].T @ W @ off
        if k == n:
            f += Gam[k].T @ pb["gN"]
    H += np.kron(np.eye(n), pb["R"])
    Mbig = np.kron(np.eye(n), pb["M"])
    return (0.5 * (H + H.T), f, pb["lo"].ravel(), pb["hi"].ravel(), Mbig, pb["slo"].ravel(),
            pb["shi"].ravel())


def mpc_control(prm, st: MpcState, traj, t: float, pose_ref, pose) -> dict:
    """control.c's control_mpc in float64: the stage references at the stage middles, the
    stages before the trajectory's end, the error (2.12), solve, saturation, wheel speeds."""
    from .motion import tracking_error

    d = prm.mpc
    vr, wr, n_run = [], [], 0
    # the stage times in float32 as the core forms them (t + (k + 1/2) T, t + k T < total): a
    # stage at the trajectory's end falls on the same side of it
    f32 = np.float32
    t32, dt32, total32 = f32(t), f32(d.dt_s), f32(traj.total)
    for k in range(d.n + 1):
        v, w = traj.velocity(float(f32(t32 + f32(f32(k + 0.5) * dt32))))
        vr.append(v)
        wr.append(w)
        if k < d.n and f32(t32 + f32(f32(k) * dt32)) < total32:
            n_run = k + 1
    e = tracking_error(pose_ref, pose)
    v, w = solve(d, st, e, vr, wr, prm.v_max_m_s, prm.w_max_rad_s, prm.wheel_base_m,
                 n_run=n_run)
    vs = float(np.clip(v, -prm.v_max_m_s, prm.v_max_m_s))
    ws = float(np.clip(w, -prm.w_max_rad_s, prm.w_max_rad_s))
    sat = (1 if vs != v else 0) | (2 if ws != w else 0)
    half = 0.5 * ws * prm.wheel_base_m
    wheels = np.array([(vs + half), (vs - half)]) / prm.wheel_radius_m
    return dict(e=e, v_ff=vr[0], w_ff=wr[0], v=vs, w=ws, wheel_rad_s=wheels, saturated=sat)
