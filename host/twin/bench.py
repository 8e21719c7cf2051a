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
    core = {"t0": None, "ret": None, "per": []}

    def core_entry(uc, address, size, data):
        core["t0"] = m.icount
        if core["ret"] is None:
            core["ret"] = uc.reg_read(__import__("unicorn").arm_const.UC_ARM_REG_LR) & ~1
            uc.hook_add(UC_HOOK_CODE, core_ret, begin=core["ret"], end=core["ret"])
            uc.ctl_flush_tb()

    def core_ret(uc, address, size, data):
        if core["t0"] is not None:
            core["per"].append(m.icount - core["t0"])
            core["t0"] = None
    a = m.sym("app_step") & ~1
    m.uc.hook_add(UC_HOOK_CODE, core_entry, begin=a, end=a)
    m.uc.ctl_flush_tb()
    whole, control, busc, telem = [], [], [], []
    imu = np.array(REST_IMU)
    for k in range(ticks):
        b.set_sample(imu, (7 * k, -7 * k))
        i0 = m.icount
        n0 = b.i2c1.bytes_done + b.i2c0.bytes_done
        s0 = b.fa.u32(b.fa.mem["seq"])
        b.run_tick()
        telem.append(b.fa.u32(b.fa.mem["seq"]) != s0)
        whole.append(m.icount - i0)
        # the bus time of the tick's I2C bytes (9 SCL periods each), which the image polls away
        busc.append((b.i2c1.bytes_done + b.i2c0.bytes_done - n0) * 9.0 / b.i2c1.scl_hz() * m.core_hz)
        control.append(bool(b.fa.out_bytes()[b.fa.out_mem["control_ran"]]))
    per = st["per"][-len(control):]
    # three kinds of tick: fusion only, control (fusion + odometry + controller), and the
    # 10 Hz telemetry frame, which falls on a fusion tick here
    fus = [p for p, c, t in zip(per, control, telem) if not c and not t]
    ctl = [p for p, c, t in zip(per, control, telem) if c and not t]
    tel = [p for p, t in zip(per, telem) if t]
    cp = core["per"][-len(control):]
    cf = [p for p, c in zip(cp, control) if not c]
    cc = [p for p, c in zip(cp, control) if c]
    wf = [w for w, c in zip(whole, control) if not c]
    wc = [w for w, c in zip(whole, control) if c]
    return {
        "method": "board twin (unicorn), build/k64f/firmware.elf unchanged, polls executed; "
                  "instructions counted per translated block; one instruction = one cycle; robot at rest "
                  "(core IDLE), encoders moving 7 counts per tick",
        "boot_to_first_tick_s": round(boot_s, 4),
        "fusion_tick_instructions": {"mean": round(float(np.mean(fus)), 1), "max": int(max(fus)),
                                     "ticks": len(fus)},
        "control_tick_instructions": {"mean": round(float(np.mean(ctl)), 1), "max": int(max(ctl)),
                                      "ticks": len(ctl)},
        "telemetry_tick_instructions": {"mean": round(float(np.mean(tel)), 1) if tel else None,
                                        "ticks": len(tel)},
        "i2c_bus_cycles_per_tick": round(float(np.mean(busc)), 1),
        "app_step_fusion_instructions": round(float(np.mean(cf)), 1),
        "app_step_control_instructions": round(float(np.mean(cc)), 1),
        "whole_fusion_tick_instructions": round(float(np.mean(wf)), 1),
        "whole_control_tick_instructions": round(float(np.mean(wc)), 1),
        "core_hz": m.core_hz,
        "wall_s": round(time.perf_counter() - t_wall, 2),
    }
