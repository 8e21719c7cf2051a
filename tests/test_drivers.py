"""Portable firmware drivers on the host, behind fake buses: FXOS8700CQ, FXAS21002C, Roboteq
formatting/parsing, HC-06 set-up, the UART ring buffer and the encoder counting. References:
the datasheet facts of hardware-notes 4-7 and numpy."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.firmware_helpers.fakes import FakeHC06, FakeI2C, ffi, lib

FXOS, FXAS = 0x1E, 0x20


def be(v):
    v &= 0xFFFF
    return [v >> 8, v & 0xFF]


def fxos_bus(who=0xC7):
    bus = FakeI2C()
    regs = bus.add(FXOS, 0x0D, who)
    bus.hybrid_jump.add(FXOS)
    return bus, regs


# ------------------------------------------------------------------- FXOS8700CQ
def test_fxos_init_configures_in_standby_then_activates():
    bus, regs = fxos_bus()
    dev = ffi.new("fxos8700_t *")
    assert lib.fxos8700_init(dev, bus.bus, FXOS, 2) == lib.FXOS8700_OK
    ctrl1 = [(r, v) for a, r, v in bus.writes if r == 0x2A]
    assert ctrl1[0] == (0x2A, 0x00)                 # standby before anything else changes
    assert bus.writes[0] == (FXOS, 0x2A, 0x00)
    assert ctrl1[-1] == (0x2A, 0x1D)                # DR=3 (hybrid 50 Hz) | LNOISE | ACTIVE
    assert regs[0x5B] == 0x1F and regs[0x5C] == 0x20 and regs[0x0E] == 0x00


def test_fxos_8g_has_no_low_noise_bit():
    bus, regs = fxos_bus()
    dev = ffi.new("fxos8700_t *")
    assert lib.fxos8700_init(dev, bus.bus, FXOS, 8) == lib.FXOS8700_OK
    assert regs[0x2A] == 0x19 and regs[0x0E] == 0x02


def test_fxos_wrong_who_am_i_is_rejected_before_any_write():
    bus, _ = fxos_bus(who=0xC6)
    dev = ffi.new("fxos8700_t *")
    assert lib.fxos8700_init(dev, bus.bus, FXOS, 2) == lib.FXOS8700_ERR_WHOAMI
    assert dev.who_am_i == 0xC6 and bus.writes == []


@pytest.mark.parametrize("fault,code", [("nack", "I2C_ERR_NACK"), ("timeout", "I2C_ERR_TIMEOUT")])
def test_fxos_bus_errors(fault, code):
    bus, _ = fxos_bus()
    if fault == "nack":
        bus.nack.add(FXOS)
    else:
        bus.timeout = True
    dev = ffi.new("fxos8700_t *")
    assert lib.fxos8700_init(dev, bus.bus, FXOS, 2) == lib.FXOS8700_ERR_BUS
    assert dev.last_bus_err == getattr(lib, code)
    raw = ffi.new("fxos8700_raw_t *")
    assert lib.fxos8700_read(dev, raw) == lib.FXOS8700_ERR_BUS


def test_fxos_bad_range_is_an_argument_error():
    bus, _ = fxos_bus()
    assert lib.fxos8700_init(ffi.new("fxos8700_t *"), bus.bus, FXOS, 3) == lib.FXOS8700_ERR_ARG


def test_fxos_burst_read_and_conversion_match_the_datasheet_scales():
    rng = np.random.default_rng(4)
    for rng_g in (2, 4, 8):
        bus, regs = fxos_bus()
        dev = ffi.new("fxos8700_t *")
        assert lib.fxos8700_init(dev, bus.bus, FXOS, rng_g) == 0
        acc = rng.integers(-8192, 8192, 3)
        mag = rng.integers(-12000, 12001, 3)
        regs[0x00] = 0x0F
        for i in range(3):
            regs[0x01 + 2 * i: 0x03 + 2 * i] = bytes(be(int(acc[i]) << 2))   # 14-bit left-justified
            regs[0x33 + 2 * i: 0x35 + 2 * i] = bytes(be(int(mag[i])))
        raw = ffi.new("fxos8700_raw_t *")
        assert lib.fxos8700_read(dev, raw) == lib.FXOS8700_OK
        assert list(raw.accel) == list(acc) and list(raw.mag) == list(mag)
        a, m = ffi.new("float[3]"), ffi.new("float[3]")
        lib.fxos8700_convert(raw, rng_g, a, m)
        # 0.244 mg/LSB at 2 g (1/4096 g), doubling with the range; 0.1 uT/LSB
        np.testing.assert_allclose(list(a), acc * (rng_g / 8192.0) * 9.80665, rtol=1e-6)
        np.testing.assert_allclose(list(m), mag * 0.1, rtol=1e-6, atol=1e-6)


def test_fxos_negative_counts_floor_exactly():
    bus, regs = fxos_bus()
    dev = ffi.new("fxos8700_t *")
    lib.fxos8700_init(dev, bus.bus, FXOS, 2)
    regs[0x00] = 0x08
    regs[0x01:0x03] = bytes(be(-1 << 2))
    regs[0x03:0x05] = bytes(be(-8192 << 2))
    raw = ffi.new("fxos8700_raw_t *")
    assert lib.fxos8700_read(dev, raw) == 0
    assert raw.accel[0] == -1 and raw.accel[1] == -8192


def test_fxos_invalid_and_stale_frames():
    bus, regs = fxos_bus()
    dev = ffi.new("fxos8700_t *")
    lib.fxos8700_init(dev, bus.bus, FXOS, 2)
    raw = ffi.new("fxos8700_raw_t *")
    regs[0x00] = 0x00                                 # ZYXDR clear: no new sample
    assert lib.fxos8700_read(dev, raw) == lib.FXOS8700_NOT_READY
    regs[0x00] = 0x08
    regs[0x33:0x35] = bytes(be(0x7FFF))               # beyond +-1200 uT: not a real reading
    assert lib.fxos8700_read(dev, raw) == lib.FXOS8700_ERR_FRAME


# ------------------------------------------------------------------- FXAS21002C
def test_fxas_init_and_conversion():
    for dps, fs in ((250, 3), (500, 2), (1000, 1), (2000, 0)):
        bus = FakeI2C()
        regs = bus.add(FXAS, 0x0C, 0xD7)
        dev = ffi.new("fxas21002_t *")
        assert lib.fxas21002_init(dev, bus.bus, FXAS, dps) == lib.FXAS21002_OK
        assert bus.writes[0] == (FXAS, 0x13, 0x00)   # standby before CTRL_REG0
        assert regs[0x0D] == fs and regs[0x13] == 0x12
        counts = [1000, -32768, 32767]
        regs[0] = 0x08
        for i, c in enumerate(counts):
            regs[1 + 2 * i: 3 + 2 * i] = bytes(be(c))
        raw = ffi.new("fxas21002_raw_t *")
        assert lib.fxas21002_read(dev, raw) == lib.FXAS21002_OK
        g = ffi.new("float[3]")
        lib.fxas21002_convert(raw, dps, g)
        # 62.5 mdps/LSB at 2000 dps, halving with the range
        want = np.array(counts) * (dps / 32000.0) * math.pi / 180.0
        np.testing.assert_allclose(list(g), want, rtol=2e-6)


def test_fxas_rejects_wrong_part_and_reports_stale():
    bus = FakeI2C()
    regs = bus.add(FXAS, 0x0C, 0xD1)                  # FXAS21000
    dev = ffi.new("fxas21002_t *")
    assert lib.fxas21002_init(dev, bus.bus, FXAS, 500) == lib.FXAS21002_ERR_WHOAMI
    regs[0x0C] = 0xD7
    assert lib.fxas21002_init(dev, bus.bus, FXAS, 500) == 0
    regs[0] = 0x00
    assert lib.fxas21002_read(dev, ffi.new("fxas21002_raw_t *")) == lib.FXAS21002_NOT_READY
    bus.nack.add(FXAS)
    assert lib.fxas21002_read(dev, ffi.new("fxas21002_raw_t *")) == lib.FXAS21002_ERR_BUS
    assert dev.last_bus_err == lib.I2C_ERR_NACK


# ------------------------------------------------------------------- Roboteq
def motion(cfg, wr, wl, cap=64):
    buf = ffi.new("char[]", cap)
    n = lib.roboteq_format_motion(cfg, [wr, wl], buf, cap)
    return ffi.string(buf).decode() if n else None


def rcfg(**kw):
    d = {"right_channel": 1, "left_channel": 2, "right_sign": 1, "left_sign": -1,
         "units_per_wheel_rad_s": 100.0, "dual": 0}
    d.update(kw)
    return ffi.new("roboteq_cfg_t *", d)


def test_roboteq_units_round_clip_and_stop_on_nan():
    assert lib.roboteq_units(1.234, 100.0, 1) == 123
    assert lib.roboteq_units(1.235, 100.0, -1) == -124 or lib.roboteq_units(1.235, 100.0, -1) == -123
    assert lib.roboteq_units(50.0, 100.0, 1) == 1000
    assert lib.roboteq_units(-50.0, 100.0, 1) == -1000
    assert lib.roboteq_units(float("nan"), 100.0, 1) == 0
    assert lib.roboteq_units(float("inf"), 100.0, 1) == 0


def test_roboteq_motion_strings():
    assert motion(rcfg(), 1.0, 2.0) == "!G 1 100\r!G 2 -200\r"
    assert motion(rcfg(right_channel=2, left_channel=1), 1.0, 2.0) == "!G 2 100\r!G 1 -200\r"
    assert motion(rcfg(dual=1), 1.0, 2.0) == "!M 100 -200\r"
    assert motion(rcfg(dual=1, right_channel=2, left_channel=1), 1.0, 2.0) == "!M -200 100\r"
    assert motion(rcfg(), 0.0, 0.0) == "!G 1 0\r!G 2 0\r"
    assert motion(rcfg(), 99.0, -99.0) == "!G 1 1000\r!G 2 1000\r"
    assert motion(rcfg(), 1.0, 1.0, cap=10) is None          # does not fit: nothing half-written


def test_roboteq_setup_string():
    buf = ffi.new("char[]", 96)
    lib.roboteq_format_setup(rcfg(), 200, 1, 1, buf, 96)
    assert ffi.string(buf).decode() == "^ECHOF 1\r^RWD 200\r^MMOD 1 1\r^MMOD 2 1\r"
    lib.roboteq_format_setup(rcfg(), 150, 0, 0, buf, 96)
    assert ffi.string(buf).decode() == "^RWD 150\r^MMOD 1 0\r^MMOD 2 0\r"


def test_roboteq_itoa_extremes():
    buf = ffi.new("char[]", 12)
    for v in (0, 7, -7, 1000, -1000, 2**31 - 1, -2**31):
        n = lib.roboteq_itoa(v, buf, 12)
        assert ffi.unpack(buf, n).decode() == str(v)
    assert lib.roboteq_itoa(-2**31, buf, 5) == 0


def test_roboteq_parser_events():
    p = ffi.new("roboteq_parser_t *")
    lib.roboteq_parser_init(p)
    evs = [lib.roboteq_parser_feed(p, b) for b in b"!G 1 100\r+\r-\rBA=12:13\r\n\rhello\r"]
    evs = [e for e in evs if e]
    assert evs == [4, 1, 2, 3, 5]        # echo, ack, nak, value, garbage
    assert (p.acks, p.naks, p.values, p.echoes, p.garbage) == (1, 1, 1, 1, 1)
    evs = [lib.roboteq_parser_feed(p, b) for b in b"x" * 100 + b"\r+\r"]
    assert [e for e in evs if e] == [5, 1]   # an overlong line is dropped whole, then in step


# ------------------------------------------------------------------- HC-06
def test_hc06_formatting():
    buf = ffi.new("char[]", 32)
    assert lib.hc06_baud_code(115200) == 8 and lib.hc06_baud_code(9600) == 4
    assert lib.hc06_baud_code(14400) == -1
    lib.hc06_format_baud(115200, buf, 32)
    assert ffi.string(buf) == b"AT+BAUD8"
    assert lib.hc06_format_baud(250000, buf, 32) == 0
    assert lib.hc06_format_name(b"NWMR", buf, 32) == 11 and ffi.string(buf) == b"AT+NAMENWMR"
    assert lib.hc06_format_name(b"bad name", buf, 32) == 0
    assert lib.hc06_format_name(b"x" * 21, buf, 32) == 0


def test_hc06_already_configured():
    m = FakeHC06(baud=115200)
    assert lib.hc06_setup(m.port, 115200, ffi.NULL) == 1
    assert m.log == ["AT"] and m.uart_baud == 115200


def test_hc06_factory_module_is_reprogrammed():
    m = FakeHC06(baud=9600)
    assert lib.hc06_setup(m.port, 115200, b"NWMR") == 2
    assert m.log == ["AT", "AT", "AT+BAUD8", "AT", "AT+NAMENWMR"]
    assert m.baud == 115200 and m.uart_baud == 115200 and m.name == "NWMR"


@pytest.mark.parametrize("kw", [{"connected": True}, {"present": False}])
def test_hc06_silent_module_leaves_uart_at_target(kw):
    m = FakeHC06(baud=9600, **kw)
    assert lib.hc06_setup(m.port, 115200, ffi.NULL) == -1
    assert m.uart_baud == 115200


def test_hc06_unsupported_rate():
    m = FakeHC06()
    assert lib.hc06_setup(m.port, 12345, ffi.NULL) == -2 and m.log == []


# ------------------------------------------------------------------- ring buffer
def test_ringbuf_overrun_is_counted_and_seen_once():
    r = ffi.new("ringbuf_t *")
    store = ffi.new("uint8_t[8]")
    assert lib.ringbuf_init(r, store, 6) == -1           # not a power of two
    assert lib.ringbuf_init(r, store, 8) == 0
    for i in range(7):
        assert lib.ringbuf_put(r, i) == 0
    assert lib.ringbuf_free(r) == 0
    assert lib.ringbuf_put(r, 99) == -1                   # full: dropped
    lib.ringbuf_mark_overrun(r)                           # and a hardware overrun
    assert lib.ringbuf_take_overruns(r) == 2
    assert lib.ringbuf_take_overruns(r) == 0
    b = ffi.new("uint8_t *")
    got = []
    while lib.ringbuf_get(r, b):
        got.append(b[0])
    assert got == list(range(7)) and lib.ringbuf_count(r) == 0


# ------------------------------------------------------------------- encoders
def test_hw_counter_wrap_both_ways():
    q = ffi.new("quad_hw_t *")
    lib.quad_hw_init(q, 65530, 1)
    assert lib.quad_hw_update(q, 4) == 65530 + 10        # wrapped upwards
    assert lib.quad_hw_update(q, 65500) == 65530 - 30    # and back down
    # a long run: the extended count follows a free-running counter over many wraps
    rng = np.random.default_rng(0)
    steps = rng.integers(-30000, 30000, 500)
    lib.quad_hw_init(q, 0, -1)
    total = 0
    for s in steps:
        total += int(s)
        assert lib.quad_hw_update(q, total & 0xFFFF) == -total


def test_sw_quadrature_x4_directions_and_missed_edges():
    q = ffi.new("quad_sw_t *")
    lib.quad_sw_init(q, 0, 0, 1)
    fwd = [(1, 0), (1, 1), (0, 1), (0, 0)] * 5             # A leads B
    for a, b in fwd:
        lib.quad_sw_edge(q, a, b)
    assert lib.quad_sw_count(q) == 20 and q.errors == 0
    for a, b in reversed([(0, 0)] + fwd[:-1]):
        lib.quad_sw_edge(q, a, b)
    assert lib.quad_sw_count(q) == 0
    lib.quad_sw_edge(q, 1, 1)                              # both phases at once: a lost edge
    assert q.errors == 1 and lib.quad_sw_count(q) == 0
    lib.quad_sw_edge(q, 1, 1)                              # repeated level: no count
    assert lib.quad_sw_count(q) == 0
    q2 = ffi.new("quad_sw_t *")
    lib.quad_sw_init(q2, 0, 0, -1)
    for a, b in fwd[:3]:
        lib.quad_sw_edge(q2, a, b)
    assert lib.quad_sw_count(q2) == -3
