"""The constrained MPC (controller "mpc", issue 24): firmware/core/src/mpc.c against
independent references.

- the stage model (codegen/mpc.py, rebuilt by the core per stage) against the exact
  zero-order-hold discretisation of the continuous lagged error model (scipy.linalg.expm);
- the terminal cost against SciPy's DARE, and its part beyond the horizon at the speed limit
  (the meeting time with the reference's arc by SciPy's brentq, the gradient by differences);
- one control step's command against the same quadratic programme solved by SciPy
  (trust-constr on the condensed QP, host/reference/mpc.py qp), within the ADMM tolerance;
- the C solver against its float64 transcription (host/reference/mpc.py) iterate for iterate;
- the constraints: every command inside the speed / turn-rate box and the rim-speed limit, a
  zero command for the stages after the trajectory's end;
- the closed loop: undisturbed and pushed fast trajectories no worse than LQR.
"""
import dataclasses

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import Bounds, LinearConstraint, minimize

from codegen import mpc as codegen_mpc
from codegen.config import load_config
from host.core import params
from host.core import ffi, lib
from host.core.app import fill_app_params
from host.reference import mpc as reference_mpc

PS = params.load(controller="mpc")
D = PS.mpc


def _c_params():
    prm = ffi.new("app_params_t *")
    fill_app_params(prm, PS)
    return prm, ffi.addressof(prm.ctrl.mpc)


def _c_solve(cm, e, vr, wr, n_run, v_a=0.0, w_a=0.0, st=None):
    st = st if st is not None else ffi.new("mpc_state_t *")
    st.v_a_m_s, st.w_a_rad_s = v_a, w_a
    vc, wc = ffi.new("float *"), ffi.new("float *")
    lib.mpc_solve(cm, st, ffi.new("float[3]", [float(x) for x in e]),
                  ffi.new("float[]", [float(x) for x in vr]),
                  ffi.new("float[]", [float(x) for x in wr]), n_run, PS.v_max_m_s,
                  PS.w_max_rad_s, PS.wheel_base_m, vc, wc)
    return vc[0], wc[0], st


def _cases(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        e = rng.normal(0, [0.1, 0.1, 0.3])
        k = int(rng.integers(1, D.n))
        v0, v1 = rng.uniform(0.05, 0.35, 2)
        w0, w1 = rng.uniform(-0.7, 0.7, 2)
        vr = np.r_[np.full(k, v0), np.full(D.n + 1 - k, v1)]
        wr = np.r_[np.full(k, w0), np.full(D.n + 1 - k, w1)]
        yield e, vr, wr, float(rng.uniform(0, 0.4)), float(rng.uniform(-0.8, 0.8))


@pytest.mark.parametrize("v,w", [(0.1, 0.0), (0.35, 0.68), (0.3, -0.3), (0.0, 0.0)])
def test_stage_model_is_the_held_commands_exact_discretisation(v, w):
    """Continuous model: e' = A_e e + B_e (d), d' = (u - d) / tau, u held over T."""
    cfg = load_config()
    tau, T = cfg.control.speed_lag_s, cfg.rates.control_dt_s
    Ac = np.zeros((5, 5))
    Ac[:3, :3] = [[0, w, 0], [-w, 0, v], [0, 0, 0]]
    Ac[:3, 3:] = [[-1, 0], [0, 0], [0, -1]]
    Ac[3:, 3:] = -np.eye(2) / tau
    Bc = np.zeros((5, 2))
    Bc[3:] = np.eye(2) / tau
    big = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((2, 7))]]) * T)
    A, B = codegen_mpc.stage_model(v, w, T, D.lag_a, D.lag_beta)
    # the lag rows exactly; the error rows to second order in w T, v T (<= 0.07 here): the
    # lag state enters them at its mean over the stage (2.2e-4 at v = 0.35, w = 0.68)
    np.testing.assert_allclose(A[3:], big[3:5, :5], atol=1e-12)
    np.testing.assert_allclose(B[3:], big[3:5, 5:], atol=1e-12)
    np.testing.assert_allclose(A[:3], big[:3, :5], atol=5e-3 * T)
    np.testing.assert_allclose(B[:3], big[:3, 5:], atol=5e-3 * T)


