"""LQR gain scheduling: the designed table against python-control's lqr at every grid point,
the core's bilinear, clamped lookup (firmware/core/src/control.c) against SciPy's
RegularGridInterpolator on that table, the loss of controllability at v_r = w_r = 0 handled by
clamping (no division, finite gains for any input, NaN included), and lqr.schedule = false
leaving the fixed-gain closed loop bit for bit as it was."""
import math

import control
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from codegen import lqr
from codegen.config import load_config
from codegen.errors import ConfigError
from host.core import params as P
from host.core import schedule as HS
from host.core import ffi, lib
from host.sim import config as C
from host.sim import metrics as M
from host.sim import runner as R
from sim_helpers import write_config


@pytest.fixture(scope="module")
def sched():
    return lqr.schedule_from_config(load_config())


def test_table_equals_python_control_lqr_at_every_point(sched):
    cfg = load_config()
    Q, Rm = np.diag(cfg.lqr.q_diag), np.diag(cfg.lqr.r_diag)
    assert sched.v_m_s[0] == cfg.lqr.schedule_v_min_m_s
    assert sched.v_m_s[-1] == cfg.limits.v_max_m_s
    assert sched.w_rad_s[0] == -cfg.limits.w_max_rad_s and sched.w_rad_s[-1] == cfg.limits.w_max_rad_s
    for i, v in enumerate(sched.v_m_s):
        for j, w in enumerate(sched.w_rad_s):
            A, B = lqr.error_model(v, w)
            K, _, _ = control.lqr(A, B, Q, Rm)
            np.testing.assert_allclose(sched.K[i, j], K, rtol=1e-6, atol=1e-9)
    # at the thesis's operating point the schedule reproduces the fixed design
    fixed = lqr.design_lqr(0.1, 0.0, cfg.lqr.q_diag, cfg.lqr.r_diag).K
    i = int(np.argmin(abs(sched.v_m_s - 0.1)))
    j = int(np.argmin(abs(sched.w_rad_s)))
    if abs(sched.v_m_s[i] - 0.1) < 1e-12 and abs(sched.w_rad_s[j]) < 1e-12:
        np.testing.assert_allclose(sched.K[i, j], fixed, rtol=1e-6)


def _c_sched(sched):
    s = ffi.new("lqr_schedule_t *")
    sched_on = type(sched)(enabled=True, v_m_s=sched.v_m_s, w_rad_s=sched.w_rad_s, K=sched.K,
                           discrete=sched.discrete)
    HS.fill(s, sched_on)
    return s, sched_on


def _c_gain(s, v, w):
    K = ffi.new("float[6]")
    lib.control_scheduled_gain(s, float(v), float(w), K)
    return np.array(list(K))


def test_core_lookup_equals_scipy_interpolation(sched):
    s, on = _c_sched(sched)
    interp = RegularGridInterpolator((sched.v_m_s, sched.w_rad_s),
                                     sched.K.reshape(len(sched.v_m_s), len(sched.w_rad_s), 6))
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(sched.v_m_s[0], sched.v_m_s[-1], 300),
                           rng.uniform(sched.w_rad_s[0], sched.w_rad_s[-1], 300)])
    pts = np.vstack([pts, [[sched.v_m_s[-1], sched.w_rad_s[-1]], [sched.v_m_s[0], 0.0]]])
    for v, w in pts:
        want = interp([[v, w]])[0]
        np.testing.assert_allclose(_c_gain(s, v, w), want, rtol=2e-5, atol=2e-5)
        np.testing.assert_allclose(HS.gain(on, v, w).ravel(), want, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("v,w", [(0.0, 0.0), (-0.3, 0.0), (0.0, 2.0), (5.0, -5.0),
                                 (float("nan"), 0.1), (0.1, float("nan")),
                                 (float("inf"), float("-inf"))])
def test_outside_the_grid_and_at_standstill_the_gain_is_clamped(sched, v, w):
    s, on = _c_sched(sched)
    got = _c_gain(s, v, w)
    assert np.all(np.isfinite(got))
    cv = sched.v_m_s[0] if not (v > sched.v_m_s[0]) else min(v, sched.v_m_s[-1])
    cw = sched.w_rad_s[0] if not (w > sched.w_rad_s[0]) else min(w, sched.w_rad_s[-1])
    np.testing.assert_allclose(got, _c_gain(s, cv, cw), rtol=0, atol=0)
    # standstill: the gains of v_min, whose lateral-error gain is not zero
    if v == 0.0 and w == 0.0:
        assert abs(got[4]) > 0.1


def test_standstill_is_not_controllable_so_the_grid_starts_above_it(tmp_path):
    A, B = lqr.error_model(0.0, 0.0)
    assert np.linalg.matrix_rank(control.ctrb(A, B)) == 2
    with pytest.raises(ConfigError, match="lqr.schedule_v_min_m_s"):
        lqr.schedule_from_config(load_config(write_config(
            tmp_path, {"lqr.schedule_v_min_m_s": 0.5})))


def test_schedule_false_is_the_fixed_gain_bit_for_bit(tmp_path):
    off = C.load(write_config(tmp_path, {"lqr.schedule": False}, name="off.toml"))
    base = C.load()
    a = R.simulate(base, "square", "lqr", "agm", seed=2)
    b = R.simulate(off, "square", "lqr", "agm", seed=2)
    np.testing.assert_array_equal(a.rec, b.rec)
    # and scheduling on changes the loop, and the float64 reference follows the core
    on = C.load(write_config(tmp_path, {"lqr.schedule": True}, name="on.toml"))
    core = R.simulate(on, "figure-eight", "lqr", "truth", seed=2)
    ref = R.simulate(on, "figure-eight", "lqr", "truth", seed=2, engine="reference")
    fixed = R.simulate(base, "figure-eight", "lqr", "truth", seed=2)
    assert not np.array_equal(core.rec["wheel_rad_s"], fixed.rec["wheel_rad_s"])
    np.testing.assert_allclose(core.truth[:, :2], ref.truth[:, :2], atol=2e-3)
    assert M.compute(core)["rms_tracking_error_m"] == pytest.approx(
        M.compute(ref)["rms_tracking_error_m"], abs=2e-3)


def test_a_table_larger_than_the_core_holds_is_a_user_error(tmp_path):
    from host.errors import UserError

    ps = P.load(write_config(tmp_path, {"lqr.schedule": True, "lqr.schedule_w_points": 31}))
    prm = ffi.new("app_params_t *")
    from host.core.app import fill_app_params
    with pytest.raises(UserError, match="python -m codegen"):
        fill_app_params(prm, ps)
