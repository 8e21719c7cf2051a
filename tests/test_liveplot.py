"""The live view (issue 12 item 10): host.tools.liveplot draws what the telemetry says (checked
off-screen with Agg), redraws throttled (at most every min_interval_s, drawing under a fifth of
the wall time even when a draw is slow), so `monitor --live-plot` handles every frame of a fast
stream; headless runs keep the text dashboard with one note."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import copy_config, run_json
from host.__main__ import main
from host.link.fake_firmware import FakeFirmware, SpinPlant
from host.tools import liveplot

ROOT = Path(__file__).resolve().parent.parent


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def packet(k: int, dt: float = 0.02) -> dict:
    """A TELEMETRY-like packet with known values: a quarter circle driven at tick k."""
    a = 0.05 * k
    return {"tick": k, "pose_ref": [np.cos(a), np.sin(a), a], "pose_fb": [np.cos(a) + 0.01,
            np.sin(a), a + 0.02], "pose_odo": [np.cos(a) - 0.02, np.sin(a), a - 0.01],
            "yaw_rad": np.remainder(a + np.pi, 2 * np.pi) - np.pi, "mag_yaw_rad": a + 0.1,
            "gyro_yaw_rad": a - 0.1, "wheel_rad_s": [1.0 + 0.01 * k, 1.0 - 0.01 * k],
            "imu_raw": [0.0] * 6 + [15 + 22 * np.cos(a), -9 + 22 * np.sin(a), -37.0]}


def test_monitor_curves_hold_the_telemetry_and_redraws_are_throttled():
    clk = Clock()
    lp = liveplot.LivePlot("monitor", backend="agg", dt_s=0.02, min_interval_s=0.25, clock=clk)
    drew = [lp.update(packet(k)) for k in range(200)]       # no time passes: one redraw
    assert drew[0] and sum(drew) == 1 and lp.redraws == 1
    clk.t += 0.1
    assert not lp.update(packet(200))                        # before min_interval_s
    clk.t += 10.0                           # past min_interval_s and 4x the draw time
    assert lp.update(packet(201)) and lp.redraws == 2
    k = np.arange(202)
    a = 0.05 * k
    x, y = lp.lines["ref"].get_data()
    assert np.allclose(x, np.cos(a)) and np.allclose(y, np.sin(a))
    x, y = lp.lines["fb"].get_data()
    assert np.allclose(x, np.cos(a) + 0.01)
    t, yaw = lp.lines["yaw"].get_data()
    assert np.allclose(t, k * 0.02)
    assert np.allclose(yaw, a)              # unwrapped: the wrapped yaw becomes continuous
    t, wr = lp.lines["wheel_r"].get_data()
    assert np.allclose(wr, 1.0 + 0.01 * k)
    assert np.allclose(lp.lines["wheel_l"].get_data()[1], 1.0 - 0.01 * k)
    assert np.allclose(lp.lines["odo_phi"].get_data()[1], a - 0.01)
    # the axes follow the data
    xy = lp.axes[0]
    lo, hi = xy.get_xlim()
    assert lo <= -0.9 and hi >= 1.0


def test_history_is_bounded():
    lp = liveplot.LivePlot("monitor", backend="agg", max_points=100, clock=Clock())
    for k in range(1000):
        lp.update(packet(k))
    lp.redraw()
    x, _y = lp.lines["ref"].get_data()
    assert 100 <= len(x) <= 200 and x[-1] == pytest.approx(np.cos(0.05 * 999))


def test_mag_cloud_and_its_running_centre():
    lp = liveplot.LivePlot("mag", backend="agg", clock=Clock())
    for k in range(130):                                     # a full turn (0.05 rad steps)
        lp.update(packet(k))
    lp.redraw()
    mx, my = lp.lines["mag"].get_data()
    assert len(mx) == 130 and np.allclose(mx, 15 + 22 * np.cos(0.05 * np.arange(130)))
    cx, cy = lp.lines["centre"].get_data()
    assert cx[0] == pytest.approx(15.0, abs=0.05) and cy[0] == pytest.approx(-9.0, abs=0.05)


@pytest.mark.parametrize("draw_s", [0.01, 0.05, 0.1, 0.5])
def test_a_slow_display_gets_at_most_a_fifth_of_the_time(draw_s):
    """Each redraw costs draw_s (on the tool's clock); 1 kHz of updates for 10 s: drawing takes
    at most DRAW_SHARE of the time, and at most 1 / MIN_INTERVAL_S redraws a second."""
    clk = Clock()
    lp = liveplot.LivePlot("monitor", backend="agg", clock=clk)

    def slow_draw():                        # the rendering itself is not what is tested here
        clk.t += draw_s

    lp.fig.canvas.draw = slow_draw
    t0 = clk.t
    for k in range(10_000):
        lp.update(packet(k))
        clk.t += 0.001
    wall = clk.t - t0
    assert lp.updates == 10_000
    assert lp.draw_s == pytest.approx(lp.redraws * draw_s)
    assert lp.draw_s / wall <= liveplot.DRAW_SHARE + draw_s / wall       # + the one in progress
    assert lp.redraws <= wall / liveplot.MIN_INTERVAL_S + 1
    period = draw_s + max(liveplot.MIN_INTERVAL_S, draw_s * (1 - liveplot.DRAW_SHARE) / liveplot.DRAW_SHARE)
    assert lp.redraws >= 0.9 * wall / period                     # and no slower than that


def test_update_between_redraws_touches_no_artist():
    """10 Hz telemetry and faster: an update that is not due for a redraw only appends its
    numbers (no array is built, no line set, nothing drawn); the next redraw draws them all."""
    clk = Clock()
    lp = liveplot.LivePlot("monitor", backend="agg", clock=clk)
    lp.update(packet(0))                                      # the one redraw
    calls = {"draw": 0, "arrays": 0, "set_data": 0}

    def counted(name, fn):
        def wrapper(*a, **k):
            calls[name] += 1
            return fn(*a, **k)
        return wrapper

    lp.fig.canvas.draw = counted("draw", lp.fig.canvas.draw)
    lp.arrays = counted("arrays", lp.arrays)
    for ln in lp.lines.values():
        ln.set_data = counted("set_data", ln.set_data)
    for k in range(1, 2001):
        assert not lp.update(packet(k))
    assert calls == {"draw": 0, "arrays": 0, "set_data": 0}
    assert lp.updates == 2001 and len(lp.data["t"]) == 2001
    clk.t += 10.0
    assert lp.update(packet(2001))
    assert calls == {"draw": 1, "arrays": 1, "set_data": len(lp.lines)}
    assert lp.lines["ref"].get_data()[0][-1] == pytest.approx(np.cos(0.05 * 2001))


@pytest.mark.socket
def test_monitor_plot_handles_every_frame_of_a_fast_stream(monkeypatch, capsys):
    """With the window replaced by an off-screen LivePlot, monitor --live-plot hands every frame to
    the plot, loses none, redraws about 4 times a second and spends little of its time
    drawing."""
    made = []

    def agg_plot(kind, what, dt_s=0.02, stream=None):
        made.append(liveplot.LivePlot(kind, backend="agg", dt_s=dt_s))
        return made[-1]

    monkeypatch.setattr(liveplot, "open_live_plot", agg_plot)
    with FakeFirmware("stream", tick_s=0.001) as fw:          # 200 TELEMETRY/s
        t0 = time.monotonic()
        assert main(["monitor", "--port", fw.url, "--duration", "2", "--live-plot"]) == 0
        wall = time.monotonic() - t0
    err = capsys.readouterr().err
    assert "0 lost" in err
    frames = int(err.split("monitor: ")[1].split()[0])
    (lp,) = made
    assert lp.updates == frames and frames > 100               # every frame reached the plot
    assert 2 <= lp.redraws <= 2 / liveplot.MIN_INTERVAL_S + 3         # ... but few redraws
    assert lp.draw_s < 0.35 * wall, (lp.draw_s, wall)          # the link loop kept its time


@pytest.mark.socket
def test_headless_monitor_plot_keeps_the_text_dashboard(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with FakeFirmware("stream") as fw:
        assert main(["monitor", "--port", fw.url, "--duration", "1", "--live-plot"]) == 0
    out, err = capsys.readouterr()
    notes = [ln for ln in err.splitlines() if ln.startswith("note: monitor --live-plot")]
    if sys.platform.startswith("linux"):
        assert notes == ["note: monitor --live-plot: no display (DISPLAY and WAYLAND_DISPLAY are "
                         "unset); showing the text dashboard only"]
    assert "state=idle" in out


def test_agg_backend_is_headless(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("DISPLAY", ":0")
    assert "opens no window" in liveplot.display_problem()


@pytest.mark.slow
def test_the_pyplot_path_runs_without_a_gui():
    """LivePlot through pyplot (what a window uses), on Agg in a fresh process: builds, updates,
    redraws and hold() returns (no window to wait for)."""
    code = ("import sys; sys.path.insert(0, 'tests'); from test_liveplot import packet\n"
            "from host.tools.liveplot import LivePlot\n"
            "lp = LivePlot('monitor', min_interval_s=0)\n"
            "[lp.update(packet(k)) for k in range(50)]\n"
            "lp.hold(); print(lp.redraws, lp.closed)\n")
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-W", "ignore", "-c", code], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    redraws, closed = r.stdout.split()
    assert int(redraws) >= 2 and closed == "True"


@pytest.mark.socket
def test_calibrate_mag_live_draws_the_point_cloud(tmp_path, monkeypatch, capsys):
    made = []
    monkeypatch.setattr(liveplot, "open_live_plot", lambda kind, what, **kw: made.append(
        liveplot.LivePlot(kind, backend="agg")) or made[-1])
    cfg = copy_config(tmp_path)
    plant = SpinPlant(seed=3, hard_iron=(12.0, -7.0, 3.0))
    with FakeFirmware("stream", tick_s=0.0005, plant=plant) as fw:
        res = run_json(["calibrate", "mag", "--port", fw.url, "--duration", "12", "--w", "0.7",
                        "--config", str(cfg), "--live"], capsys)
    (lp,) = made
    assert lp.kind == "mag" and lp.updates == res["n_points"]
    cx, cy = lp.arrays()["centre"]
    assert [cx[0], cy[0]] == pytest.approx(res["hard_iron"][:2], abs=1e-6)   # minmax-xy


@pytest.mark.socket
def test_a_redraw_longer_than_the_link_watchdog_does_not_trip_it(monkeypatch, capsys):
    """Seen under Xvfb: the first redraws of a real window take 0.15-0.35 s, more on a loaded
    machine, and `monitor --plot --start` latched a LINK fault after 0.9 s because no HEARTBEAT
    went out while drawing. Each redraw now runs inside Link.keepalive_during. Here every draw
    takes 1.5x the fake firmware's link_timeout_ms, the config's 0.5 s (a shorter watchdog
    than the robot's own failed here on a loaded machine: a draw holds the GIL, and the
    keep-alive thread's beat came late)."""
    made = []
    timeout_s = 0.5

    def slow_plot(kind, what, dt_s=0.02, stream=None):
        lp = liveplot.LivePlot(kind, backend="agg", dt_s=dt_s)
        draw = lp.fig.canvas.draw

        def slow_draw():
            time.sleep(1.5 * timeout_s)
            draw()
        lp.fig.canvas.draw = slow_draw
        made.append(lp)
        return lp

    monkeypatch.setattr(liveplot, "open_live_plot", slow_plot)
    with FakeFirmware("stream", tick_s=0.02, link_timeout_ms=int(timeout_s * 1000)) as fw:
        status = main(["monitor", "--port", fw.url, "--scenario", "square", "--start",
                       "--duration", "3", "--live-plot"])
        faults = fw.app.faults
    err = capsys.readouterr().err
    (lp,) = made
    assert status == 0 and faults == 0 and "LINK" not in err, err
    assert lp.redraws >= 2                                     # slow draws did happen


def test_a_new_run_starts_a_new_view():
    """issue 23: after `monitor --reinit` the tick restarts: the idle frames are not overlaid on
    the new run and no line goes back to t = 0."""
    lp = liveplot.LivePlot("monitor", backend="agg", dt_s=0.02)
    for k in range(100, 150):                  # idle frames before the re-init
        lp.update(packet(k))
    for k in range(0, 30):                     # the run: tick restarts at 0
        lp.update(packet(k))
    lp.redraw()
    t, _ = lp.lines["yaw"].get_data()
    assert np.allclose(t, np.arange(30) * 0.02)            # only the new run, increasing
    assert lp.run == 2 and lp.fig._suptitle.get_text() == "run 2"
    x, _ = lp.lines["ref"].get_data()
    assert len(x) == 30
    # the log's run column decides when given
    lp2 = liveplot.LivePlot("monitor", backend="agg")
    for k in range(10):
        lp2.update(packet(k), run=1)
    for k in range(10, 20):
        lp2.update(packet(k), run=3)
    assert lp2.run == 3 and len(lp2.data["t"]) == 10


def test_hold_after_a_duration_does_not_block():
    lp = liveplot.LivePlot("monitor", backend="agg")
    lp.update(packet(1))
    shown = []
    lp._pyplot = type("P", (), {"ioff": staticmethod(lambda: None),
                                "close": staticmethod(lambda f: None),
                                "show": staticmethod(lambda block: shown.append(block))})
    lp.redraw = lambda: None                     # a window's redraw (no display here)
    lp.hold(5.0)                                 # --duration given: returns, window closed
    assert lp.closed and shown == []
    lp2 = liveplot.LivePlot("monitor", backend="agg")
    lp2._pyplot = lp._pyplot
    lp2.redraw = lambda: None
    lp2.hold(None)                               # ended by Ctrl-C: the window is kept open
    assert shown == [True]
