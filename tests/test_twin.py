"""The FRDM-K64F flash image itself (build/k64f/firmware.elf, unchanged) on the board twin
(host/twin): boot, clocks, sensor set-up, encoders, Roboteq, HC-06 link, the closed loop bit for
bit against the host core, the image defects of issue #9 and fault injection.

Expected register values come from the datasheets and the reference manual (tables restated
here), not from the firmware. Skips when unicorn/pyelftools or the image are missing."""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.firmware_helpers import make as make_in_checkout  # noqa: E402

pytest.importorskip("unicorn")
pytest.importorskip("elftools")

ROOT = Path(__file__).resolve().parents[1]
# TWIN_ELF=path runs these tests on another image (e.g. an older build, to see a defect fail)
ELF = Path(os.environ.get("TWIN_ELF") or ROOT / "build" / "k64f" / "firmware.elf")
pytestmark = [pytest.mark.twin,
              pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None and not ELF.exists(),
                                 reason="no K64F image and no arm-none-eabi-gcc to build it")]

APP_RUNNING = 1
F_DEADLINE, F_IMU, F_MOTOR = 1 << 2, 1 << 3, 1 << 5


@pytest.fixture(scope="module", autouse=True)
def image():
    if shutil.which("arm-none-eabi-gcc") and not os.environ.get("TWIN_ELF"):
        p = make_in_checkout("flash-ready")
        assert p.returncode == 0, p.stdout + p.stderr
    assert ELF.exists()


def toml():
    from codegen.tomlcompat import tomllib
    with open(ROOT / "codegen" / "robot.toml", "rb") as fh:
        return tomllib.load(fh)


def new_board(**kw):
    from host.twin.board import Board
    return Board(ELF, **kw)


@pytest.fixture(scope="module")
def booted():
    b = new_board()
    b.boot_s = b.boot()
    return b


_RNG = np.random.default_rng(20)
_CREEP = [0]


def rest():
    """A robot at rest, level, heading 0, as a live sensor reads it: a few LSB of noise (a
    bit-constant sample is a stuck sensor to the health monitor, firmware/core/src/health.c)."""
    from host.twin.board import REST_IMU
    return np.array(REST_IMU) + _RNG.normal(0.0, 1.0, 9) * np.array([2.5e-3] * 3 + [0.01] * 3
                                                                      + [0.5] * 3)


def creep():
    """Encoder counts of wheels that turn slowly (commanded wheels that never count are a
    stalled or unplugged encoder to the health monitor)."""
    _CREEP[0] += 2
    return (_CREEP[0], _CREEP[0])


def run_ticks(b, n, imu=None, enc=None):
    for _ in range(n):
        b.set_sample(rest() if imu is None else imu, (0, 0) if enc is None else enc)
        b.run_tick()


def running_app(**kw):
    """A TwinApp configured for the square, started, after a few running ticks."""
    from host.core import params
    from host.twin.app import TwinApp
    ps = params.load(None, controller="lqr", feedback="agm", trajectory="square")
    app = TwinApp(ps, board=new_board(**kw))
    app.start()
    for _ in range(6):
        app.step(rest(), creep())
    assert app.board.fa.app_state() == APP_RUNNING
    return app


def motor_lines_after(b, t):
    return [txt for (tt, txt, _) in b.roboteq.lines if tt > t and txt.startswith("!")]


# ------------------------------------------------------------------------ boot and clocks
def test_boot_reaches_the_main_loop_with_fpu_and_watchdog_handled(booted):
    b = booted
    assert b.main_reached_s is not None and b.ticks() >= 1
    assert b.fpu_on_at_main, "CPACR CP10/CP11 not enabled before main()"
    # the WDOG stays on (issue 20): boot time-out, then the run time-out once the loop runs
    # (tests/test_mcu_watchdog.py checks the values, the refreshes and the reset)
    assert b.wdog.enabled, "WDOG disabled"
    assert [off for off, _ in b.wdog.writes_done] == [0x04, 0x06, 0x16, 0x00] * 2
    assert b.m.violations == [] and b.m.resets == []
    assert b.boot_s < 2.0, f"first tick at {b.boot_s:.3f} s"


