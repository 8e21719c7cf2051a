"""The discrete algebraic Riccati equation in NumPy alone (issue #14: importing scipy.linalg costs
about half a second of CPU, more than the whole replay of a 100,000-sample log).

    a^T X a - X - (a^T X b) (r + b^T X b)^-1 (b^T X a) + q = 0

the same equation and argument order as ``scipy.linalg.solve_discrete_are(a, b, q, r)``; the
filter DAREs of codegen.kalman and codegen.attitude pass the dual system (A^T, C^T).

Solved with the structure-preserving doubling algorithm (SDA; Chu, Fan, Lin, "A structure-
preserving doubling algorithm for continuous-time algebraic Riccati equations", and for the
discrete case Lin & Xu 2006): with A0 = a, G0 = b r^-1 b^T, H0 = q,

    W_k = I + G_k H_k
    A_k+1 = A_k W_k^-1 A_k
    G_k+1 = G_k + A_k W_k^-1 G_k A_k^T
    H_k+1 = H_k + A_k^T H_k W_k^-1 A_k

H_k converges quadratically to the stabilising solution X whenever one exists with a stable
closed loop (A_k -> 0 like (closed-loop eigenvalue)^(2^k)). The result is accepted only when the
iteration has converged and X is symmetric positive semi-definite, satisfies the equation to a
relative residual of RESIDUAL_TOL and gives a stable closed loop; otherwise (and for any shape
the small filters here never have) the solve is handed to scipy.linalg.solve_discrete_are, so a
hard case and its error message are scipy's exactly as before. tests/test_dare.py checks the
solutions against scipy on the designs of the config and on random stabilisable systems.
"""
from __future__ import annotations

import numpy as np

MAX_DOUBLINGS = 60
STEP_TOL = 1e-15          # relative change of H between doublings
RESIDUAL_TOL = 1e-10      # |DARE residual| / (|q| + |X|), max norms


def _residual(a, b, q, r, x) -> float:
    axb = a.T @ x @ b
    res = a.T @ x @ a - x - axb @ np.linalg.solve(r + b.T @ x @ b, axb.T) + q
    scale = np.abs(q).max() + np.abs(x).max()
    return float(np.abs(res).max() / scale) if scale > 0 else float(np.abs(res).max())


def sda(a, b, q, r) -> np.ndarray | None:
    """The SDA solution, or None when it does not converge or fails any of the checks above."""
    with np.errstate(all="ignore"):         # a diverging iteration is a None, not a warning
        return _sda(a, b, q, r)


def _sda(a, b, q, r) -> np.ndarray | None:
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    q = np.asarray(q, float)
    r = np.asarray(r, float)
    n = a.shape[0]
    if a.shape != (n, n) or b.ndim != 2 or b.shape[0] != n or q.shape != (n, n) or \
            r.shape != (b.shape[1], b.shape[1]):
        return None
    eye = np.eye(n)
    try:
        A = a.copy()
        G = b @ np.linalg.solve(r, b.T)
        H = q.copy()
        for _ in range(MAX_DOUBLINGS):
            W = eye + G @ H
            WA = np.linalg.solve(W, A)                  # W^-1 A
            WG = np.linalg.solve(W, G)                  # W^-1 G
            H_new = H + A.T @ H @ WA
            G = G + A @ WG @ A.T
            A = A @ WA
            if not np.all(np.isfinite(H_new)):
                return None
            step = np.abs(H_new - H).max()
            H = H_new
            if step <= STEP_TOL * max(np.abs(H).max(), 1e-300):
                break
        else:
            return None
    except np.linalg.LinAlgError:
        return None
    x = 0.5 * (H + H.T)
    if np.linalg.eigvalsh(x).min() < -1e-9 * max(np.abs(x).max(), 1e-300):
        return None
    if _residual(a, b, q, r, x) > RESIDUAL_TOL:
        return None
    gain = np.linalg.solve(r + b.T @ x @ b, b.T @ x @ a)
    if np.abs(np.linalg.eigvals(a - b @ gain)).max() >= 1.0:
        return None
    return x


def solve_discrete_are(a, b, q, r) -> np.ndarray:
    """scipy.linalg.solve_discrete_are(a, b, q, r), by SDA in NumPy when it converges and
    checks out (the designs of this project always do), else by scipy itself."""
    x = sda(a, b, q, r)
    if x is not None:
        return x
    import scipy.linalg

    return scipy.linalg.solve_discrete_are(a, b, q, r)