def test_terminal_cost_is_the_dare_of_the_stage_model():
    Q, R = codegen_mpc.weights(load_config().mpc)
    for v, P_ in zip(D.term_v_m_s, D.term_P):
        A, B = codegen_mpc.stage_model(float(v), 0.0, D.dt_s, D.lag_a, D.lag_beta)
        ref = scipy.linalg.solve_discrete_are(A, B, Q + 1e-9 * np.eye(5), R)
        np.testing.assert_allclose(P_, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())


def _meet_time(v, w, v_max, e):
    """The first t with |e + R(e_phi) arc(t)| = v_max t, by a scan and brentq (independent of
    the core's bisection)."""
    from scipy.optimize import brentq

    def h(t):
        ax = v * t if w == 0.0 else v * np.sin(w * t) / w
        ay = 0.0 if w == 0.0 else v * (1.0 - np.cos(w * t)) / w
        c, s = np.cos(e[2]), np.sin(e[2])
        return np.hypot(e[0] + c * ax - s * ay, e[1] + s * ax + c * ay) - v_max * t
    ts = np.linspace(0.0, 200.0, 200001)
    k = int(np.flatnonzero(h(ts) <= 0.0)[0])              # h takes the whole grid at once
    return brentq(h, ts[k - 1], ts[k], xtol=1e-12)


TAIL_CASES = [((0.8, -0.3, 0.35), 0.35, -0.34), ((0.5, 0.1, -0.2), 0.3, 0.3),
              ((-0.4, 0.2, 0.1), 0.35, 0.0), ((0.3, 0.25, 0.5), 0.2, -0.6)]


@pytest.mark.parametrize("e,v,w", TAIL_CASES)
def test_terminal_tail_is_the_cost_of_meeting_the_reference_at_the_speed_limit(e, v, w):
    """V(e) = q rho^2 G(t*(e) / T) / 2: P_N's weights on e_x and e_y are the larger of q G and
    the DARE's (the constrained cost-to-go is at least the unconstrained one), and
    diag(P_00, P_11) e + g and g_phi are V's gradient at e (finite differences of V with t*
    from brentq); P_N's other entries are the DARE's."""
    vmax = PS.v_max_m_s
    q = D.q_diag[0]
    eb = np.r_[e, 0.0, 0.0]
    t, *_ = reference_mpc.tail_meet(v, w, vmax, eb)
    assert t == pytest.approx(_meet_time(v, w, vmax, eb), rel=1e-5)

    def V(x):
        m = _meet_time(v, w, vmax, x) / D.dt_s
        return 0.5 * q * (x[0] ** 2 + x[1] ** 2) * (m / 3 - 0.5 + 1 / (6 * m))
    P0 = reference_mpc.terminal_cost(D, v)
    P, g = reference_mpc.terminal_tail(D, v, w, vmax, eb, P0)
    m = t / D.dt_s
    G = q * (m / 3 - 0.5 + 1 / (6 * m))
    assert G > min(P0[0, 0], P0[1, 1])            # the tail in effect in these cases
    assert P[0, 0] == pytest.approx(max(G, P0[0, 0]))
    assert P[1, 1] == pytest.approx(max(G, P0[1, 1]))
    assert P[0, 1] == P[1, 0] == 0.0
    np.testing.assert_array_equal(P[2:], P0[2:])
    np.testing.assert_array_equal(P[:2, 2:], P0[:2, 2:])
    h = 1e-5
    grad = [(V(eb + h * np.eye(5)[i]) - V(eb - h * np.eye(5)[i])) / (2 * h) for i in range(3)]
    np.testing.assert_allclose([P[0, 0] * e[0] + g[0], P[1, 1] * e[1] + g[1], g[2]], grad,
                               rtol=2e-3, atol=1e-3 * np.abs(grad).max())


