"""Units and legends everywhere a person reads a number (issue #12 item 12): the calibration
output lines (µT, rad/s, m/s^2), the magnetometer figure (axes in µT, the fitted model drawn at
the fitted centre, the same colour for the same series in both panels), the simulation figures
(a legend entry for the disturbance markers, one colour per series across panels)."""
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from sim_helpers import ROOT

pytest.importorskip("matplotlib")
import matplotlib  # noqa: E402

matplotlib.use("Agg")

from codegen import calibration as cal  # noqa: E402
from host.tools import plots  # noqa: E402
from host.sim.config import Pulse  # noqa: E402

HARD = np.array([12.0, -7.0, 25.0])
W = np.array([[1.1, 0.05, 0.0], [0.05, 0.95, 0.02], [0.0, 0.02, 1.0]])


def sphere_points(n=2000, seed=1, b=45.0, noise=0.2):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return HARD + b * d @ W.T + noise * rng.standard_normal((n, 3))


def write_csv(path, cols, data):
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.7g")
    return path


def cli(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**__import__("os").environ,
                                            "PYTHONIOENCODING": "utf-8", "MPLBACKEND": "Agg"})


def lines_by_key(stdout):
    out = {}
    for ln in stdout.splitlines():
        k, _, rest = ln.partition(" ")
        out[k] = rest.strip()
    return out


# ---- calibration output -------------------------------------------------------------------

@pytest.mark.parametrize("entry", ["host", "codegen"])
def test_mag_calibration_prints_every_number_with_its_unit(tmp_path, entry):
    f = write_csv(tmp_path / "mag.csv", ("mx", "my", "mz"), sphere_points())
    r = (cli("-m", "host", "calibrate", "mag", "--csv", str(f)) if entry == "host"
         else cli("-m", "codegen", "calibrate-mag", str(f)))
    assert r.returncode == 0, r.stderr
    got = lines_by_key(r.stdout)
    assert got["hard_iron"].split("]")[1].split()[0] == "µT", got["hard_iron"]
    assert got["field_strength"].split()[1] == "µT", got["field_strength"]
    assert got["residual_rms"].split()[1] == "µT", got["residual_rms"]
    assert "dimensionless" in got["soft_iron_inv"]


@pytest.mark.parametrize("entry", ["host", "codegen"])
@pytest.mark.parametrize("kind, cols, unit, mean", [
    ("gyro", ("gx", "gy", "gz"), "rad/s", (0.01, -0.02, 0.005)),
    ("accel", ("ax", "ay", "az"), "m/s^2", (0.05, -0.03, 9.78))])
def test_offset_calibration_prints_units(tmp_path, entry, kind, cols, unit, mean):
    rng = np.random.default_rng(2)
    data = np.array(mean) + 0.001 * rng.standard_normal((500, 3))
    f = write_csv(tmp_path / f"{kind}.csv", cols, data)
    r = (cli("-m", "host", "calibrate", kind, "--csv", str(f)) if entry == "host"
         else cli("-m", "codegen", f"calibrate-{kind}", str(f)))
    assert r.returncode == 0, r.stderr
    got = lines_by_key(r.stdout)
    for key in (f"{kind}_offset_{'m_s2' if kind == 'accel' else 'rad_s'}", "mean", "std"):
        assert got[key].split("]")[1].split()[0] == unit, got[key]


# ---- the magnetometer figure --------------------------------------------------------------

@pytest.fixture(scope="module")
def mag_fig():
    pts = sphere_points()
    fit = cal.fit_mag(pts, "ellipsoid")
    return cal.mag_figure(pts, fit), fit, pts


def test_mag_figure_axes_are_in_microtesla(mag_fig):
    fig, _, _ = mag_fig
    ax3, ax2 = fig.axes
    assert ax3.get_xlabel() == "mx (µT)" and ax3.get_ylabel() == "my (µT)"
    assert ax3.get_zlabel() == "mz (µT)"
    assert ax2.get_xlabel() == "mx (µT)" and ax2.get_ylabel() == "my (µT)"
    assert "µT" in fig._suptitle.get_text()