def test_the_bindings_public_calls_run_the_image_the_same_way(monkeypatch):
    """host/twin/machine.py reads registers and hooks blocks through the unicorn binding's
    ctypes library; where its internals differ it falls back to the public calls. Forced onto
    that path, a board boots to the same instruction count and state, through the same
    exception entries and returns."""
    from host.twin import machine

    fast = new_board()
    fast.boot()
    monkeypatch.setattr(machine, "_raw", lambda uc: None)
    b = new_board()
    b.boot()
    assert b.m._reg == b.m.uc.reg_read and fast.m._reg != fast.m.uc.reg_read
    assert b.m.violations == [] and b.m.stats.exceptions > 0
    assert (b.main_reached_s, b.ticks(), b.m.icount, b.m.stats.exceptions, b.m.now_s()) == \
        (fast.main_reached_s, fast.ticks(), fast.m.icount, fast.m.stats.exceptions, fast.m.now_s())


def test_clock_ends_in_pee_at_120_mhz_with_the_documented_dividers(booted):
    b = booted
    # RM 25.4.1.1: FEI -> FBE -> PBE -> PEE, each step a legal transition
    assert b.mcg.history == ["FEI", "FBE", "PBE", "PEE"]
    s = b.mcg.r[0x6]
    assert (s >> 2) & 3 == 3 and s & 0x20 and s & 0x40      # CLKST = PLL, PLLST, LOCK0
    # 50 MHz / (PRDIV0 + 1) * (VDIV0 + 24) = 120 MHz; PLL reference 2..4 MHz
    assert b.mcg.pll_hz() == pytest.approx(120e6)
    assert 2e6 <= 50e6 / ((b.mcg.r[0x4] & 0x1F) + 1) <= 4e6
    # hardware-notes 2 / data sheet limits: core 120, bus 60, FlexBus 40, flash 24 MHz
    assert b.sim.dividers() == (1, 2, 3, 5)
    c = b.sim.clocks
    assert (c["core"], c["bus"], c["flexbus"], c["flash"]) == pytest.approx((120e6, 60e6, 40e6, 24e6))
    assert b.m.core_hz == 120e6 and b.m.bus_hz == 60e6


def test_fll_reference_in_range_and_mcg_c2_read_modify_write(booted):
    """Defect: FRDIV = 5 gives 50 MHz / 1024 = 48.8 kHz (RM 25.3.1), outside the FLL's
    31.25-39.0625 kHz; MCG_C2 was written whole, clearing LOCRE0 (reset value 1)."""
    b = booted
    frdiv = (b.mcg.r[0x0] >> 3) & 7
    ref = 50e6 / (32, 64, 128, 256, 512, 1024, 1280, 1536)[frdiv]
    assert 31.25e3 <= ref <= 39.0625e3
    assert b.mcg.r[0x1] & 0x80, "LOCRE0 cleared: MCG_C2 written whole"
    assert (b.mcg.r[0x1] >> 4) & 3 == 2 and not b.mcg.r[0x1] & 0x04    # RANGE0 = 2, EREFS0 = 0


def test_missing_reference_falls_back_to_fei():
    """Defect: with no clock on EXTAL0 the image left C1 with IREFS = 0 (FLL on the missing
    clock). It must program FEI again (IREFS = 1, CLKS = 0) and run at 20.97 MHz, with the UART
    and PIT rates derived from that."""
    b = new_board(ext_ref_hz=None)
    b.boot(timeout_s=15.0)
    c1, s = b.mcg.r[0x0], b.mcg.r[0x6]
    assert c1 & 0x04 and c1 >> 6 == 0, f"MCG_C1 = 0x{c1:02X}: not FEI"
    assert s & 0x10 and (s >> 2) & 3 == 0
    assert b.m.core_hz == pytest.approx(20971520.0)
    assert b.uart3.baud() == pytest.approx(115200, rel=0.02)
    assert b.uart4.baud() == pytest.approx(115200, rel=0.02)


