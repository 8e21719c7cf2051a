"""The 3-D attitude estimator qkf (firmware/core/src/qkf.c, designed by codegen/attitude.py).

Behaviour on synthetic streams (still IMU on a ramp, a tumble, magnetic disturbances, rest-time
bias, the accelerometer gate), the design against scipy's DARE, and the C estimator against its
independent float64 reference (host/reference/attitude.py) and the optical truth over whole
real recordings (BROAD excerpts in tests/data/broad, CC BY 4.0, Laidig et al. 2021)."""
from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from codegen import attitude as design
from codegen.config import load_config
from host.core import params
from host.core import ffi, lib
from host.core.app import CoreApp
from host.reference import attitude as ref
from host.tools.scoring import orientation_errors, quat_conj, quat_mul

DATA = Path(__file__).resolve().parent / "data" / "broad"
EXCERPTS = sorted(DATA.glob("*_excerpt.csv.gz"))
G = 9.8
FIELD = 50.0 * np.array([math.cos(-1.0), 0.0, math.sin(-1.0)])   # NWU, dip 57 deg down


class CQkf:
    """The C estimator through cffi, one sample at a time."""

    def __init__(self, prm: dict, heading_offset_rad: float = 0.0):
        self.prm = ffi.new("qkf_params_t *")
        lib.qkf_default_params(self.prm)
        for k, v in prm.items():
            setattr(self.prm, k, v)
        self.prm.heading_offset_rad = heading_offset_rad
        self.f = ffi.new("qkf_t *")
        lib.qkf_init(self.f, self.prm)
        self._v = [ffi.new("float[3]") for _ in range(3)]

    def step(self, g, a, m):
        for buf, v in zip(self._v, (g, a, m)):
            buf[0:3] = [float(x) for x in v]
        lib.qkf_step(self.f, *self._v)
        return np.array(list(self.f.q), float)

    @property
    def bias(self):
        return np.array(list(self.f.bias), float)


def angle_deg(q1, q2):
    """Rotation angle between two quaternions (arrays of shape (..., 4)), well conditioned at
    small angles: 2 atan2(|vector part|, |scalar part|) of q1 * conj(q2)."""
    e = quat_mul(np.asarray(q1, float), quat_conj(np.asarray(q2, float)))
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(e[..., 1:], axis=-1), np.abs(e[..., 0])))


def tilt_deg(q_est, q_true):
    """Inclination error: angle between the estimated and the true up axis."""
    z = np.array([0.0, 0.0, 1.0])
    up_e = Rotation.from_quat(np.roll(q_est, -1, axis=-1)).inv().apply(z)
    up_t = Rotation.from_quat(np.roll(q_true, -1, axis=-1)).inv().apply(z)
    return np.degrees(np.arccos(np.clip(np.sum(up_e * up_t, axis=-1), -1.0, 1.0)))


def heading_deg(q_est, q_true):
    """Signed heading error (twist about nav z) of q_est against q_true, deg."""
    e = quat_mul(np.asarray(q_est, float), quat_conj(np.asarray(q_true, float)))
    return np.degrees(((2.0 * np.arctan2(e[..., 3], e[..., 0])) + np.pi) % (2 * np.pi) - np.pi)


def synth(rot: Rotation, dt: float, rng, gyro_bias=(0.0, 0.0, 0.0), field=None, accel_nav=None,
          noise=(0.0025, 0.01, 0.3)):
    """Gyro/accel/mag of a body following rotations rot (body -> nav, one per sample):
    body rate from consecutive rotations, specific force R^T (g z + accel_nav), field R^T B."""
    n = len(rot)
    rel = rot[:-1].inv() * rot[1:]
    w = np.vstack([rel.as_rotvec() / dt, [0.0, 0.0, 0.0]])
    f_nav = np.tile([0.0, 0.0, G], (n, 1)) + (0.0 if accel_nav is None else accel_nav)
    b_nav = np.tile(FIELD, (n, 1)) if field is None else field
    gyr = w + np.asarray(gyro_bias) + rng.normal(0.0, noise[0], (n, 3))
    acc = rot.inv().apply(f_nav) + rng.normal(0.0, noise[1], (n, 3))
    mag = rot.inv().apply(b_nav) + rng.normal(0.0, noise[2], (n, 3))
    return gyr, acc, mag


def run(est, gyr, acc, mag):
    return np.array([est.step(g, a, m) for g, a, m in zip(gyr, acc, mag)])


def wxyz(rot: Rotation) -> np.ndarray:
    return np.roll(rot.as_quat(), 1, axis=-1)


@pytest.fixture(scope="module")
def ps50():
    return params.load(estimator="qkf")


# ---------------------------------------------------------------------------- interfaces
def test_estimator_names_are_the_c_enum():
    assert params.ESTIMATORS == design.ESTIMATORS == ("thesis", "qkf")
    assert params.load().estimator == "qkf"          # the firmware default ([fusion] estimator)
    assert params.load(estimator="thesis").estimator == "thesis"


