"""`python -m host monitor` and `python -m host calibrate` end to end over the link to the real
firmware on the emulated Cortex-M4F (issue #5): build/mps2/firmware-sim.elf is the robot's fw_app
in streaming mode over a simulated robot inside the board layer (firmware/board/mps2/mps2_sim.c),
so the CLIs talk to the same C code, the same UART framing and the same 50 Hz tick as on the
robot. The calibrations must recover the sensor errors #defined in mps2_sim.c (read from that
file here, so the test and the image cannot disagree silently).

QEMU runs in real time (50 Hz, one TELEMETRY every 5 ticks): QEMU's -icount with sleep=off runs
the ticks ~35x faster, but then the telemetry outruns the host's decoder, the socket backlog
grows and command ACKs arrive seconds late, so the host tools do not behave; durations here are
kept short instead. The calibrations run with `-icount shift=3` (sleep on: still real-time pace,
but tick durations count instructions, 8 ns each), so a loaded test machine cannot latch a
DEADLINE fault in the middle of a spin; the monitor test runs both ways."""
from __future__ import annotations

import re
import shutil
from codegen.tomlcompat import tomllib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import calibration_of, copy_config, run_json
from codegen import protocol as spec
from host.__main__ import main
from host.errors import UserError
from host.link.logfile import read_csv, read_meta

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "codegen" / "robot.toml"
SIM_ELF = ROOT / "build" / "mps2" / "firmware-sim.elf"
SIM_SRC = ROOT / "firmware" / "board" / "mps2" / "mps2_sim.c"
HAVE_QEMU = shutil.which("qemu-system-arm") is not None
ICOUNT = ["-icount", "shift=3"]

needs_sim = pytest.mark.skipif(not (HAVE_QEMU and SIM_ELF.exists()),
                               reason="qemu-system-arm or build/mps2/firmware-sim.elf missing "
                                      "(make mps2)")
pytestmark = pytest.mark.qemu
GRAVITY_M_S2 = tomllib.loads(CONFIG.read_text())["robot"]["gravity_m_s2"]  # ROBOT_GRAVITY_M_S2


def sim_define(name: str) -> float:
    """The value of `#define NAME 1.5f` / `(-1.5f)` in mps2_sim.c."""
    m = re.search(rf"#define\s+{name}\s+\(?(-?[0-9.]+)f\)?", SIM_SRC.read_text())
    assert m, name
    return float(m.group(1))


def sim_vector(prefix: str, unit: str) -> np.ndarray:
    return np.array([sim_define(f"{prefix}_{ax}_{unit}") for ax in "XYZ"])


@contextmanager
def sim_firmware(extra_args=()):
    """QEMU running firmware-sim.elf; yields the socket URL for the CLIs. The first connection
    (Qemu.connect, which waits for QEMU to listen) starts the guest; then the port is free again
    for the CLI under test, as a robot's radio link would be."""
    from host.link.pil import Qemu

    with Qemu(elf=SIM_ELF, extra_args=extra_args) as q:
        q.connect().close()
        yield q.url


@pytest.fixture
def cfg(tmp_path):
    return copy_config(tmp_path)


@needs_sim
@pytest.mark.parametrize("extra_args", [(), ICOUNT], ids=["realtime", "icount"])
def test_monitor_logs_the_emulated_robot(extra_args, tmp_path, capsys):
    log = tmp_path / "sim.csv"
    with sim_firmware(extra_args) as url:
        rc = main(["monitor", "--port", url, "--duration", "2", "--log", str(log)])
    assert rc == 0
    out, err = capsys.readouterr()
    assert f"connected to {url}: MPS2 firmware, protocol {spec.PROTO_VERSION}" in err  # HELLO
    assert "0 lost" in err and "0 duplicated" in err
    assert "host decoder errors: 0 crc, 0 malformed, 0 overrun" in err
    assert "state=idle" in out and "faults=none" in out
    meta = read_meta(log)                            # the sidecar sim.csv.json
    assert meta["protocol"]["version"] == spec.PROTO_VERSION
    assert meta["firmware"]["board"] == "MPS2"
    assert log.read_text().splitlines()[0].startswith("host_t_s,t_s,run,")
    d = read_csv(log)
    n = len(d["tick"])
    assert 12 <= n <= 30                             # 10 frames/s of real time for 2 s
    assert np.all(np.diff(d["seq"]) == 1)
    assert np.all(np.diff(d["tick"]) == 5)           # BOARD_TELEMETRY_DECIMATION
    assert np.all(d["state"] == 0) and np.all(d["faults"] == 0)
    assert np.all(d["deadline_misses"] == 0)
    assert np.all(d["rx_crc_errors"] == 0) and np.all(d["rx_malformed"] == 0)
    assert np.all(d["rx_overruns"] == 0) and d["rx_frames_ok"][-1] >= 1  # our HELLO_REQ
    for c in ("pose_fb_x_m", "pose_fb_y_m", "pose_fb_phi_rad", "yaw_rad", "roll_rad"):
        assert np.all(np.isfinite(d[c])), c
    assert np.all(d["enc_r_counts"] == 0) and np.all(d["enc_l_counts"] == 0)   # idle: no motion
    # The raw IMU is the board's plant: biases + gravity + the hard-iron-shifted field, with
    # pseudo-noise of at most 0.002 rad/s, 0.02 m/s^2, 0.3 uT.
    gb, ab = sim_vector("SIM_GYRO_BIAS", "RAD_S"), sim_vector("SIM_ACCEL_BIAS", "M_S2")
    hi = sim_vector("SIM_MAG_HARD_IRON", "UT")
    g = GRAVITY_M_S2
    assert np.all(np.abs(np.stack([d["gx"], d["gy"], d["gz"]], 1) - gb) <= 0.0021)
    assert np.all(np.abs(np.stack([d["ax"], d["ay"], d["az"]], 1) - ab - [0, 0, g]) <= 0.021)
    h, bz = sim_define("SIM_FIELD_H_UT"), sim_define("SIM_FIELD_Z_UT")
    assert np.all(np.abs(np.stack([d["mx"], d["my"], d["mz"]], 1) - hi - [h, 0, bz]) <= 0.31)