def test_pll_without_lock_returns_to_fei_with_the_err007993_workaround():
    """Defect: on a LOCK0 time-out the image stayed in PBE. Back to FEI it must go PBE -> FBE
    -> FEI, toggling C4[DRST_DRS] around the external -> internal switch (ERR007993) and
    restoring it (else the FLL runs at 1280 x 32 kHz)."""
    b = new_board(pll_locks=False)
    b.boot(timeout_s=15.0)
    assert b.mcg.mode == "FEI", b.mcg.history
    assert b.mcg.errata_ok, b.m.violations
    assert b.m.core_hz == pytest.approx(20971520.0)


# ------------------------------------------------------------------------ sensors
def test_sensor_configuration_registers_match_the_datasheets(booted):
    b = booted
    board = toml()["board"]
    # FXOS8700CQ data sheet: XYZ_DATA_CFG FS 0/1/2 = +-2/4/8 g; hybrid-mode ODR per DR code
    fs = {2: 0, 4: 1, 8: 2}[board["accel_range_g"]]
    hybrid_odr = [400.0, 200.0, 100.0, 50.0, 25.0, 6.25, 3.125, 0.7813]
    dr = hybrid_odr.index(50.0)
    lnoise = 0x04 if board["accel_range_g"] <= 4 else 0
    assert b.fxos.regs[0x0E] & 3 == fs
    assert b.fxos.regs[0x2A] == (dr << 3) | lnoise | 0x01
    assert b.fxos.regs[0x5B] & 3 == 3                   # M_HMS = 11: hybrid
    assert b.fxos.regs[0x5C] & 0x20                     # HYB_AUTOINC_MODE
    # FXAS21002C data sheet: CTRL_REG0 FS 0..3 = 2000/1000/500/250 dps; CTRL_REG1 DR, MODE
    gfs = [2000, 1000, 500, 250].index(board["gyro_range_dps"])
    gdr = [800.0, 400.0, 200.0, 100.0, 50.0, 25.0, 12.5].index(50.0)
    assert b.fxas.regs[0x0D] & 3 == gfs
    assert b.fxas.regs[0x13] == (gdr << 2) | 0x02
    assert b.fxos.violations == [] and b.fxas.violations == []


def test_each_tick_reads_13_plus_7_bytes_at_the_i2c_rate(booted):
    b = booted
    n1, n2 = len(b.fxos.bursts), len(b.fxas.bursts)
    run_ticks(b, 5)
    t1, t2 = b.fxos.bursts[n1:], b.fxas.bursts[n2:]
    assert set(t1) == {(0x00, 13)} and len(t1) in (5, 6)     # one burst per tick
    assert set(t2) == {(0x00, 7)} and len(t2) == len(t1)
    # RM 51.4.1.10: SCL = bus / (mul x divider); at most the 400 kHz of both sensors
    assert 300e3 <= b.i2c1.scl_hz() <= 400e3


def test_sensor_samples_reach_the_core_as_the_datasheet_formats_quantise_them(booted):
    b = booted
    imu = np.array([0.1, -0.2, 0.3, 1.0, -2.0, 9.5, 25.0, -12.0, -40.0])
    run_ticks(b, 2, imu=imu)
    got = b.fa.imu()
    g_lsb = 500 / 32000.0 * math.pi / 180.0       # 15.625 mdps/LSB at 500 dps
    a_lsb = 2 / 8192.0 * 9.80665                  # 0.244 mg/LSB at 2 g (14-bit)
    np.testing.assert_allclose(got[0:3], np.round(imu[0:3] / g_lsb) * g_lsb, rtol=1e-5)
    np.testing.assert_allclose(got[3:6], np.round(imu[3:6] / a_lsb) * a_lsb, rtol=1e-5)
    np.testing.assert_allclose(got[6:9], np.round(imu[6:9] / 0.1) * 0.1, rtol=1e-5)