def test_design_settles_on_the_dare_gain(ps50):
    """The C covariance recursion (moving, so no rest gain) converges to scipy's DARE gain."""
    p = ps50.qkf
    est = CQkf(p)
    est.f.moving = 1
    rng = np.random.default_rng(0)
    n = 60000                                   # 1200 s at 50 Hz: many bias time constants
    gyr, acc, mag = synth(Rotation.identity(n), p["dt_s"], rng, noise=(0.0, 0.0, 0.0))
    run(est, gyr, acc, mag)
    for P_post, r in ((est.f.P_mag, p["r_mag"]), (est.f.P_acc, p["r_acc"])):
        A = np.array([[1.0, -p["dt_s"]], [0.0, 1.0]])
        Pp = np.array([[P_post[0], P_post[1]], [P_post[1], P_post[2]]])
        Pm = A @ Pp @ A.T + np.diag([p["q_angle"], p["q_bias"]])
        k_c = np.array([Pm[0, 0], Pm[1, 0]]) / (Pm[0, 0] + r)
        X = scipy.linalg.solve_discrete_are(A.T, np.array([[1.0], [0.0]]),
                                            np.diag([p["q_angle"], p["q_bias"]]), np.array([[r]]))
        k_dare = X[:, 0] / (X[0, 0] + r)
        np.testing.assert_allclose(k_c, k_dare, rtol=2e-2)


def _heading_variance_growth(prm: dict, rate_rad_s: float, seconds: float) -> float:
    """Growth of the C filter's heading-angle variance over `seconds` of a constant spin
    about the vertical with the field rejected (no heading update): the process noise alone."""
    est = CQkf(prm)
    dt = prm["dt_s"]
    n = int(round(seconds / dt))
    g, a = np.array([0.0, 0.0, rate_rad_s]), np.array([0.0, 0.0, G])
    est.step(g, a, FIELD)                       # initialise on the undisturbed field
    est.f.moving = 1                            # no rest: the bias rows stay as they are
    p0 = est.f.P_mag[0]
    for _ in range(n):
        est.step(g, a, 3.0 * FIELD)             # 3 x the norm: rejected every sample
    assert est.f.mag_disturbed
    return est.f.P_mag[0] - p0


def test_scale_error_noise_grows_with_the_rate_not_its_square(ps50):
    """The scale-factor model (codegen/attitude.py): an error sigma_s coherent over turns of
    theta_c adds sigma_s^2 theta_c |w| of angle variance per second, on top of the white noise
    n_g^2. Measured on the C covariance at three rates (differences to zero rate remove the
    bias terms, which do not depend on the rate) against that figure from the config."""
    fus = design.fusion_config(load_config())
    assert fus.gyro_scale_error > 0.0 and fus.gyro_scale_turn_rad > 0.0
    prm, secs = ps50.qkf, 10.0
    still = _heading_variance_growth(prm, 0.0, secs)
    for w in (0.2, 1.0, 5.0):
        extra = _heading_variance_growth(prm, w, secs) - still
        expect = fus.gyro_scale_error ** 2 * fus.gyro_scale_turn_rad * w * secs
        np.testing.assert_allclose(extra, expect, rtol=2e-3)
    # with no scale error only the white noise is left
    flat = dict(prm, rate_gain=0.0)
    assert _heading_variance_growth(flat, 5.0, secs) == pytest.approx(still, rel=1e-6)


def test_rate_gain_follows_the_scale_figures(tmp_path):
    """rate_gain = sigma_s^2 theta_c / n_g^2: four times the scale error's square for twice
    the error, twice for twice the coherent turn; zero error, no rate term."""
    from codegen.config import DEFAULT_CONFIG
    text = Path(DEFAULT_CONFIG).read_text()
    f0 = design.fusion_config(load_config())
    gains = {}
    for err, turn in ((f0.gyro_scale_error, f0.gyro_scale_turn_rad),
                      (2 * f0.gyro_scale_error, f0.gyro_scale_turn_rad),
                      (f0.gyro_scale_error, 2 * f0.gyro_scale_turn_rad), (0.0, 1.0)):
        path = tmp_path / f"r{len(gains)}.toml"
        path.write_text(text.replace(f"gyro_scale_error = {f0.gyro_scale_error!r}",
                                     f"gyro_scale_error = {err!r}")
                        .replace(f"gyro_scale_turn_rad = {f0.gyro_scale_turn_rad!r}",
                                 f"gyro_scale_turn_rad = {turn!r}"))
        gains[(err, turn)] = design.design_from_config(load_config(path), 0.02).rate_gain
    base = gains[(f0.gyro_scale_error, f0.gyro_scale_turn_rad)]
    ng = f0.gyro_noise_density_rad_s_sqrt_hz
    assert base == pytest.approx(f0.gyro_scale_error ** 2 * f0.gyro_scale_turn_rad / ng ** 2)
    assert gains[(2 * f0.gyro_scale_error, f0.gyro_scale_turn_rad)] == pytest.approx(4 * base)
    assert gains[(f0.gyro_scale_error, 2 * f0.gyro_scale_turn_rad)] == pytest.approx(2 * base)
    assert gains[(0.0, 1.0)] == 0.0


