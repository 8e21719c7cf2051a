"""Design functions against independent references: scipy's Riccati solvers, python-control,
filterpy, numpy simulations of the loops, and the thesis's numbers."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import control
from codegen import kalman, klancar, lqr
from codegen.config import AccelKfCfg, TiltKfCfg, YawKfCfg, load_config
from codegen.design import build_design
from codegen.errors import ConfigError

# ------------------------------------------------------------------------------------- LQR


def test_lqr_thesis_defaults():
    d = lqr.design_lqr(0.1, 0.0, [1.0, 50.0, 0.0], [1.0, 1.0])
    np.testing.assert_allclose(d.K, [[1.0, 0.0, 0.0], [0.0, 7.0711, 1.1892]], atol=5e-5)
    assert d.K[0, 1] == 0.0 and d.K[1, 0] == 0.0        # structural zeros kept exact
    assert np.all(d.E.real < 0.0)
    # (3.8) holds for the returned S.
    res = d.A.T @ d.S + d.S @ d.A - d.S @ d.B @ np.linalg.inv(d.R) @ d.B.T @ d.S + d.Q
    assert np.max(np.abs(res)) < 1e-9


def _care_gain(A, B, Q, R):
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P), P


@settings(max_examples=40, deadline=None)
@given(v=st.floats(0.02, 0.4), sign=st.sampled_from([-1.0, 1.0]), w=st.floats(-0.8, 0.8),
       q=st.lists(st.floats(0.1, 100.0), min_size=3, max_size=3),
       r=st.lists(st.floats(0.1, 10.0), min_size=2, max_size=2))
def test_lqr_matches_scipy_care(v, sign, w, q, r):
    d = lqr.design_lqr(sign * v, w, q, r)
    K_ref, P_ref = _care_gain(d.A, d.B, np.diag(q), np.diag(r))
    np.testing.assert_allclose(d.K, K_ref, rtol=1e-6, atol=1e-9 * np.max(np.abs(K_ref)))
    np.testing.assert_allclose(d.S, P_ref, rtol=1e-6, atol=1e-9 * np.max(np.abs(P_ref)))
    np.testing.assert_allclose(np.sort_complex(d.E),
                               np.sort_complex(np.linalg.eigvals(d.A - d.B @ K_ref)),
                               rtol=1e-6, atol=1e-9)
    assert np.all(d.E.real < 0.0)


def test_lqr_discrete_matches_scipy_dare():
    dt = 0.1
    d = lqr.design_lqr(0.1, 0.05, [1.0, 50.0, 0.0], [1.0, 1.0], discrete=True, dt_s=dt)
    A, B = lqr.error_model(0.1, 0.05)
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.eye(3), np.zeros((3, 2))), dt, "zoh")
    np.testing.assert_allclose(d.A, Ad, atol=1e-12)
    np.testing.assert_allclose(d.B, Bd, atol=1e-12)
    Q, R = np.diag([1.0, 50.0, 0.0]), np.eye(2)
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(d.K, K, rtol=1e-6, atol=1e-10)
    assert np.all(np.abs(d.E) < 1.0)
    assert d.discrete and d.dt_s == dt


def test_lqr_discrete_needs_dt():
    with pytest.raises(ConfigError, match="rates.control_dt_s"):
        lqr.design_lqr(0.1, 0.0, [1, 1, 1], [1, 1], discrete=True, dt_s=None)


def _track_nonlinear(K, v_r, w_r, e0, t_end=60.0, dt=0.005):
    """Integrate the exact error dynamics (2.16) under u = u_r + K e with u_r = (v_r cos e_phi,
    w_r) (2.18): the convention the firmware implements."""
    e = np.array(e0, dtype=float)
    for _ in range(int(t_end / dt)):
        v = v_r * np.cos(e[2]) + K[0] @ e
        w = w_r + K[1] @ e
        de = np.array([w * e[1] - v + v_r * np.cos(e[2]),
                       -w * e[0] + v_r * np.sin(e[2]),
                       w_r - w])
        e = e + dt * de
        if np.linalg.norm(e) > 10.0:       # diverged: stop before overflowing
            break
    return e


@pytest.mark.parametrize("v_r,w_r", [(0.1, 0.0), (0.1, 0.05), (-0.1, 0.0)])
def test_lqr_sign_convention_tracks_nonlinear_model(v_r, w_r):
    d = lqr.design_lqr(v_r, w_r, [1.0, 50.0, 0.1], [1.0, 1.0])
    e_end = _track_nonlinear(d.K, v_r, w_r, [0.2, -0.15, 0.3])
    assert np.linalg.norm(e_end) < 1e-3, e_end
    # The opposite sign (u = u_r - K e) must diverge or at least not converge: the test can fail.
    e_bad = _track_nonlinear(-d.K, v_r, w_r, [0.2, -0.15, 0.3], t_end=20.0)
    assert not np.linalg.norm(e_bad) < 1e-2


def test_lqr_uncontrollable_operating_point():
    with pytest.raises(ConfigError) as ei:
        lqr.design_lqr(0.0, 0.0, [1.0, 50.0, 0.0], [1.0, 1.0])
    assert ei.value.key == "lqr.v_r_m_s" and "not controllable" in ei.value.problem


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
def test_lqr_refuses_unstable_or_missing_solution(q):
    with pytest.raises(ConfigError) as ei:
        lqr.design_lqr(0.1, 0.0, q, [1.0, 1.0])
    assert ei.value.key == "lqr.q_diag"


def test_is_stable():
    assert lqr.is_stable(np.array([-1.0, -0.5 + 2j]), discrete=False)
    assert not lqr.is_stable(np.array([-1.0, 0.0]), discrete=False)
    assert lqr.is_stable(np.array([0.9, 0.5j]), discrete=True)
    assert not lqr.is_stable(np.array([1.0]), discrete=True)


# ---------------------------------------------------------------------------------- Kalman

YAW_T1 = YawKfCfg(q=0.01, r=0.025, mode="steady", p0_diag=(0.1, 0.01))


def test_yaw_gain_thesis_numbers():
    d = kalman.design_yaw(YAW_T1, 0.02)
    sol = d.solution
    # The thesis's Appendix A gain is the predictor form, to its 3 significant figures.
    np.testing.assert_allclose(sol.K_predictor[:, 0], [0.0604, -0.0868], rtol=5e-3)
    assert float("%.3g" % sol.K_predictor[0, 0]) == 0.0604
    assert float("%.3g" % sol.K_predictor[1, 0]) == -0.0868
    # The update form the firmware applies.
    np.testing.assert_allclose(sol.K[:, 0], [0.05869, -0.08678], atol=1e-5)
    assert d.steady and d.observability_rank == 2


def test_yaw_predictor_gain_is_control_dlqe():
    m = kalman.yaw_model(0.01, 0.025, 0.02)
    L, P, _ = control.dlqe(m.A, np.eye(2), m.C, m.Q, m.R)
    sol = kalman.steady_state(m)
    np.testing.assert_allclose(sol.K_predictor, L, rtol=1e-8)
    np.testing.assert_allclose(sol.K_predictor, m.A @ sol.K, rtol=1e-12)
    # dlqe's P is the a-priori DARE solution, like ours.
    np.testing.assert_allclose(sol.P, P, rtol=1e-8)
    assert np.all(np.abs(sol.E) < 1.0)


@pytest.mark.parametrize("dt", [0.01, 0.02, 0.05])
def test_recursive_kf_converges_to_steady_gain(dt):
    m = kalman.yaw_model(0.01, 0.025, dt)
    sol = kalman.steady_state(m)
    P = np.diag([0.1, 0.01])
    for _ in range(5000):
        P = m.A @ P @ m.A.T + m.Q                                 # predict (5.14)
        K = P @ m.C.T @ np.linalg.inv(m.C @ P @ m.C.T + m.R)      # (5.12)
        P = (np.eye(2) - K @ m.C) @ P                             # (5.13)
    np.testing.assert_allclose(K, sol.K, rtol=1e-7)
    np.testing.assert_allclose(P, sol.P_post, rtol=1e-6, atol=1e-12)


def test_filterpy_kalman_filter_reaches_the_same_gain():
    from filterpy.kalman import KalmanFilter

    m = kalman.tilt_model(0.01, (0.01, 0.02), 0.02)
    kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
    kf.F, kf.B, kf.H, kf.Q, kf.R = m.A, m.B, m.C, m.Q, m.R
    kf.P = np.diag([0.1, 0.01, 0.1, 0.01])
    rng = np.random.default_rng(0)
    for _ in range(4000):
        kf.predict(u=np.zeros(2))
        kf.update(rng.normal(size=2) * 0.1)
    sol = kalman.steady_state(m)
    np.testing.assert_allclose(kf.K, sol.K, rtol=1e-6, atol=1e-12)


def test_models_follow_the_thesis_equations():
    ts = 0.013
    y = kalman.yaw_model(0.3, 0.07, ts)
    np.testing.assert_array_equal(y.A, [[1.0, -ts], [0.0, 1.0]])
    np.testing.assert_array_equal(y.B, [[ts], [0.0]])
    np.testing.assert_allclose(y.Q, 0.3 * np.diag([ts**2 / 2, ts]))         # (5.20)
    t = kalman.tilt_model(0.3, (0.1, 0.2), ts)
    np.testing.assert_allclose(t.Q, 0.3 * np.diag([ts**2 / 2, ts, ts**2 / 2, ts]))  # (5.22)
    np.testing.assert_array_equal(t.R, np.diag([0.1, 0.2]))
    np.testing.assert_array_equal(t.C, [[1, 0, 0, 0], [0, 0, 1, 0]])
    a = kalman.accel_model(0.3, 0.01, ts)
    np.testing.assert_allclose(a.A, [[1, ts, ts**2 / 2], [0, 1, ts], [0, 0, 1]])
    np.testing.assert_allclose(a.Q, 0.3 * np.array([[ts**5 / 20, ts**4 / 8, ts**3 / 6],
                                                    [ts**4 / 8, ts**3 / 3, ts**2 / 2],
                                                    [ts**3 / 6, ts**2 / 2, ts]]))   # (5.24)
    assert a.p == 0 and a.B.shape == (3, 0)
    # (5.24) is the covariance of a white-jerk process: positive semi-definite.
    assert np.linalg.eigvalsh(a.Q)[0] > -1e-18


def test_tilt_gain_is_two_decoupled_yaw_like_filters():
    d = kalman.design_tilt(TiltKfCfg(0.01, (0.01, 0.03), "steady", (0.1,) * 4, 0.5, 1.0), 0.02)
    k1 = kalman.steady_state(kalman.yaw_model(0.01, 0.01, 0.02)).K[:, 0]
    k2 = kalman.steady_state(kalman.yaw_model(0.01, 0.03, 0.02)).K[:, 0]
    np.testing.assert_allclose(d.K[[0, 1], 0], k1, rtol=1e-8)
    np.testing.assert_allclose(d.K[[2, 3], 1], k2, rtol=1e-8)
    assert np.all(d.K[[2, 3], 0] == 0.0) and np.all(d.K[[0, 1], 1] == 0.0)


def test_accel_model_has_no_steady_state():
    m = kalman.accel_model(0.01, 0.01, 0.02)
    assert kalman.observability_rank(m) == 1
    with pytest.raises(ValueError, match="rank 1"):
        kalman.steady_state(m)
    d = kalman.design_accel(AccelKfCfg(0.01, 0.01, 0.5, 5, (0.0, 0.0, 0.01)), 0.02)
    assert not d.steady and d.solution is None
    np.testing.assert_array_equal(d.K, np.zeros((3, 1)))


def test_recursive_mode_without_steady_state_is_allowed():
    d = kalman.design_yaw(YawKfCfg(0.0, 0.025, "recursive", (0.1, 0.01)), 0.02)
    assert d.solution is None and not d.steady
    with pytest.raises(ConfigError) as ei:
        kalman.design_yaw(YawKfCfg(0.0, 0.025, "steady", (0.1, 0.01)), 0.02)
    assert ei.value.key == "yaw_kf.q"


@pytest.mark.parametrize("dt", [0.0, -0.02, float("nan")])
def test_models_refuse_bad_dt(dt):
    with pytest.raises(ConfigError, match="rates.imu_dt_s"):
        kalman.yaw_model(0.01, 0.025, dt)


# --------------------------------------------------------------------------------- Klancar


@settings(max_examples=60, deadline=None)
@given(zeta=st.floats(0.2, 2.0), g=st.floats(1.0, 100.0), v=st.floats(-0.4, 0.4),
       w=st.floats(-0.8, 0.8))
def test_klancar_places_the_poles(zeta, g, v, w):
    if abs(v) < 1e-3:
        v = 0.05
    p = klancar.KlancarParams(zeta, g)
    k = klancar.scheduled_gains(p, v, w)
    A, B = lqr.error_model(v, w)
    poles = np.linalg.eigvals(A - B @ k.matrix())
    w_n = np.sqrt(w * w + g * v * v)
    # Independent: -2 zeta w_n and the roots of s^2 + 2 zeta w_n s + w_n^2 (3.17)-(3.19).
    want = np.concatenate(([-2 * zeta * w_n], np.roots([1.0, 2 * zeta * w_n, w_n**2])))
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(want),
                               atol=1e-6 * max(1.0, w_n))
    np.testing.assert_allclose(np.sort_complex(klancar.design_poles(p, w_n)),
                               np.sort_complex(want), atol=1e-12)
    assert np.all(poles.real < 0.0)
    assert np.sign(k.k_y) == np.sign(v)


def test_klancar_table1_numbers():
    k = klancar.scheduled_gains(klancar.KlancarParams(0.6, 40.0), 0.1, 0.0)
    assert k.w_n == pytest.approx(np.sqrt(0.4))
    assert k.k_x == pytest.approx(2 * 0.6 * np.sqrt(0.4)) == k.k_phi
    assert k.k_y == pytest.approx(4.0)


def test_klancar_standing_reference_gives_zero_gains():
    k = klancar.scheduled_gains(klancar.KlancarParams(0.6, 40.0), 0.0, 0.0)
    assert (k.w_n, k.k_x, k.k_y, k.k_phi) == (0.0, 0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------- whole design


def test_build_design_from_shipped_config():
    d = build_design(load_config())
    np.testing.assert_allclose(d.lqr.K, [[1.0, 0.0, 0.0], [0.0, 7.0711, 1.1892]], atol=5e-5)
    np.testing.assert_allclose(d.yaw_kf.K[:, 0], [0.05869, -0.08678], atol=1e-5)
    assert d.accel_kf.solution is None
    n_traj = len(load_config().tables["trajectories"])
    assert n_traj >= 6          # the thesis's three, issue 11's two, 6.2's l-curves-exp
    assert [t.index for t in d.trajectories] == list(range(n_traj))