@needs_sim
def test_calibrate_mag_spins_the_emulated_robot_and_recovers_the_hard_iron(cfg, capsys):
    with sim_firmware(ICOUNT) as url:
        # 9.5 s at the w_max 0.8 rad/s: 1.2 turns, so min/max sees every extreme of the circle.
        res = run_json(["calibrate", "mag", "--port", url, "--duration", "9.5", "--w", "0.8",
                        "--config", str(cfg), "--write-config"], capsys)
    hi = sim_vector("SIM_MAG_HARD_IRON", "UT")
    assert res["source"] == url
    assert 1.1 < res["turned_rev"] < 1.35            # from the board's simulated encoders
    assert res["method"] == "minmax-xy" and res["n_points"] >= 90
    # Bounded noise (+-0.3 uT) shifts a min or a max by at most 0.3 uT, so (max + min) / 2 is
    # within 0.3 uT; 0.35 allows for the 0.8 rad/s x 0.02 s sampling of the circle's extremes.
    assert res["hard_iron"][:2] == pytest.approx(hi[:2], abs=0.35)
    assert res["hard_iron"][2] == 0.0                 # z: not observable, kept from the config
    assert res["field_strength"] == pytest.approx(sim_define("SIM_FIELD_H_UT"), abs=0.35)
    cal = calibration_of(cfg)
    assert cal["mag_hard_iron"] == pytest.approx(res["hard_iron"], rel=1e-9)
    assert cal["mag_soft_iron_inv"] == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


@needs_sim
def test_calibrate_gyro_and_accel_recover_the_emulated_biases(cfg, capsys):
    with sim_firmware(ICOUNT) as url:
        g = run_json(["calibrate", "gyro", "--port", url, "--duration", "2.5",
                      "--config", str(cfg), "--write-config"], capsys)
        a = run_json(["calibrate", "accel", "--port", url, "--duration", "2.5",
                      "--config", str(cfg), "--write-config"], capsys)
    # ~25 samples of uniform noise: std of the mean 0.002/sqrt(3*25) = 2.3e-4 rad/s and
    # 0.02/sqrt(75) = 2.3e-3 m/s^2; the tolerances are about 4 of those.
    assert g["n_samples"] >= 20 and not g["moved"] and a["n_samples"] >= 20 and not a["moved"]
    assert g["gyro_offset_rad_s"] == pytest.approx(-sim_vector("SIM_GYRO_BIAS", "RAD_S"),
                                                   abs=1e-3)
    assert a["accel_offset_m_s2"] == pytest.approx(-sim_vector("SIM_ACCEL_BIAS", "M_S2"),
                                                   abs=0.01)
    cal = calibration_of(cfg)
    assert cal["gyro_offset_rad_s"] == pytest.approx(g["gyro_offset_rad_s"], rel=1e-9)
    assert cal["accel_offset_m_s2"] == pytest.approx(a["accel_offset_m_s2"], rel=1e-9)


@needs_sim
def test_calibrate_mag_warns_about_a_short_spin(cfg, capsys):
    with sim_firmware(ICOUNT) as url:
        assert main(["calibrate", "mag", "--port", url, "--duration", "2", "--w", "0.8",
                     "--config", str(cfg)]) == 0
    err = capsys.readouterr().err
    assert "warning: the robot turned only 0.2" in err and "Traceback" not in err


@pytest.mark.skipif(not HAVE_QEMU, reason="qemu-system-arm missing")
def test_missing_image_is_a_user_error(tmp_path):
    from host.link.pil import Qemu

    with pytest.raises(UserError, match="not found: build it with `make mps2`"):
        Qemu(elf=tmp_path / "firmware-sim.elf")