def test_time_constants_do_not_depend_on_the_rate():
    cfg = __import__("codegen.config", fromlist=["load_config"]).load_config()
    d50 = design.design_from_config(cfg, 0.02)
    d286 = design.design_from_config(cfg, 1 / 285.714)
    assert d286.dt_s == pytest.approx(1 / 285.714)
    assert params.load(imu_dt_s=1 / 285.714).qkf["dt_s"] == pytest.approx(1 / 285.714)
    assert d50.tau_mag_s == pytest.approx(d286.tau_mag_s, rel=0.02)
    assert d50.tau_acc_s == pytest.approx(d286.tau_acc_s, rel=0.02)


def test_app_outputs_the_selected_estimators_quaternion():
    """app_output_t.quat is the estimator's attitude, consistent with roll/pitch/yaw (Z-Y-X),
    in both modes; the two modes differ (qkf is not the thesis filter)."""
    rng = np.random.default_rng(1)
    rot = Rotation.from_euler("ZYX", [0.4, 0.1, -0.2]) * Rotation.identity(200)
    gyr, acc, mag = synth(rot, 0.02, rng)
    imu = np.hstack([gyr, acc, mag])
    outs = {}
    for est in ("thesis", "qkf"):
        out = CoreApp(params.load(estimator=est)).run(imu, np.zeros((len(imu), 2)))
        q_e = np.array([ref.from_euler(r, p, y) for r, p, y in
                        zip(out["roll_rad"], out["pitch_rad"], out["yaw_rad"])])
        assert np.max(angle_deg(out["quat"], q_e)) < 1e-3
        outs[est] = out
    assert np.max(angle_deg(outs["qkf"]["quat"][-1], wxyz(rot[-1]))) < 1.0
    assert np.max(np.abs(outs["qkf"]["yaw_rad"] - outs["thesis"]["yaw_rad"])) > 1e-4


# ---------------------------------------------------------------------------- behaviour
@pytest.mark.parametrize("roll_deg,pitch_deg", [(5, 0), (30, 0), (60, 0), (0, 5), (0, 30),
                                                (0, 60), (5, 5), (30, 30), (60, 60)])
def test_still_on_a_ramp_converges_in_2_s(ps50, roll_deg, pitch_deg):
    rng = np.random.default_rng(roll_deg * 100 + pitch_deg)
    q_true = Rotation.from_euler("ZYX", [0.7, math.radians(pitch_deg), math.radians(roll_deg)])
    n = 500
    gyr, acc, mag = synth(q_true * Rotation.identity(n), 0.02, rng)
    q = run(CQkf(ps50.qkf), gyr, acc, mag)
    after = np.arange(n) * 0.02 >= 2.0
    assert np.max(tilt_deg(q[after], wxyz(q_true))) < 0.5
    assert np.max(np.abs(heading_deg(q[after], wxyz(q_true)))) < 2.0


def test_tumble_and_back_recovers_in_2_s(ps50):
    """180 deg about the body x axis in 1 s and back, with a gyro bias the filter does not know:
    within 2 s of the end the attitude is back within 0.5 deg (tilt) of the truth."""
    dt, rng = 0.02, np.random.default_rng(5)
    t = np.arange(0.0, 12.0, dt)
    ang = np.where(t < 4.0, 0.0, np.where(t < 5.0, np.pi * (1 - np.cos(np.pi * (t - 4.0))) / 2,
                   np.where(t < 6.0, np.pi * (1 + np.cos(np.pi * (t - 5.0))) / 2, 0.0)))
    rot = Rotation.from_euler("z", 0.3) * Rotation.from_rotvec(np.outer(ang, [1.0, 0.0, 0.0]))
    gyr, acc, mag = synth(rot, dt, rng, gyro_bias=(0.005, -0.005, 0.003))
    q = run(CQkf(ps50.qkf), gyr, acc, mag)
    q_t = wxyz(rot)
    assert np.max(angle_deg(q[t < 4.0][-1], q_t[t < 4.0][-1])) < 1.0
    late = t >= 8.0
    assert np.max(tilt_deg(q[late], q_t[late])) < 0.5
    assert np.max(np.abs(heading_deg(q[late], q_t[late]))) < 1.0