# ------------------------------------------------------------------------ encoders
def test_both_encoders_count_a_known_wheel_turn_in_both_directions():
    """Defect: PTB18/PTB19 (FTM2 QD) had no pull-ups: open-collector outputs float."""
    b = new_board()
    b.boot()
    rob = toml()["robot"]
    cpr = rob["encoder_ppr"] * rob["encoder_quadrature"]
    for target in ((cpr, -cpr), (-cpr, 2 * cpr), (0, 0)):
        for _ in range(3):                     # one turn over 3 ticks: ~2 rev/s
            b.set_sample(rest(), target)
            b.run_tick()
        run_ticks(b, 5, enc=target)
        assert b.fa.enc() == target
    assert b.ports[1].pull_up(18) and b.ports[1].pull_up(19)
    assert b.global_i32("g_enc_errors") == 0 and b.m.violations == []



def test_a_sample_just_before_a_tick_never_puts_two_edges_of_a_wheel_at_one_instant():
    """Defect (issue 20, loop-hang): a sample set less than 600 us before the image's next tick
    (the booting image's samples are not aligned with its timer) put all of a wheel's edges at
    one instant; the left wheel's software decoder saw A and B change together and counted an
    error (ENCODER) on a healthy encoder. The edges now go before the tick after, apart."""
    b = new_board()
    b.boot()
    run_ticks(b, 2)
    b.run_for(b.next_tick_s() - 200e-6 - b.m.now_s())
    now = b.m.now_s()
    target = (42, 42)                 # 42 edges: 2 Gray steps net, both phases if at once
    b.set_sample(rest(), target)
    for wheel in (0, 1):
        times = [t for t, kind, pl in b.stim.events if kind == "enc" and pl[0] == wheel]
        assert len(times) == 42 and times[0] > now and min(np.diff(times)) > 100e-6
    run_ticks(b, 3, enc=target)
    assert b.fa.enc() == target
    assert b.global_i32("g_enc_errors") == 0 and b.m.violations == []
    with pytest.raises(ValueError, match="one instant"):
        b.move_encoders(b.enc_raw[0], b.enc_raw[1] + 2, now + 1.0, now + 1.0)

# ------------------------------------------------------------------------ Roboteq, HC-06
def test_roboteq_set_up_and_well_formed_commands_every_tick_changing_at_10_hz():
    app = running_app()
    b = app.board
    lines = [t for (_, t, _) in b.roboteq.lines]
    # the motors to zero first thing after a reset, then the set-up (issue 20)
    assert lines[:6] == ["!G 1 0", "!G 2 0", "^ECHOF 1", "^RWD 200", "^MMOD 1 1", "^MMOD 2 1"]
    t0 = b.m.now_s()
    for k in range(20):
        app.step(rest(), (k * 20, k * 22))
    got = [(tt, txt) for (tt, txt, rep) in b.roboteq.lines if tt > t0]
    motion = [(tt, txt) for tt, txt in got if txt.startswith("!")]
    assert all(re.fullmatch(r"!G [12] -?\d{1,4}", txt) for _, txt in motion)
    assert all(rep == "+" for (tt, txt, rep) in b.roboteq.lines if tt > t0 and txt[0] == "!")
    status = [(txt, rep) for (tt, txt, rep) in b.roboteq.lines if tt > t0 and txt[0] in "?~"]
    assert status[:5] == [("?FF", "FF=0"), ("?FS", "FS=1"), ("~ECHOF", "ECHOF=1"),
                          ("~MMOD", "MMOD=1:1"), ("~RWD", "RWD=200")]   # every status poll
    assert len(motion) == 2 * 20                       # both channels, every 50 Hz tick
    vals = [(tt, txt) for tt, txt in motion if txt.startswith("!G 1")]
    changes = [tt for (t1, a), (tt, c) in zip(vals, vals[1:]) if a != c]
    assert changes, "the controller never changed the command"
    assert all(t2 - t1 > 0.09 for t1, t2 in zip(changes, changes[1:]))   # 10 Hz control


def test_roboteq_without_encoder_feedback_latches_a_motor_fault():
    """Defect: closed-loop speed (^MMOD 1) was set without checking the driver's encoder set-up;
    the image must query it and latch a motor fault when it cannot work."""
    from host.twin.board import Board
    b = Board(ELF)
    b.roboteq.emod = [0, 0]
    b.boot()
    assert b.global_i32("k64f_motor_check") == 0
    assert b.fa.app_faults() & F_MOTOR
    run_ticks(b, 2)
    assert motor_lines_after(b, b.m.now_s() - 0.04)[-2:] == ["!G 1 0", "!G 2 0"]


