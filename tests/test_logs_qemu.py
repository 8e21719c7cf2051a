"""The raw 50 Hz IMU stream (#12 item 7) from the real firmware on the emulated Cortex-M4F
(build/mps2/firmware-sim.elf: fw_app over the simulated robot, tests/test_qemu_link.py style)
and from the host's fake firmware (the cffi build of the same protocol.c): `monitor --log
--log-imu` gets one IMU_RAW per tick from both, on the telemetry's clock, SET_LOG_MODE answers
the same way, and `replay` runs the stream at 50 Hz."""
from __future__ import annotations

import json
import shutil
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from codegen import protocol as spec
from host.__main__ import main
from host.link import Link
from host.link.fake_firmware import FakeFirmware
from host.link.logfile import imu_stream_path, read_csv

pytestmark = pytest.mark.socket     # the fake and the emulated firmware over TCP
ROOT = Path(__file__).resolve().parent.parent
SIM_ELF = ROOT / "build" / "mps2" / "firmware-sim.elf"
HAVE_QEMU = shutil.which("qemu-system-arm") is not None
ICOUNT = ["-icount", "shift=3"]

needs_sim = pytest.mark.skipif(not (HAVE_QEMU and SIM_ELF.exists()),
                               reason="qemu-system-arm or build/mps2/firmware-sim.elf missing "
                                      "(make mps2)")


@contextmanager
def qemu_firmware():
    from host.link.pil import Qemu

    with Qemu(elf=SIM_ELF, extra_args=ICOUNT) as q:
        q.connect().close()
        yield q.url


@contextmanager
def fake_firmware():
    with FakeFirmware("stream", tick_s=0.02) as fw:      # real time, as QEMU
        yield fw.url


def log_mode_acks(url) -> list[int]:
    """ACK statuses of SET_LOG_MODE 1, 0 and an unknown bit (4)."""
    with Link(url) as link:
        link.hello()
        return [link.command("SET_LOG_MODE", check=False, mode=m)["status"] for m in (1, 0, 4)]


def logged(url, folder: Path) -> tuple[dict, dict]:
    log = folder / "run.csv"
    assert main(["monitor", "--port", url, "--duration", "2", "--log", str(log),
                 "--log-imu"]) == 0
    return read_csv(log), read_csv(imu_stream_path(log))


def check_stream(d, r) -> None:
    assert np.all(r["run"] == 1) and np.all(np.diff(r["tick"]) == 1)      # every tick
    assert 60 <= len(r["tick"]) <= 140                                    # 50 Hz for ~2 s
    assert np.allclose(np.diff(r["t_s"]), 0.02, atol=2e-6)
    at = {int(t): i for i, t in enumerate(r["tick"])}
    common = [(i, at[int(t)]) for i, t in enumerate(d["tick"]) if int(t) in at]
    assert len(common) >= len(d["tick"]) - 2
    for i, j in common:                      # the telemetry's sample is that tick's IMU_RAW
        assert d["t_s"][i] == r["t_s"][j]
        assert all(d[c][i] == r[c][j] for c in spec.IMU_COLUMNS)


@pytest.mark.parametrize("where", [pytest.param("qemu", marks=[needs_sim, pytest.mark.qemu]),
                                   "fake"])
def test_the_raw_imu_stream_from_the_firmware(where, tmp_path, capsys):
    start = qemu_firmware if where == "qemu" else fake_firmware
    with start() as url:
        acks = log_mode_acks(url)
        d, r = logged(url, tmp_path)
    ok, bad = spec.STATUS["OK"], spec.STATUS["BAD_ARG"]
    assert acks == [ok, ok, bad]
    check_stream(d, r)
    capsys.readouterr()
    assert main(["replay", str(tmp_path / "run.csv"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["input_stream"] == "imu_raw" and s["rate_hz"] == pytest.approx(50.0)
    assert s["n_samples"] == len(r["tick"])