def _disturbed_field(t, t_on, t_off, kind):
    """The Earth field with a disturbance between t_on and t_off that, if believed, would turn
    the heading by 30 deg: 'norm' scales the field by 1.5, 'dip' turns it 20 deg down."""
    B = np.tile(FIELD, (len(t), 1))
    on = (t >= t_on) & (t < t_off)
    turn = Rotation.from_euler("z", math.radians(30.0))
    if kind == "norm":
        B[on] = 1.5 * turn.apply(FIELD)
    else:
        h, z = math.hypot(FIELD[0], FIELD[1]), FIELD[2]
        dip = math.atan2(z, h) - math.radians(20.0)
        B[on] = turn.apply(np.linalg.norm(FIELD) * np.array([math.cos(dip), 0.0, math.sin(dip)]))
    return B


@pytest.mark.parametrize("kind", ["norm", "dip"])
def test_magnetic_disturbance_rejected_and_recovered(ps50, kind):
    """A field step (+50 % norm, or a 20 deg dip change) that would turn the heading by 30 deg:
    the heading moves < 1 deg while disturbed (it rides on the gyro, slowly turning), and when
    the field comes back it is accepted again at once."""
    dt, rng = 0.02, np.random.default_rng(7)
    t = np.arange(0.0, 40.0, dt)
    rot = Rotation.from_euler("z", 0.05 * t[:, None]) * Rotation.from_euler("x", 0.1)
    B = _disturbed_field(t, 15.0, 30.0, kind)
    gyr, acc, mag = synth(rot, dt, rng, field=B)
    est = CQkf(ps50.qkf)
    est.f.moving = 1            # turning robot: no rest-time help
    q, flags = [], []
    for g, a, m in zip(gyr, acc, mag):
        q.append(est.step(g, a, m))
        flags.append(est.f.mag_disturbed)
    q, flags = np.array(q), np.array(flags)
    h = heading_deg(q, wxyz(rot))
    on = (t >= 15.5) & (t < 30.0)
    assert flags[on].all()
    assert np.max(np.abs(h[(t >= 14.0) & (t < 30.0)] - h[np.searchsorted(t, 14.0)])) < 1.0
    assert not flags[t >= 31.0].any()           # accepted again within 1 s
    assert np.max(np.abs(h[t >= 30.0])) < 1.5
    # the magnetometer never tilts the estimate
    assert np.max(tilt_deg(q[t >= 5.0], wxyz(rot)[t >= 5.0])) < 0.3


def test_persistent_new_field_is_adopted(ps50):
    """A disturbance that stays (a new constant field: +50 % norm, same direction) is rejected
    first and becomes the reference after mag_new_field_s (20 s) of staying steady."""
    dt, rng = 0.02, np.random.default_rng(8)
    t = np.arange(0.0, 50.0, dt)
    rot = Rotation.from_euler("z", 0.02 * t[:, None])
    B = np.tile(FIELD, (len(t), 1))
    B[t >= 10.0] *= 1.5
    gyr, acc, mag = synth(rot, dt, rng, field=B)
    est = CQkf(ps50.qkf)
    est.f.moving = 1
    flags = []
    for g, a, m in zip(gyr, acc, mag):
        est.step(g, a, m)
        flags.append(est.f.mag_disturbed)
    flags = np.array(flags)
    new_s = ps50.qkf["mag_new_samples"] * dt
    assert flags[(t >= 11.0) & (t < 10.0 + new_s)].all()
    assert not flags[t >= 10.0 + new_s + 2.0].any()


def test_bias_converges_at_rest_from_a_wrong_start(ps50):
    dt, rng = 0.02, np.random.default_rng(9)
    bias = np.array([0.01, -0.02, 0.015])            # rad/s, unknown to the filter (starts 0)
    n = int(10.0 / dt)
    rot = Rotation.from_euler("ZYX", [1.0, 0.2, -0.1]) * Rotation.identity(n)
    gyr, acc, mag = synth(rot, dt, rng, gyro_bias=bias)
    est = CQkf(ps50.qkf)
    q = run(est, gyr, acc, mag)
    assert est.f.rest == 1
    assert np.max(np.abs(est.bias - bias)) < 1e-3
    assert np.max(angle_deg(q[-50:], wxyz(rot[-50:]))) < 1.0


def test_bias_is_not_learned_at_rest_while_the_wheels_turn(ps50):
    """The app's motion flag vetoes rest: a slow, steady turn is not taken for bias."""
    dt, rng = 0.02, np.random.default_rng(10)
    t = np.arange(0.0, 10.0, dt)
    rot = Rotation.from_euler("z", 0.02 * t[:, None])          # 1.1 deg/s, below the rest threshold
    gyr, acc, mag = synth(rot, dt, rng)
    for moving, expect_rest in ((0, True), (1, False)):
        est = CQkf(ps50.qkf)
        est.f.moving = moving
        run(est, gyr, acc, mag)
        assert bool(est.f.rest) == expect_rest
        if not expect_rest:
            assert abs(est.bias[2]) < 0.005