def _wire_points(ax, color):
    from matplotlib.colors import to_rgba
    segs = [np.asarray(s) for c in ax.collections if hasattr(c, "_segments3d")
            and np.allclose(c.get_edgecolor()[0][:3], to_rgba(color)[:3])
            for s in c._segments3d]
    return np.concatenate(segs)


def test_mag_figure_draws_the_fit_at_the_fitted_centre(mag_fig):
    fig, fit, pts = mag_fig
    ax3, ax2 = fig.axes
    raw_wire = _wire_points(ax3, cal.RAW_FIT_COLOR)
    # the wireframe is the fitted ellipsoid: its points satisfy |W^-1 (p - V)| = B, and it is
    # centred on the hard iron (the sphere at the origin is the calibrated one)
    r = np.linalg.norm((raw_wire - fit.hard_iron) @ fit.soft_iron_inv.T, axis=1)
    assert np.allclose(r, fit.field_strength, rtol=1e-9)
    lo, hi = raw_wire.min(0), raw_wire.max(0)
    assert np.allclose(0.5 * (lo + hi), fit.hard_iron, atol=0.02 * fit.field_strength)
    assert np.allclose(fit.hard_iron, HARD, atol=0.1)
    cal_wire = _wire_points(ax3, cal.CAL_FIT_COLOR)
    assert np.allclose(np.linalg.norm(cal_wire, axis=1), fit.field_strength)
    # the XY panel: the fitted section and the marker at the hard iron
    marker = [ln for ln in ax2.get_lines() if ln.get_label() == "hard iron (fitted centre)"]
    assert len(marker) == 1
    assert np.allclose([marker[0].get_xdata()[0], marker[0].get_ydata()[0]], fit.hard_iron[:2])
    ring = next(ln for ln in ax2.get_lines() if ln.get_label() == "fit at the hard iron")
    xy = np.column_stack([ring.get_xdata(), ring.get_ydata()])
    assert np.allclose(xy.mean(0), fit.hard_iron[:2], atol=0.05 * fit.field_strength)


def test_mag_figure_same_series_same_colour_in_both_panels(mag_fig):
    from matplotlib.colors import to_hex
    fig, _, _ = mag_fig
    ax3, ax2 = fig.axes
    col3 = {c.get_label(): to_hex(c.get_facecolor()[0]) for c in ax3.collections
            if c.get_label() in ("raw", "calibrated")}
    col2 = {ln.get_label(): to_hex(ln.get_color()) for ln in ax2.get_lines()
            if ln.get_label() in ("raw", "calibrated")}
    assert set(col3) == set(col2) == {"raw", "calibrated"}
    assert col3 == col2
    assert col3["raw"] != col3["calibrated"]


def test_mag_figure_thins_a_long_recording():
    pts = sphere_points(n=50_000, noise=0.1)
    fit = cal.fit_mag(pts, "ellipsoid")
    fig = cal.mag_figure(pts, fit, max_points=1000)
    raw = next(ln for ln in fig.axes[1].get_lines() if ln.get_label() == "raw")
    assert len(raw.get_xdata()) <= 1000
    assert "1000 drawn" in fig._suptitle.get_text()


# ---- simulation figures -------------------------------------------------------------------