def test_link_handshake_through_the_hc06(booted):
    from host.link.link import Link
    from host.twin.app import TwinPort
    link = Link(url="twin", port=TwinPort(booted))
    h = link.hello()
    assert h.name == "HELLO"
    assert link.command("STOP")["status"] == 0


def test_hc06_name_is_not_rewritten_at_every_boot(booted):
    """Defect: AT+NAME (a flash write in the module) went out at every boot."""
    assert [c for _, c in booted.hc06.commands] == ["AT"]
    assert booted.hc06.flash_writes == 0


def test_factory_hc06_is_reprogrammed_once():
    b = new_board(hc06_baud=9600, hc06_name="linvor")
    b.boot(timeout_s=15.0)
    cmds = [c for _, c in b.hc06.commands]
    assert cmds[-3:] == ["AT+BAUD8", "AT", "AT+NAMENWMR"]
    assert b.hc06.baud == 115200 and b.hc06.bt_name == "NWMR"


def test_boot_without_hc06_is_bounded():
    """Defect: with no module the probe blocked the boot for 2 x 1.5 s."""
    b = new_board(hc06_present=False)
    t = b.boot(timeout_s=15.0)
    assert t < 2.6, f"first tick at {t:.2f} s with no HC-06"


# ------------------------------------------------------------------------ I2C defects
def test_no_address_lost_after_a_repeated_start(booted):
    """Defect: D was written right after RSTA (the SDK waits): the twin loses that byte."""
    assert not any("after RSTA" in v for v in booted.m.violations)
    assert booted.fa.app_faults() & F_IMU == 0
    assert booted.global_i32("g_imu_ok") & 0xFF == 1


def test_bus_recovery_frees_a_sensor_holding_sda_low():
    """Defect: i2c_reset only toggled IICEN; with SDA held low every START lost arbitration."""
    b = new_board(sda_stuck=True)
    b.boot()
    assert not b.bus1.sda_stuck
    assert b.scl_edges[1] >= 9
    assert b.fa.app_faults() & F_IMU == 0


def test_imu_found_on_the_other_bus_and_reported():
    """Defect: with the shield's J6/J7 in the other position the default build saw no IMU."""
    b = new_board(imu_bus=0)
    b.boot()
    assert b.global_i32("k64f_imu_bus") == 0
    assert b.fa.app_faults() & F_IMU == 0


def test_ring_publishes_head_after_the_byte(booted):
    """The receive ring must store the byte before it publishes head (compiler barrier):
    checked on the write order the image performs for each byte the HC-06 delivers."""
    from unicorn import UC_HOOK_MEM_WRITE
    from host.twin.layout import struct_layout
    m = booted.m
    ring = m.sym("g_link_rx")
    _, um = struct_layout(m.elf_path, "k64f_uart_t")
    _, rm = struct_layout(m.elf_path, "ringbuf_t")
    head = m.sym("g_link_uart") + um["rx"] + rm["head"]
    order = []
    h1 = m.uc.hook_add(UC_HOOK_MEM_WRITE, lambda *a: order.append("byte"), begin=ring,
                       end=ring + 511)
    h2 = m.uc.hook_add(UC_HOOK_MEM_WRITE, lambda *a: order.append("head"), begin=head,
                       end=head + 1)
    m.uc.ctl_flush_tb()
    booted.hc06.connected = True
    booted.hc06.host_send(b"\x00\x01\x02\x03")
    booted.run_for(0.01)
    m.uc.hook_del(h1)
    m.uc.hook_del(h2)
    assert order == ["byte", "head"] * 4


class _OneIrq:
    """The NVIC interface Machine uses, with one interrupt (exception 16 + 5) pending on demand."""
    EXC = 16 + 5

    def __init__(self):
        self.pending = False
        self.active = False

    def pending_exception(self, current_priority, primask):
        return self.EXC if self.pending and not self.active and not primask else None

    def any_pending_enabled(self):
        return self.pending

    def exc_priority(self, exc):
        return 0

    def activate(self, exc):
        self.pending, self.active = False, True

    def deactivate(self, exc):
        self.active = False