def test_terminal_tail_leaves_small_errors_to_the_dare():
    P0 = reference_mpc.terminal_cost(D, 0.3)
    P, g = reference_mpc.terminal_tail(D, 0.3, 0.3, PS.v_max_m_s, np.r_[0.005, 0.003, 0.01,
                                                                       0.0, 0.0], P0)
    np.testing.assert_array_equal(P, P0)
    assert not g.any()


def _scipy_qp(pb):
    H, f, lo, hi, Mb, slo, shi = reference_mpc.qp(pb)
    res = minimize(lambda U: 0.5 * U @ H @ U + f @ U, np.clip(np.zeros(len(f)), lo, hi),
                   jac=lambda U: H @ U + f, hess=lambda U: H, method="trust-constr",
                   bounds=Bounds(lo, hi), constraints=[LinearConstraint(Mb, slo, shi)],
                   options=dict(gtol=1e-10, xtol=1e-12, maxiter=20000))
    return res.x


def test_command_is_the_qp_optimum_within_the_admm_tolerance():
    """The C core (float32, warm start from zero, the shipped iteration cap raised so that it
    stops on its tolerance) against SciPy on the same QP; and the shipped settings' answer."""
    prm, cm = _c_params()
    worst = 0.0
    for e, vr, wr, va, wa in _cases(12):
        n_run = D.n
        pb = reference_mpc.problem(D, e, vr, wr, va, wa, PS.v_max_m_s, PS.w_max_rad_s, PS.wheel_base_m)
        U = _scipy_qp(pb)
        # the optimum does not depend on rho; 1 converges within the cap on these random,
        # mostly saturated states from a cold start (the shipped rho is tuned for the
        # warm-started closed loop and its iteration budget)
        cm.max_iter, cm.tol, cm.rho = 3000, 1e-6, 1.0
        vc, wc, st = _c_solve(cm, e, vr, wr, n_run, va, wa)
        assert st.converged
        # the core's command is its split z_0: inside the box by construction
        assert abs(vc) <= PS.v_max_m_s + 1e-6 and abs(wc) <= PS.w_max_rad_s + 1e-6
        worst = max(worst, abs(vc - (vr[0] + U[0])), abs(wc - (wr[0] + U[1])))
    for case in list(_tail_cases())[:2]:
        # the tail's cases (the second solve, warm started: the tail in effect): the float64
        # transcription, run to 1e-7 (the C solver is checked against it below; in float32
        # these large-error problems stall above 1e-6), against SciPy on its QP
        e, vr, wr, va, wa, n_run = case
        conv = dataclasses.replace(D, max_iter=20000, tol=1e-7)
        pb, rs = _warm_problem(conv, case)
        assert pb["gN"].any()
        U = _scipy_qp(pb)
        rv, rw = reference_mpc.solve(conv, rs, e, vr, wr, PS.v_max_m_s, PS.w_max_rad_s,
                                     PS.wheel_base_m, n_run=n_run)
        assert rs.converged
        worst = max(worst, abs(rv - (vr[0] + U[0])), abs(rw - (wr[0] + U[1])))
    # ADMM stops at residual 1e-6; the distance to the optimum is a multiple of that (x 100 for
    # the conditioning of these QPs: Q 100, R down to 0.01; at 1e-5 it was 9.5e-4)
    assert worst < 5e-4, worst


def _tail_cases():
    """Large errors with the reference running past the horizon: (e, v_ref, w_ref, v_a, w_a,
    n_run). A cold solve saturates the speed to the horizon's end; the solve after it, warm
    started from it, has the tail beyond the horizon in effect."""
    for e, v, w in TAIL_CASES:
        yield np.array(e), np.full(D.n + 1, v), np.full(D.n + 1, w), v, w, D.n


