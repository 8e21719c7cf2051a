"""codegen.calibration: the fits recover known hard iron, soft iron and field strength from noisy
synthetic data with random orientations, and refuse every kind of bad input with a clear
CalibrationError; the calibrate-* commands (JSON keys, --write-config, --plot, errors)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from codegen import calibration as cal
from codegen.__main__ import main
from codegen.config import load_config
from codegen.configedit import update_calibration
from codegen.errors import CalibrationError, ConfigError

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
TRUTH = json.loads((DATA / "calibration_truth.json").read_text())
CONFIG = ROOT / "codegen" / "robot.toml"


def random_spd(rng, spread=0.15):
    q = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    return q @ np.diag(1.0 + rng.uniform(-spread, spread, 3)) @ q.T


def synth(rng, n, V, W, B, noise, delta=-1.0):
    """(4.26) with uniformly random orientations."""
    b = B * np.array([np.cos(delta), 0.0, np.sin(delta)])
    R = Rotation.random(n, random_state=int(rng.integers(1 << 30))).as_matrix()
    return (R @ b) @ W.T + V + rng.normal(scale=noise, size=(n, 3))


# -------------------------------------------------------------------------------- recovery

@pytest.mark.parametrize("seed", range(6))
def test_ellipsoid_recovers_V_W_B(seed):
    rng = np.random.default_rng(seed)
    W = random_spd(rng)
    W /= np.cbrt(np.linalg.det(W))                  # the fit's scale convention: det W = 1
    V = rng.uniform(-60.0, 60.0, 3)
    B = rng.uniform(20.0, 60.0)
    noise = 0.005 * B
    fit = cal.fit_ellipsoid(synth(rng, 500, V, W, B, noise))
    # Tolerances: a few noise standard deviations over sqrt(n) points, with margin.
    assert np.max(np.abs(fit.hard_iron - V)) < 0.02 * B
    assert np.max(np.abs(fit.soft_iron - W)) < 0.01
    assert abs(fit.field_strength - B) < 0.005 * B
    assert fit.residual_rms < 2.0 * noise
    np.testing.assert_allclose(fit.soft_iron, fit.soft_iron.T, atol=1e-12)
    assert np.linalg.eigvalsh(fit.soft_iron)[0] > 0.0
    np.testing.assert_allclose(fit.soft_iron @ fit.soft_iron_inv, np.eye(3), atol=1e-10)
    # Calibrated points are on the sphere |B_c| = B (4.29).
    clean = synth(np.random.default_rng(seed + 100), 200, V, W, B, 0.0)
    r = np.linalg.norm(fit.apply(clean), axis=1)
    assert np.max(np.abs(r - fit.field_strength)) < 0.01 * B


def test_ellipsoid_general_scale_recovers_W_times_B():
    # det W != 1: the data fix W b, so (W c, B / c) fit equally well: W B is identifiable.
    rng = np.random.default_rng(42)
    W = 1.3 * random_spd(rng)
    V = np.array([5.0, -7.0, 30.0])
    B = 45.0
    fit = cal.fit_ellipsoid(synth(rng, 600, V, W, B, 0.1))
    np.testing.assert_allclose(fit.soft_iron * fit.field_strength, W * B, atol=0.05)
    np.testing.assert_allclose(fit.hard_iron, V, atol=0.1)
    assert np.linalg.det(fit.soft_iron) == pytest.approx(1.0, abs=1e-9)


def test_sphere_recovers_V_B_without_soft_iron():
    rng = np.random.default_rng(3)
    V = np.array([-12.0, 40.0, 3.0])
    fit = cal.fit_sphere(synth(rng, 300, V, np.eye(3), 50.0, 0.3))
    np.testing.assert_allclose(fit.hard_iron, V, atol=0.15)
    assert fit.field_strength == pytest.approx(50.0, abs=0.1)
    np.testing.assert_array_equal(fit.soft_iron, np.eye(3))
    # Exactly on a sphere: exact answer.
    exact = cal.fit_sphere(synth(rng, 50, V, np.eye(3), 50.0, 0.0))
    np.testing.assert_allclose(exact.hard_iron, V, atol=1e-9)
    assert exact.field_strength == pytest.approx(50.0, abs=1e-9)


def test_minmax_on_the_six_axis_points_is_exact():
    V = np.array([3.0, -4.0, 5.0])
    pts = np.vstack([np.eye(3), -np.eye(3)] * 2) * 10.0 + V
    fit = cal.fit_minmax(pts)
    np.testing.assert_allclose(fit.hard_iron, V, atol=1e-12)
    assert fit.field_strength == pytest.approx(10.0)


def test_minmax_works_on_a_flat_spin_for_x_and_y():
    fit = cal.fit_minmax(cal.read_csv_columns(DATA / "mag_spin.csv", ("mx", "my", "mz")))
    V = np.array(TRUTH["mag_spin.csv"]["hard_iron"])
    np.testing.assert_allclose(fit.hard_iron[:2], V[:2], atol=1.5)


def test_data_files_recover_their_truth():
    truth = TRUTH["mag_tumble.csv"]
    pts = cal.read_csv_columns(DATA / "mag_tumble.csv", ("mx", "my", "mz"))
    fit = cal.fit_mag(pts, "ellipsoid")
    np.testing.assert_allclose(fit.hard_iron, truth["hard_iron"], atol=0.1)
    np.testing.assert_allclose(fit.soft_iron, truth["soft_iron"], atol=3e-3)
    assert fit.field_strength == pytest.approx(truth["field_strength"], abs=0.1)
    acc = cal.fit_accel_offset(cal.read_csv_columns(DATA / "accel_still.csv", ("ax", "ay", "az")),
                               9.8)
    np.testing.assert_allclose(acc.offset, TRUTH["accel_still.csv"]["accel_offset_m_s2"],
                               atol=0.005)
    gyr = cal.fit_gyro_offset(cal.read_csv_columns(DATA / "gyro_still.csv", ("gx", "gy", "gz")))
    np.testing.assert_allclose(gyr.offset, TRUTH["gyro_still.csv"]["gyro_offset_rad_s"],
                               atol=5e-4)


def test_offsets_follow_4_24_and_4_25():
    a = np.tile([0.1, -0.2, 9.7], (20, 1))
    fit = cal.fit_accel_offset(a, 9.81)
    np.testing.assert_allclose(fit.offset, [-0.1, 0.2, 0.11], atol=1e-12)
    np.testing.assert_allclose(a[0] + fit.offset, [0.0, 0.0, 9.81], atol=1e-12)   # (4.24)
    g = np.tile([0.01, 0.02, -0.03], (10, 1))
    np.testing.assert_allclose(cal.fit_gyro_offset(g).offset, [-0.01, -0.02, 0.03])  # (4.25)


# -------------------------------------------------------------------------------- refusals

def _sphere_pts(n, seed=0):
    return synth(np.random.default_rng(seed), n, np.zeros(3), np.eye(3), 40.0, 0.1)


@pytest.mark.parametrize("method,n", [("sphere", 9), ("ellipsoid", 19), ("minmax", 9)])
def test_too_few_points(method, n):
    with pytest.raises(CalibrationError, match="too few points"):
        cal.fit_mag(_sphere_pts(n), method)
    cal.fit_mag(_sphere_pts(n + 1), method)      # one more is enough


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("method", cal.METHODS)
def test_non_finite_points(method, bad):
    pts = _sphere_pts(50)
    pts[7, 1] = bad
    with pytest.raises(CalibrationError, match="NaN or infinite"):
        cal.fit_mag(pts, method)


@pytest.mark.parametrize("method", ["sphere", "ellipsoid"])
def test_points_on_a_plane(method):
    pts = cal.read_csv_columns(DATA / "mag_spin.csv", ("mx", "my", "mz"))
    with pytest.raises(CalibrationError, match="on a plane"):
        cal.fit_mag(pts, method)
    # An exactly flat, tilted circle too.
    th = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    flat = np.column_stack([np.cos(th), np.sin(th), np.zeros_like(th)]) * 30.0
    flat = flat @ Rotation.from_euler("xy", [0.4, -0.3]).as_matrix().T + [1.0, 2.0, 3.0]
    with pytest.raises(CalibrationError, match="on a plane"):
        cal.fit_mag(flat, method)


@pytest.mark.parametrize("method", ["sphere", "ellipsoid"])
def test_points_on_a_line(method):
    t = np.linspace(-1.0, 1.0, 40)[:, None]
    pts = t * np.array([[1.0, 2.0, -0.5]]) + np.random.default_rng(1).normal(scale=1e-3,
                                                                              size=(40, 3))
    with pytest.raises(CalibrationError, match="on a line"):
        cal.fit_mag(pts, method)


@pytest.mark.parametrize("method", cal.METHODS)
def test_identical_points(method):
    with pytest.raises(CalibrationError, match="identical"):
        cal.fit_mag(np.ones((30, 3)), method)


def _cap(n, half_angle_deg, V, B, noise, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.uniform(np.cos(np.radians(half_angle_deg)), 1.0, n)
    ph = rng.uniform(0.0, 2.0 * np.pi, n)
    r = np.sqrt(1.0 - z * z)
    return (np.column_stack([r * np.cos(ph), r * np.sin(ph), z]) * B + V
            + rng.normal(scale=noise, size=(n, 3)))


@pytest.mark.parametrize("method", ["sphere", "ellipsoid"])
@pytest.mark.parametrize("half_angle", [15, 25, 40, 60])
def test_points_on_a_cap_are_refused(method, half_angle):
    # Noisy points on a cap fit their noise well but give a biased centre (the 40 degree
    # ellipsoid fit is off by ~20 % of B): refused, by coverage or by uncertainty.
    pts = _cap(400, half_angle, np.array([20.0, -30.0, 10.0]), 50.0, 0.3)
    with pytest.raises(CalibrationError, match="cap of the sphere|do not pin down"):
        cal.fit_mag(pts, method)


@pytest.mark.parametrize("method", ["sphere", "ellipsoid"])
def test_a_hemisphere_is_enough(method):
    V = np.array([20.0, -30.0, 10.0])
    fit = cal.fit_mag(_cap(400, 90, V, 50.0, 0.3), method)
    assert np.max(np.abs(fit.hard_iron - V)) < 0.5
    assert np.max(np.abs(fit.hard_iron - V)) < 5.0 * np.max(fit.hard_iron_std)


@pytest.mark.parametrize("seed", range(4))
def test_reported_uncertainty_is_honest(seed):
    rng = np.random.default_rng(seed + 50)
    V, B, noise = rng.uniform(-40, 40, 3), 45.0, 0.5
    for method in ("sphere", "ellipsoid"):
        fit = cal.fit_mag(synth(rng, 300, V, np.eye(3), B, noise), method)
        assert np.all(fit.hard_iron_std > 0.0) and fit.field_strength_std > 0.0
        assert np.all(np.abs(fit.hard_iron - V) < 5.0 * fit.hard_iron_std + 1e-9)
        assert abs(fit.field_strength - B) < 5.0 * fit.field_strength_std
        # ~ noise / sqrt(n / 3) for a full sphere: small.
        assert np.max(fit.hard_iron_std) < 3.0 * noise / np.sqrt(300 / 3)
    assert cal.fit_minmax(synth(rng, 50, V, np.eye(3), B, noise)).hard_iron_std is None


def test_too_noisy_for_its_size_is_refused():
    pts = synth(np.random.default_rng(9), 25, np.zeros(3), np.eye(3), 40.0, 6.0)
    with pytest.raises(CalibrationError, match="do not pin down"):
        cal.fit_ellipsoid(pts)


def test_quadric_that_is_not_an_ellipsoid():
    # Points on a one-sheet hyperboloid x^2 + y^2 - z^2 = 1: well spread in 3-D, well
    # conditioned, but the fitted quadric has a negative eigenvalue.
    rng = np.random.default_rng(5)
    u = rng.uniform(0, 2 * np.pi, 300)
    z = rng.uniform(-1.0, 1.0, 300)
    r = np.sqrt(1.0 + z * z)
    pts = np.column_stack([r * np.cos(u), r * np.sin(u), z]) * 30.0
    with pytest.raises(CalibrationError, match="not an ellipsoid"):
        cal.fit_ellipsoid(pts)


def test_bad_shapes_and_methods():
    with pytest.raises(CalibrationError, match="n x 3"):
        cal.fit_sphere(np.zeros((30, 2)))
    with pytest.raises(CalibrationError, match="unknown method"):
        cal.fit_mag(_sphere_pts(30), "magic")
    with pytest.raises(CalibrationError, match="too few points"):
        cal.fit_gyro_offset(np.zeros((5, 3)))


# ------------------------------------------------------------------------------------- CSV

def test_csv_reader_accepts_extra_columns_comments_and_case():
    a = cal.read_csv_columns(DATA / "accel_still.csv", ("ax", "ay", "az"))
    assert a.shape == (250, 3)
    m = cal.read_csv_columns(DATA / "mag_tumble.csv", ("mx", "my", "mz"))
    assert m.shape == (400, 3)


@pytest.mark.parametrize("name,fragment", [
    ("mag_text.csv", "mag_text.csv:3: column 'my': 'abc' is not a number"),
    ("mag_missing_column.csv", "missing column 'mz'"),
    ("mag_nan.csv", "mag_nan.csv:14: column 'mx': 'nan' is not a finite number"),
])
def test_csv_reader_errors(name, fragment):
    with pytest.raises(CalibrationError) as ei:
        cal.read_csv_columns(DATA / name, ("mx", "my", "mz"))
    assert fragment in str(ei.value)


def test_csv_reader_empty_short_and_unreadable(tmp_path):
    (tmp_path / "empty.csv").write_text("\n# nothing\n")
    with pytest.raises(CalibrationError, match="empty file"):
        cal.read_csv_columns(tmp_path / "empty.csv", ("mx",))
    (tmp_path / "short.csv").write_text("mx,my,mz\n1,2\n")
    with pytest.raises(CalibrationError, match="short.csv:2: column 'mz' is missing"):
        cal.read_csv_columns(tmp_path / "short.csv", ("mx", "my", "mz"))
    with pytest.raises(CalibrationError, match="cannot read"):
        cal.read_csv_columns(tmp_path / "absent.csv", ("mx",))
    with pytest.raises(CalibrationError, match="cannot read"):
        cal.read_csv_columns(tmp_path, ("mx",))


# ------------------------------------------------------------------------------------- CLI

@pytest.fixture()
def config_copy(tmp_path):
    p = tmp_path / "robot.toml"
    shutil.copy(CONFIG, p)
    return p


def test_cli_calibrate_mag_json(capsys):
    assert main(["calibrate-mag", str(DATA / "mag_tumble.csv"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.shape(out["hard_iron"]) == (3,)
    assert np.shape(out["soft_iron"]) == (3, 3)
    assert isinstance(out["field_strength"], float)
    assert out["method"] == "ellipsoid" and out["n_points"] == 400
    assert np.shape(out["hard_iron_std"]) == (3,) and max(out["hard_iron_std"]) < 0.1
    np.testing.assert_allclose(out["hard_iron"], TRUTH["mag_tumble.csv"]["hard_iron"], atol=0.1)


@pytest.mark.parametrize("method", cal.METHODS)
def test_cli_calibrate_mag_text_and_plot(tmp_path, capsys, method):
    png = tmp_path / "mag.png"
    assert main(["calibrate-mag", str(DATA / "mag_tumble.csv"), "--method", method,
                 "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    for word in ("hard_iron", "soft_iron", "field_strength", "residual_rms", method):
        assert word in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_write_config_preserves_comments_and_sections(config_copy, capsys):
    before = config_copy.read_text()
    assert main(["calibrate-mag", str(DATA / "mag_tumble.csv"),
                 "--write-config", str(config_copy)]) == 0
    after = config_copy.read_text()
    # Every comment line and every other table survive.
    for line in before.splitlines():
        s = line.strip()
        if s.startswith("#") or s.startswith("["):
            assert line in after, line
    assert "# magnetic north relative to the navigation X axis" in after
    soft_line = next(l for l in after.splitlines() if l.startswith("mag_soft_iron_inv"))
    assert soft_line.endswith("]  # W^-1, symmetric positive definite")      # spacing kept
    cfg = load_config(config_copy)
    fit = cal.fit_ellipsoid(cal.read_csv_columns(DATA / "mag_tumble.csv", ("mx", "my", "mz")))
    np.testing.assert_allclose(cfg.calibration.mag_hard_iron, fit.hard_iron, rtol=1e-8)
    np.testing.assert_allclose(cfg.calibration.mag_soft_iron_inv, fit.soft_iron_inv, atol=1e-9)
    # Only the two keys changed: the rest of the file is byte-identical line by line.
    changed = [(a, b) for a, b in zip(before.splitlines(), after.splitlines()) if a != b]
    assert len(changed) == 2 and len(before.splitlines()) == len(after.splitlines())
    assert all(a.split("=")[0] == b.split("=")[0] for a, b in changed)
    # The new config renders headers carrying the calibration.
    out_dir = config_copy.parent / "gen"
    assert main(["--config", str(config_copy), "--out", str(out_dir)]) == 0
    h = (out_dir / "calibration.h").read_text()
    assert "CAL_MAG_SOFT_IRON_INV_INIT {0.9" in h


def test_cli_write_config_offsets(config_copy, capsys):
    assert main(["calibrate-gyro", str(DATA / "gyro_still.csv"), "--json",
                 "--write-config", str(config_copy)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert list(res)[0] == "gyro_offset_rad_s"
    assert main(["calibrate-accel", str(DATA / "accel_still.csv"), "--json",
                 "--write-config", str(config_copy)]) == 0
    res2 = json.loads(capsys.readouterr().out)
    cfg = load_config(config_copy)
    np.testing.assert_allclose(cfg.calibration.gyro_offset_rad_s, res["gyro_offset_rad_s"],
                               rtol=1e-8)
    np.testing.assert_allclose(cfg.calibration.accel_offset_m_s2, res2["accel_offset_m_s2"],
                               rtol=1e-8)
    assert res2["gravity_m_s2"] == 9.8


def test_update_calibration_refuses_invalid_result(config_copy):
    before = config_copy.read_bytes()
    with pytest.raises(ConfigError, match="calibration.mag_soft_iron_inv"):
        update_calibration(config_copy, mag_soft_iron_inv=[[1, 0, 0], [0, -1, 0], [0, 0, 1]])
    assert config_copy.read_bytes() == before
    with pytest.raises(ConfigError, match="cannot read"):
        update_calibration(config_copy.parent / "absent.toml", mag_hard_iron=[0, 0, 0])


@pytest.mark.parametrize("argv,fragment", [
    (["calibrate-mag", "DATA/mag_text.csv"], "is not a number"),
    (["calibrate-mag", "DATA/mag_missing_column.csv"], "missing column 'mz'"),
    (["calibrate-mag", "DATA/mag_spin.csv", "--method", "ellipsoid"], "on a plane"),
    (["calibrate-mag", "DATA/mag_spin.csv", "--method", "sphere"], "on a plane"),
    (["calibrate-mag", "DATA/absent.csv"], "cannot read"),
    (["calibrate-accel", "DATA/mag_tumble.csv"], "missing column 'ax'"),
    (["calibrate-gyro", "DATA/accel_still.csv"], "missing column 'gx'"),
    (["calibrate-mag", "DATA/mag_tumble.csv", "--plot", "/nonexistent-dir/x.png"],
     "cannot write plot"),
])
def test_cli_calibration_errors_exit_2(config_copy, capsys, argv, fragment):
    before = config_copy.read_bytes()
    argv = [a.replace("DATA", str(DATA)) for a in argv] + ["--write-config", str(config_copy)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and fragment in err, err
    assert config_copy.read_bytes() == before