def test_bias_is_learned_while_driving_with_a_known_rate(ps50):
    """Moving, but the encoders give the body yaw rate (rate_known): where the gyro steadily
    agrees with it (straight driving, a slow turn the encoders see), the difference is learnt
    as bias (the gyro's own noise only; no rest-time inclination gain); a turn faster than the
    rest threshold, or unknown rates, teach nothing."""
    dt, rng = 0.02, np.random.default_rng(13)
    t = np.arange(0.0, 12.0, dt)
    bias = np.array([0.003, -0.002, 0.004])
    for w_turn, learns in ((0.0, True), (0.02, True), (0.3, False)):
        rot = Rotation.from_euler("z", w_turn * t[:, None])
        gyr, acc, mag = synth(rot, dt, rng, gyro_bias=bias, noise=(0.0025, 0.05, 4.0))
        err, est_bias = {}, {}
        for known in (1, 0):
            est = CQkf(ps50.qkf)
            est.f.moving = 1
            est.f.rate_known = known
            est.f.known_rate_z = w_turn
            run(est, gyr, acc, mag)
            assert est.f.rest == 0
            assert est.f.still == (1 if learns and known else 0), (w_turn, known)
            est_bias[known] = est.bias
            err[known] = np.max(np.abs(est.bias - bias))
        if learns:      # the noisy field alone (known = 0) leaves the bias far less certain
            assert err[1] < 1e-3 and err[1] < err[0], (w_turn, err)
        else:           # the known rate taught nothing: the same bias, bit for bit, as without
            assert np.array_equal(est_bias[1], est_bias[0]), (w_turn, est_bias)
            assert err[1] > 1e-3, (w_turn, err)     # (the field alone has not learnt it either)


def test_still_bias_is_a_measurement_of_the_covariance(ps50):
    """Still, every gyro sample measures the bias with the gyro's white-noise variance
    r = n_g^2 / T_s (the datasheet density), so the information adds up: after N still samples
    the bias variance is at most 1 / (1 / p0 + N / r) on both loops (the field and the
    accelerometer add information, the bias walk a little noise), the heading gain falls
    below half the moving one's; without stillness the start-up bias variance stays."""
    q = ps50.qkf
    fus = design.fusion_config(load_config())
    r = fus.gyro_noise_density_rad_s_sqrt_hz ** 2 / q["dt_s"]
    assert q["r_rest_bias"] == pytest.approx(r, rel=1e-6)
    dt, rng = 0.02, np.random.default_rng(15)
    rot = Rotation.from_euler("z", [0.4]) * Rotation.identity(int(6.0 / dt))
    gyr, acc, mag = synth(rot, dt, rng, gyro_bias=(0.002, 0.0, 0.003), noise=(0.0025, 0.05, 4.0))
    res, still = {}, {}
    for moving in (0, 1):
        est = CQkf(q)
        est.f.moving = moving
        n_still = 0
        for g, a, m in zip(gyr, acc, mag):
            est.step(g, a, m)
            n_still += est.f.still
        res[moving] = (list(est.f.P_acc), list(est.f.P_mag))
        still[moving] = n_still
    assert still[1] == 0 and still[0] > 150          # rest after 1.5 s of the 6 s
    bound = 1.0 / (1.0 / q["p0_bias"] + still[0] / r) + len(gyr) * q["q_bias"]
    for P in res[0]:
        assert P[2] <= bound * (1.0 + 1e-3), (P[2], bound)
        assert P[2] > 0.3 * bound                         # not vacuous: the gyro dominates
        assert P[1] ** 2 <= P[0] * P[2]                   # still positive semi-definite
    for P in res[1]:
        assert P[2] > 3.0 * bound
    gain = lambda P: P[0] / (P[0] + q["r_mag"])         # noqa: E731
    assert gain(res[0][1]) < 0.5 * gain(res[1][1])


def test_rest_bias_averages_out_motion_the_detector_cannot_see(ps50):
    """A robot driving straight with small heading corrections looks at rest to an IMU (no
    encoders): its gyro wobbles about zero slower than the rest threshold. The rest-time bias
    is the average of the still samples, so the wobble cancels out instead of being copied
    into the bias."""
    dt, rng = 0.02, np.random.default_rng(21)
    t = np.arange(0.0, 30.0, dt)
    bias = np.array([0.0, 0.0, 0.004])
    yaw = 0.02 * np.sin(2.0 * np.pi * t / 6.0)               # peak rate 0.021 rad/s (1.2 deg/s)
    rot = Rotation.from_euler("z", yaw[:, None])
    gyr, acc, mag = synth(rot, dt, rng, gyro_bias=bias, noise=(0.0025, 0.05, 4.0))
    est = CQkf(ps50.qkf)
    bz, flags = [], []
    for g, a, m in zip(gyr, acc, mag):
        est.step(g, a, m)
        bz.append(est.bias[2])
        flags.append(est.f.still)
    bz, flags = np.array(bz), np.array(flags)
    assert flags[t >= 5.0].mean() > 0.9                     # it does look at rest
    late = t >= 20.0        # (the first seconds of rest average over part of a wobble only)
    # a 1 s low-pass would follow the wobble's rate into the bias: 0.021 / |1 + j 2 pi / 6 s|,
    # 0.014 rad/s; the average of the rest samples stays within 0.002 rad/s
    assert np.max(np.abs(bz[late] - bias[2])) < 0.002, np.max(np.abs(bz[late] - bias[2]))