def _warm_problem(d, case):
    """The reference's first solve of the case and the problem of the one after it (the
    stages along the shifted warm start); returns (pb, state after the first solve)."""
    e, vr, wr, va, wa, n_run = case
    rs = reference_mpc.MpcState(d.n)
    rs.v_a, rs.w_a = va, wa
    reference_mpc.solve(d, rs, e, vr, wr, PS.v_max_m_s, PS.w_max_rad_s, PS.wheel_base_m,
                        n_run=n_run)
    zs = np.r_[rs.z[1:], rs.z[-1:]]
    pb = reference_mpc.problem(d, e, vr, wr, va, wa, PS.v_max_m_s, PS.w_max_rad_s,
                               PS.wheel_base_m, n_run, z=zs)
    return pb, rs


def test_the_tail_holds_only_when_the_warm_start_ends_at_the_speed_limit():
    held = 0
    for case in _tail_cases():
        e, vr, wr, va, wa, n_run = case
        args = (D, e, vr, wr, va, wa, PS.v_max_m_s, PS.w_max_rad_s, PS.wheel_base_m)
        pb, rs = _warm_problem(D, case)
        z = np.r_[rs.z[1:], rs.z[-1:]]
        at = reference_mpc.at_speed_limit(z[-1, 0], pb["lo"][-1, 0], pb["hi"][-1, 0])
        assert at or not pb["gN"].any()
        held += bool(pb["gN"].any())
        assert not reference_mpc.problem(*args, n_run)["gN"].any()          # cold: z = 0
        assert not reference_mpc.problem(*args, n_run, z=0.5 * z)["gN"].any()
        assert not reference_mpc.problem(*args, n_run - 1, z=z)["gN"].any()  # the end inside
    assert held >= 1            # (the first case: 0.8 m behind at 0.35 m/s)


def test_c_solver_is_its_float64_transcription():
    prm, cm = _c_params()
    # the random cases (their last stages held, a cold start: no tail), and the tail's cases
    # solved twice (the second warm started from the first, the tail in effect)
    cases = [(*c, D.n - 3, 1) for c in _cases(8, seed=1)] + [(*c, 2) for c in _tail_cases()]
    for e, vr, wr, va, wa, n_run, times in cases:
        st = ffi.new("mpc_state_t *")
        rs = reference_mpc.MpcState(D.n)
        for _ in range(times):
            vc, wc, st = _c_solve(cm, e, vr, wr, n_run, va, wa, st=st)
            rs.v_a, rs.w_a = va, wa
            rv, rw = reference_mpc.solve(D, rs, e, vr, wr, PS.v_max_m_s, PS.w_max_rad_s,
                                         PS.wheel_base_m, n_run=n_run)
            assert abs(vc - rv) < 2e-4 and abs(wc - rw) < 2e-4
            assert abs(st.iterations - rs.iterations) <= 2


def test_stages_after_the_end_hold_a_zero_command_and_rims_stay_in_their_limit():
    prm, cm = _c_params()
    cm.max_iter, cm.tol, cm.rho = 1000, 1e-4, 1.0
    e = [0.0, 0.0, 0.0]
    vr = np.full(D.n + 1, 0.3)
    wr = np.full(D.n + 1, 0.5)
    vc, wc, st = _c_solve(cm, e, vr, wr, 0, 0.3, 0.5)
    assert abs(vc) < 1e-4 and abs(wc) < 1e-4          # the end is now: stop
    # a rim limit below the box: the command's rim speeds obey it
    cm.wheel_max_m_s = 0.3
    vc, wc, st = _c_solve(cm, [0.2, 0.1, 0.3], vr, wr, D.n, 0.3, 0.5)
    assert st.converged
    half = 0.5 * PS.wheel_base_m
    assert max(abs(vc + half * wc), abs(vc - half * wc)) < 0.3 + 2e-3


def _rms(cfg, sc, ct, fb, seed):
    from host.sim import metrics, runner
    return metrics.compute(runner.simulate(cfg, sc, ct, fb, seed=seed))["rms_tracking_error_m"]


