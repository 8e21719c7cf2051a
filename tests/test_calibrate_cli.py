"""`python -m host calibrate mag|gyro|accel` over the link (fake firmware: the C core turning a
simulated robot with known hard iron and sensor biases) and offline on CSVs, checked against the
values the data were made from; every bad-input path exits 2."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import calibration_of, copy_config, run_json
from host.__main__ import main
from host.link.fake_firmware import FakeFirmware, SpinPlant

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "codegen" / "robot.toml"


@pytest.fixture
def cfg(tmp_path):
    return copy_config(tmp_path)


def test_mag_over_the_link_spins_fits_writes_and_applies(cfg, tmp_path, capsys):
    plant = SpinPlant(seed=3, hard_iron=(12.0, -7.0, 3.0))
    png = tmp_path / "mag.png"
    with FakeFirmware("stream", tick_s=0.0005, plant=plant) as fw:
        from host.core import lib

        lib.app_set_feedback(fw.app, lib.FEEDBACK_AGM)
        res = run_json(["calibrate", "mag", "--port", fw.url, "--duration", "20", "--w", "0.7",
                        "--config", str(cfg), "--write-config", "--apply", "--plot", str(png)],
                       capsys)
        assert "SPIN" in fw.commands and fw.commands[-1] == "SET_CALIBRATION"
        applied = list(fw.app.prm.calib.mag_hard_iron)
        assert fw.app.prm.feedback == lib.FEEDBACK_AGM          # restored after the spin
        assert fw.app.state == lib.APP_IDLE
    assert res["method"] == "minmax-xy"
    assert res["turned_rev"] > 1.5
    v = np.array(res["hard_iron"])
    assert v[:2] == pytest.approx([12.0, -7.0], abs=0.6)         # noise 0.3 uT on min/max
    assert v[2] == 0.0                                           # z kept from the config
    assert res["field_strength"] == pytest.approx(22.0, abs=0.6)  # the horizontal field
    assert calibration_of(cfg)["mag_hard_iron"] == pytest.approx(res["hard_iron"], rel=1e-9)
    assert calibration_of(cfg)["mag_soft_iron_inv"] == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                                                          [0.0, 0.0, 1.0]]
    assert applied == pytest.approx(res["hard_iron"], rel=1e-6)
    assert png.stat().st_size > 20_000
    # comments and the other sections survive the edit
    text = cfg.read_text()
    assert "# The one source of truth" in text and "[link]" in text and "[sim]" in text


def test_gyro_and_accel_over_the_link_recover_the_biases(cfg, capsys):
    plant = SpinPlant(seed=1, gyro_bias=(0.004, -0.003, 0.01), accel_bias=(0.05, -0.08, 0.15))
    with FakeFirmware("stream", tick_s=0.0005, plant=plant) as fw:
        g = run_json(["calibrate", "gyro", "--port", fw.url, "--duration", "1.5",
                      "--config", str(cfg), "--write-config"], capsys)
        a = run_json(["calibrate", "accel", "--port", fw.url, "--duration", "1.5",
                      "--config", str(cfg), "--write-config", "--apply"], capsys)
        applied = list(fw.app.prm.calib.accel_offset_m_s2)
    assert g["n_samples"] >= 20 and not g["moved"]
    assert g["gyro_offset_rad_s"] == pytest.approx([-0.004, 0.003, -0.01], abs=1.5e-3)
    assert a["accel_offset_m_s2"] == pytest.approx([-0.05, 0.08, -0.15], abs=0.02)
    cal = calibration_of(cfg)
    assert cal["gyro_offset_rad_s"] == pytest.approx(g["gyro_offset_rad_s"], rel=1e-9)
    assert cal["accel_offset_m_s2"] == pytest.approx(a["accel_offset_m_s2"], rel=1e-9)
    assert applied == pytest.approx(a["accel_offset_m_s2"], rel=1e-6)


def random_rotations(n, rng):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], 1)


def test_mag_offline_on_a_tumble_csv_recovers_hard_and_soft_iron(cfg, tmp_path, capsys):
    rng = np.random.default_rng(7)
    V = np.array([30.0, -12.0, 45.0])
    W = np.array([[1.10, 0.05, 0.0], [0.05, 0.92, 0.02], [0.0, 0.02, 0.98]])
    b = np.array([22.0, 0.0, -41.0])
    R = random_rotations(600, rng)
    pts = V + (R @ b) @ W.T + rng.normal(0, 0.2, (600, 3))
    csv = tmp_path / "tumble.csv"
    csv.write_text("t_s,mx,my,mz\n" + "\n".join(f"{i * 0.02:.2f},{x:.5f},{y:.5f},{z:.5f}"
                                                for i, (x, y, z) in enumerate(pts)) + "\n")
    res = run_json(["calibrate", "mag", "--csv", str(csv), "--config", str(cfg),
                    "--write-config"], capsys)
    assert res["method"] == "ellipsoid"
    assert res["hard_iron"] == pytest.approx(V, abs=0.3)
    # W is fixed up to scale by the quadric (codegen normalises det W = 1): compare shapes
    Wfit = np.array(res["soft_iron"])
    assert Wfit / np.cbrt(np.linalg.det(Wfit)) == pytest.approx(W / np.cbrt(np.linalg.det(W)),
                                                                  abs=0.01)
    written = np.array(calibration_of(cfg)["mag_soft_iron_inv"])
    assert np.allclose(written, res["soft_iron_inv"], rtol=1e-8, atol=0)


def test_mag_offline_on_a_monitor_log(tmp_path, capsys):
    """A `monitor --log` file feeds calibrate --csv directly (comment lines, extra columns)."""
    log = tmp_path / "spin.csv"
    plant = SpinPlant(seed=5, hard_iron=(-4.0, 9.0, 1.0))
    # link_timeout_ms=0: the spin is left running by a link that is closed (no watchdog here)
    with FakeFirmware("stream", tick_s=0.0005, plant=plant, link_timeout_ms=0) as fw:
        from host.link import Link

        with Link(fw.url) as link:
            link.hello()
            link.command("SPIN", w_rad_s=0.8, duration_s=20.0)
        assert main(["monitor", "--port", fw.url, "--duration", "1.5", "--log", str(log)]) == 0
    capsys.readouterr()
    res = run_json(["calibrate", "mag", "--csv", str(log)], capsys)
    assert res["method"] == "minmax-xy"
    assert res["hard_iron"][:2] == pytest.approx([-4.0, 9.0], abs=0.6)
    # sphere fit refuses the flat circle instead of returning garbage
    assert main(["calibrate", "mag", "--csv", str(log), "--method", "sphere"]) == 2
    assert "plane" in capsys.readouterr().err


def test_gyro_offline_csv(tmp_path, capsys):
    rng = np.random.default_rng(2)
    g = rng.normal([0.01, -0.02, 0.005], 0.002, (200, 3))
    csv = tmp_path / "still.csv"
    csv.write_text("gx,gy,gz\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in g) + "\n")
    res = run_json(["calibrate", "gyro", "--csv", str(csv)], capsys)
    assert res["gyro_offset_rad_s"] == pytest.approx(-g.mean(0), abs=1e-6)


def test_moving_robot_is_flagged(tmp_path, capsys):
    rng = np.random.default_rng(2)
    g = rng.normal(0.0, 0.3, (200, 3))
    csv = tmp_path / "moving.csv"
    csv.write_text("gx,gy,gz\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in g) + "\n")
    assert main(["calibrate", "gyro", "--csv", str(csv)]) == 2     # refused (issue #13)
    assert "was not still" in capsys.readouterr().err
    assert main(["calibrate", "gyro", "--csv", str(csv), "--force"]) == 0
    assert "was not still" in capsys.readouterr().err


@pytest.mark.parametrize("argv, match", [
    (["calibrate", "mag"], "exactly one of --port"),
    (["calibrate", "mag", "--csv", "x.csv", "--port", "loop://"], "exactly one of --port"),
    (["calibrate", "mag", "--csv", "nope.csv"], "nope.csv"),
    (["calibrate", "mag", "--csv", "x.csv", "--w", "0"], "non-zero turn rate"),
    (["calibrate", "mag", "--csv", "x.csv", "--w", "3"], "exceeds limits.w_max_rad_s"),
    (["calibrate", "gyro", "--port", "/dev/ttyNOPE1"], "cannot open port"),
    (["calibrate", "mag", "--csv", "x.csv", "--apply"], "--apply needs --port"),
])
def test_bad_invocations_exit_2(argv, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(0)
    R = random_rotations(100, rng)
    pts = (R @ np.array([20.0, 0, -40])) + 5
    (tmp_path / "x.csv").write_text("mx,my,mz\n" + "\n".join(",".join(map(str, r)) for r in pts))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err


def test_bad_csvs_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    for text, match in [("ax,ay\n1,2\n", "mx"), ("mx,my,mz\n1,2,x\n", "not a"),
                        ("mx,my,mz\n" + "1,2,3\n" * 5, "too few points"),
                        ("mx,my,mz\n" + "1,2,nan\n" * 30, "finite")]:
        bad.write_text(text)
        assert main(["calibrate", "mag", "--csv", str(bad), "--method", "minmax"]) == 2
        assert match in capsys.readouterr().err


def test_faulted_or_silent_firmware_exits_2(capsys, tmp_path):
    cfg = tmp_path / "robot.toml"
    shutil.copy(CONFIG, cfg)
    text = cfg.read_text().replace("rx_timeout_s = 3.0", "rx_timeout_s = 0.5")
    cfg.write_text(text)
    with FakeFirmware("stream") as fw:
        from host.core import lib

        lib.app_report_fault(fw.app, lib.APP_FAULT_ENCODER)
        assert main(["calibrate", "mag", "--port", fw.url, "--config", str(cfg)]) == 2
    assert "latched faults ENCODER" in capsys.readouterr().err
    with FakeFirmware("stream", tick_s=0.002, mute_after=40) as fw:
        assert main(["calibrate", "mag", "--port", fw.url, "--duration", "20",
                     "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert ("stopped answering" in err or "no ACK" in err) and "Traceback" not in err
    assert math.isfinite(1.0)