def test_an_interrupt_inside_an_it_block_keeps_the_it_state():
    """ARMv7-M ARM B1.5.6/B1.5.8: an exception taken inside an IT block stacks EPSR.IT in the
    xPSR, runs the handler outside the block, and the return resumes the block's remaining
    instructions under its condition. The block straddles a 4 KB page, where unicorn ends a
    translation block, so the twin stops (and takes the interrupt) right after the IT."""
    from host.twin.machine import Machine
    from unicorn import arm_const
    m = Machine(ELF)
    code = 0x20001000 - 6                # movs, cmp, itttt eq | page boundary | addeq x4 ...
    # movs r0,#0; cmp r0,#1 (Z=0, EQ false); itttt eq; addeq r1,#1 (x4); adds r2,#1; b .
    snippet = bytes.fromhex("0020 0128 01bf 0131 0131 0131 0131 0132 fee7".replace(" ", ""))
    # the handler: cmp r0,r0 (Z=1); movs r4,#7 (r4: not in the stacked frame); bx lr
    handler = code + 0x40
    m.uc.mem_write(code, snippet)
    m.uc.mem_write(handler, bytes.fromhex("8042 0724 7047"))
    m.uc.mem_write(4 * _OneIrq.EXC, (handler | 1).to_bytes(4, "little"))
    for r in (arm_const.UC_ARM_REG_R1, arm_const.UC_ARM_REG_R2, arm_const.UC_ARM_REG_R4):
        m.uc.reg_write(r, 0)
    m.pc = code | 1
    m.run_until(lambda: False, 5.5 / m.core_hz)     # stops at the block after the boundary
    assert m.pc & ~1 == 0x20001000 and m.uc.reg_read(arm_const.UC_ARM_REG_XPSR) & 0x0600FC00
    m.nvic = nvic = _OneIrq()
    nvic.pending = True
    m.run_until(lambda: m.stats.exceptions == 1 and not nvic.active and m.pc & ~1 == code + 16,
                m.now_s() + 200 / m.core_hz)
    assert m.stats.exceptions == 1 and not nvic.active
    assert m.uc.reg_read(arm_const.UC_ARM_REG_R4) == 7       # the handler ran unconditionally
    assert m.uc.reg_read(arm_const.UC_ARM_REG_R1) == 0       # the rest of the block stayed skipped
    assert m.uc.reg_read(arm_const.UC_ARM_REG_R2) == 1


def test_only_a_polling_loop_skips_time():
    """The twin jumps to the next event when code re-reads a register in a loop (a poll), never
    when straight-line code reads one twice (a read-modify-write: skipping there jumps time
    over code that is not waiting, and a UART byte waiting for that code overruns)."""
    from host.twin.machine import Machine
    from host.twin.periph.base import Periph
    from unicorn import arm_const

    class Flag(Periph):                  # bit 7 of its register sets at t_ready
        name = "flag"

        def __init__(self, t_ready):
            super().__init__(0x40080000)
            self.t_ready = t_ready

        def read(self, off, size):
            return 0x80 if self.now_s() >= self.t_ready else 0

        def next_event_s(self):
            return self.t_ready if self.now_s() < self.t_ready else None

    m = Machine(ELF)
    flag = Flag(50e-6)
    m.attach(flag)
    code = 0x20002000
    # movw/movt r0,#0x40080000; ldrb r1,[r0]; ldrb r2,[r0]; b . |
    # code+0xE: 1: ldrb r1,[r0]; tst r1,#0x80; beq 1b; adds r4,#1; b .
    m.uc.mem_write(code, bytes.fromhex("40f20000c4f2080001780278fee7017811f0800ffbd00134fee7"))
    m.uc.reg_write(arm_const.UC_ARM_REG_R4, 0)
    m.pc = code | 1
    m.run_until(lambda: False, 200 / m.core_hz)
    assert m.stats.skipped_cycles == 0 and m.now_s() < flag.t_ready
    m.pc = (code + 0xE) | 1
    assert m.run_until(lambda: m.uc.reg_read(arm_const.UC_ARM_REG_R4) == 1, 2 * flag.t_ready)
    assert m.stats.skipped_cycles > 0 and m.now_s() >= flag.t_ready