@pytest.mark.parametrize("dset", ["none", "pushes"])
@pytest.mark.parametrize("scenario", ["figure-eight", "s-curve-fast"])
def test_mpc_tracks_no_worse_than_lqr(dset, scenario):
    from host.sim import config
    from host.sim.disturbances import apply_disturbance_set
    cfg = apply_disturbance_set(config.load(), dset)
    for fb, seed in (("truth", 1), ("ekf", 2)):
        m, q = _rms(cfg, scenario, "mpc", fb, seed), _rms(cfg, scenario, "lqr", fb, seed)
        assert m <= q, (fb, m, q)


def test_mpc_no_worse_than_lqr_on_a_short_pushed_run():
    """A short case: the first 12 s of the pushed figure-eight (the 6 s push and the start of
    the 14 s one), ekf feedback, two seeds; MPC's RMS at most LQR's (+0.1 % for the estimate's
    noise)."""
    from host.sim import config
    from host.sim import metrics, runner
    from host.sim.disturbances import apply_disturbance_set
    cfg = apply_disturbance_set(config.load(), "pushes")
    for seed in (3, 4):
        m, q = (metrics.compute(runner.simulate(cfg, "figure-eight", ct, "ekf", seed=seed,
                                     duration_s=12.0))["rms_tracking_error_m"]
                for ct in ("mpc", "lqr"))
        assert m <= 1.001 * q, (seed, m, q)


@pytest.mark.slow
def test_mpc_recoveries_of_the_figure_eight_are_within_half_a_percent_of_the_best():
    """Issue 24: every push of the pushes set on the figure-eight (truth feedback), the MPC's
    recovery to the next push against the best the optimiser finds from the same state
    (host/tools/recovery_bound.py): within 0.5 %. The 14 s push (0.6 m across nav Y) was 12.5 %
    above with the stage models linearised at the reference and the 1 s horizon; the 22 s and
    38 s ones (0.9 m and 0.6 m behind, caught up at v_max - v_r = 0.05 m/s for longer than the
    horizon) +0.81 % and +1.00 % with the DARE alone as the terminal cost (mpc.c
    terminal_tail)."""
    from host.sim import config
    from host.sim import runner
    from host.sim.disturbances import apply_disturbance_set
    from host.tools import recovery_bound
    cfg = apply_disturbance_set(config.load(), "pushes")
    lim = cfg.base.limits
    res = runner.simulate(cfg, "figure-eight", "mpc", "truth", seed=1)
    ws = recovery_bound.windows(res)
    assert {w.t_push_s for w in ws} >= {14.0, 22.0, 38.0}
    for w in ws:
        r = recovery_bound.best_recovery(res, w, lim.v_max_m_s, lim.w_max_rad_s)
        assert r["replay_rms_m"] == pytest.approx(r["controller_rms_m"], rel=1e-3)
        assert r["controller_rms_m"] <= 1.005 * r["best_rms_m"], (w.t_push_s, r)


@pytest.mark.parametrize("scenario", ["l-curves", "square"])
def test_mpc_does_not_drive_the_thesis_corners_backwards(scenario):
    """Issue 24 regression: with no weight on e_phi, driving the path backwards cost the MPC
    nothing; at the L-curves' and the square's 90 deg corners it turned round and drove
    reversed (|e_phi| > pi/2 for 33 s of the 65 s L-curves, 25 s of the square's 60 s, truth
    feedback), its linearisation flipping at e_phi = +-pi made the commands chatter, and the
    accelerometer of the agm feedback integrated the chatter (L-curves, agm: 1.55 m RMS
    against LQR's 0.19 m). With the small heading weight of mpc.q_diag: under 1 s."""
    from host.sim import config, runner
    cfg = config.load()
    res = runner.simulate(cfg, scenario, "mpc", "truth", estimator="thesis")
    rec = res.rec
    run = rec["control_ran"].astype(bool) & (rec["v_ref_m_s"] > 0.0)
    dt_s = cfg.imu_dt_s * cfg.decimation
    reversed_s = np.count_nonzero(np.abs(rec["e"][run][:, 2]) > np.pi / 2) * dt_s
    assert reversed_s < 1.0, reversed_s
