"""Exact instruction counts of the K64F image on the board twin (bench/bench_firmware.py calls
``measure``): every instruction of fw_app_tick (drivers, I2C waits polled instruction by
instruction, telemetry framing) per 50 Hz fusion tick and per 10 Hz control tick, the whole
tick from the PIT0 interrupt to the next WFI (UART interrupts included), and the simulated boot
time from reset to the first tick. Polling loops are executed, not skipped, while measuring."""
from __future__ import annotations

import time

import numpy as np


def measure(elf=None, ticks: int = 25) -> dict:
    from unicorn import UC_HOOK_CODE

    from .board import REST_IMU, Board

    t_wall = time.perf_counter()
    b = Board(elf)
    boot_s = b.boot()
    m = b.m
    m.skip_polls = False
    entry = m.sym("fw_app_tick") & ~1
    st = {"t0": None, "ret": None, "hooked": False, "per": []}

    def on_entry(uc, address, size, data):
        st["t0"] = m.icount
        if not st["hooked"]:
            st["ret"] = uc.reg_read(__import__("unicorn").arm_const.UC_ARM_REG_LR) & ~1
            uc.hook_add(UC_HOOK_CODE, on_ret, begin=st["ret"], end=st["ret"])
            st["hooked"] = True
            uc.ctl_flush_tb()

    def on_ret(uc, address, size, data):
        if st["t0"] is not None:
            st["per"].append(m.icount - st["t0"])
            st["t0"] = None
    m.uc.hook_add(UC_HOOK_CODE, on_entry, begin=entry, end=entry)
    m.uc.ctl_flush_tb()
    whole, control = [], []
    imu = np.array(REST_IMU)
    for k in range(ticks):
        b.set_sample(imu, (7 * k, -7 * k))
        i0 = m.icount
        b.run_tick()
        whole.append(m.icount - i0)
        control.append(bool(b.fa.out_bytes()[b.fa.out_mem["control_ran"]]))
    per = st["per"][-len(control):]
    fus = [p for p, c in zip(per, control) if not c]
    ctl = [p for p, c in zip(per, control) if c]
    wf = [w for w, c in zip(whole, control) if not c]
    wc = [w for w, c in zip(whole, control) if c]
    return {
        "method": "board twin (unicorn), build/k64f/firmware.elf unchanged, polls executed; "
                  "instructions counted per translated block; one instruction = one cycle",
        "boot_to_first_tick_s": round(boot_s, 4),
        "fusion_tick_instructions": {"mean": round(float(np.mean(fus)), 1), "max": int(max(fus)),
                                     "ticks": len(fus)},
        "control_tick_instructions": {"mean": round(float(np.mean(ctl)), 1), "max": int(max(ctl)),
                                      "ticks": len(ctl)},
        "whole_fusion_tick_instructions": round(float(np.mean(wf)), 1),
        "whole_control_tick_instructions": round(float(np.mean(wc)), 1),
        "core_hz": m.core_hz,
        "wall_s": round(time.perf_counter() - t_wall, 2),
    }