def test_c_agrees_with_reference_while_driving_with_a_known_rate(ps50):
    """The C estimator and the float64 reference on the known-rate path (moving, rate_known,
    rate switching between straight and turning)."""
    dt, rng = 0.02, np.random.default_rng(14)
    t = np.arange(0.0, 20.0, dt)
    w = np.where((t > 8.0) & (t < 11.0), 0.4, 0.0) + np.where(t > 15.0, 0.01, 0.0)
    rot = Rotation.from_euler("z", np.cumsum(w)[:, None] * dt)
    gyr, acc, mag = synth(rot, dt, rng, gyro_bias=(0.002, 0.001, -0.003))
    c_est, r_est = CQkf(ps50.qkf), ref.Qkf(ps50.qkf)
    stills = []
    for k in range(len(t)):
        for e in (c_est.f, r_est):
            e.moving, e.rate_known, e.known_rate_z = 1, 1, float(w[k])
        qc_ = c_est.step(gyr[k], acc[k], mag[k])
        qr = np.asarray(r_est.step(gyr[k], acc[k], mag[k]), float)
        stills.append(c_est.f.still)
        assert bool(c_est.f.still) == bool(r_est.still)
    assert angle_deg(qc_, qr) < 0.05
    assert np.max(np.abs(c_est.bias - np.asarray(r_est.bias))) < 1e-4
    assert 0 < sum(stills) < len(t)


def test_accelerometer_gate_recovers_after_10_s_of_acceleration(ps50):
    """10 s of a large sustained horizontal acceleration (6 m/s^2: gated, then the gate gives up
    after accel_recover_s and the estimate leans), then still: inclination back < 0.5 deg within
    5 s. The gate never compares with the estimate, so it cannot lock out."""
    dt, rng = 0.02, np.random.default_rng(11)
    t = np.arange(0.0, 30.0, dt)
    rot = Rotation.from_euler("ZYX", [0.3, 0.05, 0.1]) * Rotation.identity(len(t))
    acc_nav = np.zeros((len(t), 3))
    acc_nav[(t >= 5.0) & (t < 15.0), 0] = 6.0
    gyr, acc, mag = synth(rot, dt, rng, accel_nav=acc_nav)
    est = CQkf(ps50.qkf)
    q, gated = [], []
    for g, a, m in zip(gyr, acc, mag):
        q.append(est.step(g, a, m))
        gated.append(est.f.acc_gated)
    q, gated = np.array(q), np.array(gated)
    tilt = tilt_deg(q, wxyz(rot))
    assert np.array(gated)[(t >= 6.5) & (t < 9.5)].all()        # rejected first ...
    assert not np.array(gated)[(t >= 11.5) & (t < 15.0)].any()  # ... then it recovers
    assert np.max(tilt[(t >= 5.0) & (t < 10.0)]) < 2.0          # a/g would say 31 deg
    assert np.max(tilt[t >= 20.0]) < 0.5


# ---------------------------------------------------------------------------- real data
def _load(path: Path) -> dict:
    with gzip.open(path, "rt") as fh:
        d = np.genfromtxt(fh, delimiter=",", names=True)
    col = lambda *n: np.column_stack([d[c] for c in n])  # noqa: E731
    return {"gyr": col("gx", "gy", "gz"), "acc": col("ax", "ay", "az"),
            "mag": col("mx", "my", "mz"),
            "ref": col("qw", "qx", "qy", "qz"), "movement": d["movement"],
            "dt": float(np.median(np.diff(d["t_s"])))}


def test_excerpts_are_there():
    assert len(EXCERPTS) == 3, "tests/data/broad excerpts missing"