def fake_run(feedback, seed, n=400):
    """Just what the figure functions read of a SimResult."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.02
    dt = np.dtype([("control_ran", "u1"), ("pose_ref", "f4", 3), ("pose_odo", "f4", 3),
                   ("pose_gm", "f4", 3), ("pose_agm", "f4", 3), ("e", "f4", 3)])
    rec = np.zeros(n, dt)
    rec["control_ran"] = np.arange(n) % 5 == 0
    path = np.column_stack([np.cos(t / 3), np.sin(t / 3), t / 3])
    for f in ("pose_ref", "pose_odo", "pose_gm", "pose_agm"):
        rec[f] = path + 0.01 * rng.standard_normal((n, 3))
    rec["e"] = 0.01 * rng.standard_normal((n, 3))
    cfg = SimpleNamespace(turn=Pulse(2.0, 0.5, "sine", np.array([0.5])), extra_turns=(),
                          kicks=(Pulse(4.0, 0.5, "sine", np.array([0.5, 0.0])),
                                 Pulse(6.0, 0.5, "sine", np.array([0.0, 0.5]))))
    return SimpleNamespace(cfg=cfg, scenario="square", controller="lqr", feedback=feedback,
                           t=t, rec=rec, truth=path + 0.02 * rng.standard_normal((n, 3)))


@pytest.fixture
def captured(monkeypatch):
    figs = []

    def save(fig, path):
        figs.append(fig)
        return path
    monkeypatch.setattr(plots, "_save", save)
    return figs


def test_disturbance_markers_have_a_legend_entry(captured, tmp_path):
    res = fake_run("agm", 1)
    plots.fig_errors(res, tmp_path / "e.png")
    (fig,) = captured
    for ax in fig.axes:
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        assert texts.count(plots.KICK_LABEL) == 1, texts      # two kicks, one entry
        assert texts.count(plots.TURN_LABEL) == 1, texts


def test_xy_figure_same_series_same_colour_in_both_panels(captured, tmp_path):
    from matplotlib.colors import to_hex
    runs = {fb: fake_run(fb, i) for i, fb in enumerate(("odometry", "gm", "agm"))}
    plots.fig_xy(runs, tmp_path / "xy.png", "agm")
    (fig,) = captured
    a, b = fig.axes

    def key(ln):
        return np.asarray(ln.get_xdata(), float).tobytes()
    left = {key(ln): (to_hex(ln.get_color()), ln.get_label()) for ln in a.get_lines()}
    right = {key(ln): (to_hex(ln.get_color()), ln.get_label()) for ln in b.get_lines()}
    shared = set(left) & set(right)
    assert len(shared) >= 2                   # the reference and the main run's true path
    for k in shared:
        assert left[k] == right[k], (left[k], right[k])
    # a source's colour is the same wherever it appears: its estimate (left) and the true path
    # driven with it (right)
    for fb, est in (("odometry", "Odometry estimate"), ("gm", "Odometry$_{GM}$ estimate")):
        col_left = next(c for c, lab in left.values() if lab == est)
        col_right = next(c for c, lab in right.values() if lab.startswith("true path")
                         and plots.FB_LABEL[fb] + " feedback" in lab)
        assert col_left == col_right, fb


def test_log_figures_label_every_axis_with_its_unit(tmp_path):
    import re

    from host.tools.monitor import PLOT_COLUMNS
    n = 500
    d = {c: np.zeros(n) for c in PLOT_COLUMNS}
    d["tick"] = np.arange(n, dtype=float)
    d["control_ran"] = (np.arange(n) % 5 == 0).astype(float)
    d["pose_fb_x_m"] = np.cos(np.arange(n) / 50)
    figs = []
    paths = plots.log_figures(d, tmp_path, "log", "log", 0.02,
                              save=lambda fig, p: figs.append((p.name, fig)))
    assert [p.name for p in paths] == [f"log_{k}.png" for k in
                                       ("xy", "errors", "velocities", "yaw", "faults")]
    unit = re.compile(r"\((m|rad|s|m/s|rad/s)\)$")
    for name, fig in figs:
        for ax in fig.axes:
            if ax.get_xlabel():
                assert unit.search(ax.get_xlabel()), (name, ax.get_xlabel())
            if ax.get_ylabel():
                assert unit.search(ax.get_ylabel()), (name, ax.get_ylabel())
            elif name != "log_faults.png":  # the faults panels have named categories
                raise AssertionError(f"{name}: an axis without a label")