# ------------------------------------------------------------------------ closed loop
def test_core_on_the_twin_equals_the_host_core_bit_for_bit():
    from host.sim import config
    from host.sim import runner
    from host.twin.app import TwinApp
    from host.core import params
    cfg = config.load(None)
    res = runner.simulate(cfg, "square", "lqr", "agm")
    ps = params.load(cfg.path, controller="lqr", feedback="agm", trajectory="square")
    ref0 = np.asarray(cfg.trajectory("square").start, float)
    app = TwinApp(ps, pose0=ref0, board=new_board())
    app.start()
    for k in range(150):
        app.step(res.imu[k], res.enc[k])
    twin = np.array(app.core_rec, dtype=app.dtype)
    host = app.replay_on_host(pose0=ref0)
    assert (twin["state"] == APP_RUNNING).sum() >= 140
    for name in twin.dtype.names:
        a, h = np.ascontiguousarray(twin[name]), np.ascontiguousarray(host[name])
        assert a.tobytes() == h.tobytes(), name
    # and the core's output really moved (a stuck twin would also be "identical")
    assert np.ptp(twin["pose_ref"][:, 0]) > 0.1 and np.any(twin["wheel_rad_s"] != 0)


def test_twin_cli_prints_the_simulate_json_keys(tmp_path):
    import json
    import sys
    p = subprocess.run([sys.executable, "-m", "host", "twin", "--feedback", "truth", "--json"],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "truth" in p.stderr


# ------------------------------------------------------------------------ fault injection
def _ends_stopped_with(app, bit, ticks=30):
    b = app.board
    t = b.m.now_s()
    for _ in range(ticks):
        app.step(rest(), creep())
    assert b.fa.app_faults() & bit, hex(b.fa.app_faults())
    assert motor_lines_after(b, b.m.now_s() - 0.03)[-2:] == ["!G 1 0", "!G 2 0"]
    return t


@pytest.mark.parametrize("fault", ["nack", "whoami"])
def test_sensor_nack_or_wrong_who_am_i_at_boot_latches_an_imu_fault(fault):
    from host.twin.board import Board
    b = Board(ELF)
    if fault == "nack":
        b.fxas.fault_nack = True
    else:
        b.fxos.who_override = 0x5A
    b.boot()
    assert b.fa.app_faults() & F_IMU
    run_ticks(b, 2)
    assert motor_lines_after(b, b.m.now_s() - 0.03)[-2:] == ["!G 1 0", "!G 2 0"]


def test_sensor_stops_answering_mid_run():
    app = running_app()
    app.board.fxos.dead_after_s = app.board.m.now_s()
    _ends_stopped_with(app, F_IMU)


def test_roboteq_stops_replying_mid_run():
    app = running_app()
    app.board.roboteq.silent = True
    _ends_stopped_with(app, F_MOTOR)


def test_garbage_from_the_roboteq_mid_run():
    app = running_app()
    r = app.board.roboteq
    orig = r._send
    r._send = lambda data, t: orig(bytes((x * 7 + 3) & 0xFF for x in data), t)
    _ends_stopped_with(app, F_MOTOR)


def test_garbage_on_the_host_link_is_survived():
    app = running_app()
    b = app.board
    rng = np.random.default_rng(3)
    b.hc06.host_send(bytes(rng.integers(1, 256, 300, dtype=np.uint8)))
    for _ in range(10):
        app.step(rest(), creep())
    assert b.fa.app_state() == APP_RUNNING          # garbage is dropped, the loop goes on
    h = app.link.hello()
    assert h.name == "HELLO"


def test_pit_overrun_latches_a_deadline_fault():
    app = running_app()
    b = app.board
    from unicorn import UC_HOOK_CODE
    # one tick's processing (fw_app_process) is held up for 17 ms: longer than
    # board.deadline_us (18 ms with the tick's own work). Two periods (45 ms) would be longer
    # than the WDOG time-out (board.mcu_watchdog_ms, 40 ms) and reset the MCU instead:
    # tests/test_mcu_faults.py
    addr = b.m.sym("fw_app_process") & ~1
    done = []

    def stall(uc, address, size, data):
        if not done:
            done.append(1)
            b.m.cycles_skipped += int(0.017 * b.m.core_hz)
    b.m.uc.hook_add(UC_HOOK_CODE, stall, begin=addr, end=addr)
    b.m.uc.ctl_flush_tb()           # hooks apply to code translated from now on
    _ends_stopped_with(app, F_DEADLINE, ticks=10)
    assert b.fa.app_faults() & F_IMU == 0


# ------------------------------------------------------------------------ the models refuse
def test_access_to_an_ungated_peripheral_faults():
    from host.twin.machine import TwinFault
    b = new_board()
    b.boot()
    b.sim.regs["SCGC4"] &= ~(1 << 13)              # UART3 clock gate off under the image
    with pytest.raises(TwinFault, match="UART3.*clock gate off"):
        run_ticks(b, 3)


def test_illegal_mcg_transition_is_refused():
    b = new_board(strict=False)
    b.boot()
    assert b.mcg.mode == "PEE"
    c6 = b.mcg.r[0x5]
    b.mcg.write(0x5, 1, c6 & ~0x40)                # PLLS = 0 in PEE: PEE -> FEE, not in RM 25.4.1.1
    assert b.mcg.r[0x5] == c6 and b.mcg.mode == "PEE"
    assert any("illegal mode transition PEE -> FEE" in v for v in b.m.violations)


def test_a_wrong_uart_divider_garbles_the_bytes():
    """SBR 32 -> 33 at 60 MHz (3 % slow): the Roboteq cannot read the commands."""
    b = new_board()
    b.boot()
    b.uart3.r[0x1] = (b.uart3.r[0x1] + 1) & 0xFF  # SBR 32 -> 33 (BRFA kept): ~3 % slow
    ratio = b.uart3.baud() / 115200
    assert abs(ratio - 1) > 0.03
    n0 = b.roboteq.motion_lines
    t0 = b.m.now_s()
    run_ticks(b, 3)
    assert b.roboteq.motion_lines == n0
    sent = bytes(x for t, x in b.uart3.tx_log if t > t0)
    assert len(sent) >= 3 * 14 and b"!G 1 0" not in sent


def test_host_link_drop_latches_a_link_fault():
    """Set the link time-out to 1 s in the image's RAM (as a debugger would; the default is
    board.link_timeout_ms) and let the host go silent while running (no HEARTBEAT)."""
    import struct
    from host.twin.layout import struct_layout
    F_LINK = 1 << 6
    app = running_app()
    b = app.board
    _, cm = struct_layout(b.m.elf_path, "fw_app_cfg_t")
    addr = b.fa.base + b.fa.mem["cfg"] + cm["link_timeout_ms"]
    b.m.uc.mem_write(addr, struct.pack("<I", 1000))
    app.keepalive = False
    for _ in range(10):                     # 0.3 s since the last frame: still fine
        app.step(rest(), creep())
    assert b.fa.app_faults() & F_LINK == 0
    _ends_stopped_with(app, F_LINK, ticks=45)


def test_serve_puts_the_hc06_on_a_socket_for_the_host_tools():
    """`twin --serve PORT`: host/link talks to the image over socket:// as to the robot."""
    import sys
    import time
    from host.link.link import Link
    from host.link.pil import free_port
    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "host", "twin", "--serve", str(port),
                          "--duration", "30", "--elf", str(ELF)], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()
        assert f"socket://127.0.0.1:{port}" in line, line
        deadline = time.monotonic() + 20
        link = None
        while link is None and time.monotonic() < deadline:
            try:
                link = Link(f"socket://127.0.0.1:{port}", hello_timeout_s=10.0)
            except Exception:        # noqa: BLE001 - not listening yet
                time.sleep(0.2)
        assert link is not None
        h = link.hello(timeout_s=10.0)
        assert h.name == "HELLO"
        assert link.command("STOP")["status"] == 0
        link.close()
    finally:
        p.terminate()
        p.wait(timeout=10)