@pytest.mark.parametrize("path", EXCERPTS, ids=lambda p: p.name[:2])
def test_c_agrees_with_float64_reference_on_real_data(path):
    """Every sample of a whole 35 s recording: C (float32) vs the float64 reference, and both
    against the optical truth (the agreement is not vacuous)."""
    tr = _load(path)
    ps = params.load(imu_dt_s=tr["dt"], estimator="qkf")
    c_est, r_est = CQkf(ps.qkf), ref.Qkf(ps.qkf)
    qc, qr, bc, br = [], [], [], []
    for g, a, m in zip(tr["gyr"], tr["acc"], tr["mag"]):
        qc.append(c_est.step(g, a, m))
        qr.append(r_est.step(g, a, m))
        bc.append(c_est.bias)
        br.append(list(r_est.bias))
    qc, qr = np.array(qc), np.array(qr)
    diff = angle_deg(qc, qr)
    # measured <= 2e-4 deg, but where a gate decision sits at its threshold float32 and float64
    # can take it one sample apart: 0.011 deg on 28 (the accelerometer gate at sample 4188)
    assert np.max(diff) < 0.02, np.max(diff)
    assert np.max(np.abs(np.array(bc) - np.array(br))) < 2e-4
    # through the app (CoreApp): the same numbers as the module alone
    out = CoreApp(ps).run(np.hstack([tr["gyr"], tr["acc"], tr["mag"]]), np.zeros((len(qc), 2)))
    assert np.max(angle_deg(out["quat"], qc)) < 1e-4
    err = orientation_errors(qc, tr["ref"], tr["movement"])
    assert err["total_deg"] < 5.0, err


@pytest.mark.parametrize("old,new,key", [
    ('estimator = "qkf"', 'estimator = "ekf"', "fusion.estimator"),
    ("mag_horizontal_uT = 20.0", "mag_horizontal_uT = 0.0", "fusion.mag_horizontal_uT"),
    ("accel_lowpass_s = 1.0", "accel_lowpass_s = -1.0", "fusion.accel_lowpass_s"),
])
def test_fusion_config_mistakes_name_the_key(tmp_path, old, new, key):
    from codegen.config import DEFAULT_CONFIG, load_config
    from codegen.errors import ConfigError
    from host.errors import UserError
    text = Path(DEFAULT_CONFIG).read_text()
    assert old in text
    cfg_path = tmp_path / "robot.toml"
    cfg_path.write_text(text.replace(old, new))
    with pytest.raises(ConfigError) as exc:
        design.design_from_config(load_config(cfg_path))
    assert key in str(exc.value)
    with pytest.raises(UserError, match=key.replace(".", r"\.")):
        params.load(cfg_path)
    with pytest.raises(UserError, match="estimator"):
        params.load(estimator="ekf")


def _run_c(prm: dict, tr: dict, gyr) -> tuple[np.ndarray, int]:
    est = CQkf(prm)
    qs, clipped = [], 0
    for g, a, m in zip(gyr, tr["acc"], tr["mag"]):
        qs.append(est.step(g, a, m))
        clipped += est.f.gyro_clipped
    return np.array(qs), clipped


def test_clipped_gyro_leans_on_accel_and_mag():
    """The fast-rotation excerpt with its gyro clipped at 250 deg/s (as a gyro of that range
    would read it): the clip handling (samples at the range grow the angle variances) against
    the same filter without it; C against the float64 reference with it."""
    tr = _load(DATA / "08_undisturbed_fast_rotation_with_breaks_A_excerpt.csv.gz")
    ps = params.load(imu_dt_s=tr["dt"], estimator="qkf")
    fus = design.fusion_config(load_config())
    rng = math.radians(250.0)
    gyr = np.clip(tr["gyr"], -rng, rng)
    on = dict(ps.qkf, **design.clip_params(fus, tr["dt"], rng))
    off = dict(on, gyro_clip_rad_s=0.0)     # no clip check: no variance growth, no spread reset
    assert on["q_clip"] > 0.0 and 0.0 < on["gyro_clip_rad_s"] < rng
    q_on, n_on = _run_c(on, tr, gyr)
    q_off, _ = _run_c(off, tr, gyr)
    n_clipped = int(np.count_nonzero(np.abs(gyr).max(axis=1) >= on["gyro_clip_rad_s"]))
    assert n_on > 100 and abs(n_on - n_clipped) <= 1     # the first sample initialises
    e_on = orientation_errors(q_on, tr["ref"], tr["movement"])["total_deg"]
    e_off = orientation_errors(q_off, tr["ref"], tr["movement"])["total_deg"]
    assert e_on < 0.92 * e_off, (e_on, e_off)     # measured 86.6 against 97.8 deg
    c_est, r_est, q_ref, n_ref, first_split = CQkf(on), ref.Qkf(on), [], 0, None
    for k, (g, a, m) in enumerate(zip(gyr, tr["acc"], tr["mag"])):
        c_est.step(g, a, m)
        q_ref.append(r_est.step(g, a, m))
        n_ref += r_est.gyro_clipped
        cf = (c_est.f.acc_gated, c_est.f.mag_disturbed, c_est.f.still, c_est.f.gyro_clipped)
        rf = (r_est.acc_gated, r_est.mag_disturbed, r_est.still, r_est.gyro_clipped)
        if first_split is None and tuple(map(bool, cf)) != tuple(map(bool, rf)):
            first_split = k
    assert n_ref == n_on
    # float32 against float64 drift apart slowly while the corrections are this large (tens of
    # degrees, gains wide open). Sample for sample they agree while they take the same
    # decisions; once a float32 rounding decides a gate a sample earlier or later (measured:
    # first at sample 6542 of 10000) the two follow different paths through the same data
    # and can part by degrees (measured 2.9), so past that only their scores are compared.
    diff = angle_deg(q_on, np.array(q_ref))
    split = len(diff) if first_split is None else first_split
    assert split > len(diff) // 2, split
    assert np.max(diff[:split]) < 0.05, np.max(diff[:split])      # measured 0.012 deg
    e_ref = orientation_errors(np.array(q_ref), tr["ref"], tr["movement"])["total_deg"]
    assert abs(e_ref - e_on) < 0.05 * e_on, (e_ref, e_on)


