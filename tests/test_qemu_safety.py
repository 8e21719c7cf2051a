"""Issue #13 on the emulated robot (build/mps2/firmware-sim.elf: the robot's fw_app over a
simulated robot, firmware/board/mps2/README.md): the host tool that started a run is killed with
SIGKILL (nothing on the host can send STOP), and the firmware's link watchdog must stop the robot
on its own within board.link_timeout_ms (state FAULT with LINK, wheel commands zero, encoders
still); while the tool lives, its keep-alive keeps the run going."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from codegen.tomlcompat import tomllib
from pathlib import Path

import numpy as np
import pytest

from host.link import Link
from host.link import names
from host.link.logfile import read_csv
from test_qemu_link import ICOUNT, needs_sim, sim_firmware

ROOT = Path(__file__).resolve().parent.parent
TOML = tomllib.loads((ROOT / "codegen" / "robot.toml").read_text())
TIMEOUT_S = TOML["board"]["link_timeout_ms"] / 1000.0
TICK_S = TOML["rates"]["imu_dt_s"]
# Slack on top of the time-out: one 50 Hz tick to notice, one 10 Hz telemetry period to report
# it, the reconnect and a loaded test machine.
SLACK_S = 0.5
pytestmark = pytest.mark.qemu
LINK = next(b for b, n in names.fault_bits().items() if n == "LINK")


def _reader(stream, lines):
    for line in stream:
        lines.append(line)


@needs_sim
def test_sigkill_of_the_host_during_a_run_stops_the_emulated_robot(tmp_path):
    log = tmp_path / "run.csv"
    with sim_firmware(ICOUNT) as url:
        proc = subprocess.Popen(
            [sys.executable, "-m", "host", "monitor", "--port", url, "--reinit", "--trajectory",
             "square", "--start", "--log", str(log)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out: list[str] = []
        threading.Thread(target=_reader, args=(proc.stdout, out), daemon=True).start()
        try:
            end = time.monotonic() + 60
            while not any("state=running" in ln for ln in out) and time.monotonic() < end:
                assert proc.poll() is None, proc.stderr.read()
                time.sleep(0.05)
            assert any("state=running" in ln for ln in out), "the run never started"
            time.sleep(1.5)                                  # several time-outs of keep-alive
            proc.send_signal(signal.SIGKILL)
            t_kill = time.monotonic()
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
        # Reconnect as a second host would and watch the robot.
        frames = []
        with Link(url) as link:
            end = time.monotonic() + TIMEOUT_S + 3.0
            while time.monotonic() < end:
                p = link.recv(0.2)
                if p is not None and p.name == "TELEMETRY":
                    frames.append((time.monotonic() - t_kill, p))
    before = read_csv(log)
    # The run was alive under the keep-alive: running, wheels turning, no fault, to the end.
    assert np.all(before["faults"] == 0) and before["state"][-1] == 1
    assert np.count_nonzero(before["state"] == 1) >= 15              # >= 1.5 s of running
    assert np.any(before["wheel_r_rad_s"] != 0) and before["enc_r_counts"][-1] != 0
    faulted = [(t, p) for t, p in frames if p["state"] == 3]
    assert faulted, [(round(t, 2), p["state"]) for t, p in frames[:20]]
    t_fault, first = faulted[0]
    assert first["faults"] & LINK and first["faults"] == LINK       # LINK and nothing else
    assert t_fault <= TIMEOUT_S + SLACK_S, t_fault
    # Stopped, and it stays stopped: zero wheel commands, encoders still.
    assert all(p["state"] == 3 for _, p in faulted[:] if _ >= t_fault)
    assert all(p["wheel_rad_s"] == (0.0, 0.0) and p["v_m_s"] == 0.0 for _, p in faulted)
    assert len({p["enc"] for _, p in faulted[1:]}) == 1
    # Firmware time from the last frame the host logged to the fault: the time-out plus at most
    # the keep-alive period, the time the host was alive after its last row and one tick.
    fw_s = (first["tick"] - before["tick"][-1]) * TICK_S
    assert fw_s <= TIMEOUT_S + 1.0 + 2 * TICK_S
    print(f"\nSIGKILL -> LINK fault seen by the host after {t_fault * 1000:.0f} ms; firmware: "
          f"{fw_s * 1000:.0f} ms after the last logged frame (link_timeout_ms "
          f"{TIMEOUT_S * 1000:.0f})")


@needs_sim
def test_monitor_start_keeps_the_emulated_run_alive_and_stops_it(tmp_path, capsys):
    from host.__main__ import main

    log = tmp_path / "run.csv"
    with sim_firmware(ICOUNT) as url:
        rc = main(["monitor", "--port", url, "--reinit", "--trajectory", "square", "--start",
                   "--duration", str(4 * TIMEOUT_S + 0.5), "--log", str(log)])
        assert rc == 0, capsys.readouterr().err
        with Link(url) as link:
            p = link.telemetry()
    d = read_csv(log)
    assert np.all(d["faults"] == 0)
    running = np.flatnonzero(d["state"] == 1)
    assert running.size and (d["tick"][running[-1]] - d["tick"][running[0]]) * TICK_S >= 4 * TIMEOUT_S
    assert p["state"] == 0 and p["faults"] == 0 and p["wheel_rad_s"] == (0.0, 0.0)   # STOP, not LINK