@pytest.mark.parametrize("path", EXCERPTS, ids=lambda p: p.name[:2])
def test_clip_check_leaves_unclipped_data_bit_identical(path):
    """A range above every sample (or a reading beyond the range: another gyro's log) changes
    no bit of the estimate."""
    tr = _load(path)
    ps = params.load(imu_dt_s=tr["dt"], estimator="qkf")
    fus = design.fusion_config(load_config())
    none = dict(ps.qkf, **design.clip_params(fus, tr["dt"], 0.0))
    q_none, _ = _run_c(none, tr, tr["gyr"])
    for rng in (1.2 * np.abs(tr["gyr"]).max(), ):
        q, n = _run_c(dict(ps.qkf, **design.clip_params(fus, tr["dt"], rng)), tr, tr["gyr"])
        assert n == 0 and np.array_equal(q, q_none)


def test_magnetometer_in_any_consistent_unit():
    """The field's gates are ratios to the learnt field and its innovation an angle: a
    magnetometer normalised to about 1 instead of uT gives the same estimate (to float32)."""
    tr = _load(DATA / "32_disturbed_attached_magnet_1cm_excerpt.csv.gz")
    ps = params.load(imu_dt_s=tr["dt"], estimator="qkf")
    q_ut, _ = _run_c(ps.qkf, tr, tr["gyr"])
    scaled = dict(tr, mag=tr["mag"] / np.linalg.norm(tr["mag"], axis=1).mean())
    q_one, _ = _run_c(ps.qkf, scaled, tr["gyr"])
    assert np.max(angle_deg(q_ut, q_one)) < 0.01


def test_magnet_moving_with_the_sensor_is_learnt_as_a_new_offset(ps50):
    """A magnet fixed to the body (a 20 uT offset in body coordinates) appears at 10 s while the
    sensor turns about the vertical (0.5 rad/s) and nods: rejected first, then re-estimated
    from the rotation and adopted; from then on the field is accepted again and the heading
    follows it. Without the re-estimation the heading rides on the gyro for good."""
    dt, rng = 0.02, np.random.default_rng(11)
    t = np.arange(0.0, 60.0, dt)
    rot = (Rotation.from_euler("z", 0.5 * t[:, None])
           * Rotation.from_euler("x", 0.4 * np.sin(0.3 * t)[:, None]))
    gyr, acc, mag = synth(rot, dt, rng, gyro_bias=(0.0, 0.0, 0.004))
    offset = np.array([12.0, -8.0, 14.0])
    mag[t >= 10.0] += offset
    runs = {}
    for name, k in (("on", ps50.qkf["k_hard_iron"]), ("off", 0.0)):
        est = CQkf(dict(ps50.qkf, k_hard_iron=k))
        est.f.moving = 1
        q, flags = [], []
        for g, a, m in zip(gyr, acc, mag):
            q.append(est.step(g, a, m))
            flags.append(est.f.mag_disturbed)
        runs[name] = (np.array(q), np.array(flags), np.array(list(est.f.hard_iron)))
    q, flags, hard_iron = runs["on"]
    assert ps50.qkf["k_hard_iron"] > 0.0
    assert flags[(t >= 10.1) & (t < 11.0)].all()            # the offset is a disturbance at first
    assert not flags[t >= 40.0].any()                        # ... then the field is accepted
    # adopted once it explains the field within the gate's norm tolerance
    err = np.linalg.norm(hard_iron - offset)
    h_on = np.abs(heading_deg(q, wxyz(rot)))[t >= 40.0]
    q_off, flags_off, _ = runs["off"]
    h_off = np.abs(heading_deg(q_off, wxyz(rot)))[t >= 40.0]
    assert err < ps50.qkf["mag_norm_tol"] * np.linalg.norm(FIELD)       # measured 4.2 uT
    # measured: max 2.6, mean 1.1 deg with it; mean 2.7 deg riding on the gyro without. (The
    # 4 uT left of the offset tilts the field the heading follows by up to asin(4 / 27) =
    # 9 deg; the config's rate noise at 0.5 rad/s lets the heading follow it by 2-3 deg.)
    assert flags_off[t >= 40.0].all()
    assert np.max(h_on) < 3.0 and np.mean(h_on) < 0.5 * np.mean(h_off)

