"""fw_math (firmware/core/src/fw_math.c) against numpy float64, and bit for bit against the
same source built for the Cortex-M4F and run under QEMU.

Bounds (fw_math.h): sin/cos abs error <= 2e-7 on |x| <= 1e5, atan2/atan abs error <= 2e-7
everywhere, wrap_pi in [-FW_PI_F, FW_PI_F) and equal to x mod 2 pi within 2e-7. The
reference is numpy float64 evaluated at the float32 input (so the error includes the float32
output rounding, up to 1.2e-7 near pi).
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.core import ffi, lib

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
import fw_math_coeffs  # noqa: E402

TOL = 2e-7
NAN_BITS = 0x7FC00000
PI_F = np.float32(np.pi)
F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).tiny)      # smallest normal
F32_SUB = float(np.float32(1e-45))               # smallest subnormal

finite_f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


def bits(v: float) -> int:
    return int(np.float32(v).view(np.uint32))


def from_bits(u: int) -> float:
    return float(np.uint32(u).view(np.float32))


def call1(f, xs) -> np.ndarray:
    return np.array([f(float(x)) for x in xs], dtype=np.float64)


def call2(f, ys, xs) -> np.ndarray:
    return np.array([f(float(y), float(x)) for y, x in zip(ys, xs)], dtype=np.float64)


def f64(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def nearest_f32_to_multiples(step: float, kmax: int, ulps: int) -> np.ndarray:
    """float32 values within +-ulps of k*step for k = -kmax..kmax: the hardest cases for a
    range reduction (x almost exactly a multiple, so r cancels)."""
    k = np.arange(-kmax, kmax + 1, dtype=np.float64)
    centre = (k * step).astype(np.float32)
    out = [centre]
    lo = hi = centre
    for _ in range(ulps):
        lo = np.nextafter(lo, np.float32(-np.inf))
        hi = np.nextafter(hi, np.float32(np.inf))
        out += [lo, hi]
    return np.concatenate(out)


# ---------------------------------------------------------------- coefficients and constants

def c_float_defines() -> dict[str, float]:
    text = (ROOT / "firmware/core/src/fw_math.c").read_text()
    text += (ROOT / "firmware/core/include/fw_math.h").read_text()
    found = dict(re.findall(r"#define FW_(\w+)\s+\((-?[0-9.e+-]+)f\)", text))
    out = {k: float(np.float32(v)) for k, v in found.items()}
    for name in ("hi", "lo"):
        arr = re.search(r"fw_qpi_%s\[5\] = \{([^}]*)\}" % name, text).group(1)
        for j, v in enumerate(re.findall(r"-?[0-9.e+-]+(?=f)", arr)):
            out[f"QPI_{name.upper()}{j}"] = float(np.float32(v))
    return out


KERNELS = (("SIN", "sin_target", "sin_weight", "R_TRIG", 2),
           ("COS", "cos_target", "cos_weight", "R_TRIG", 2),
           ("ATAN", "atan_target", "atan_weight", "T_ATAN", 4))


def test_coefficients_are_the_derived_ones():
    """The split constants exactly; each polynomial kernel close to this machine's Remez and,
    what matters, an approximation error far below float32's resolution.

    The weighted Remez of tests/fw_math_coeffs.py is ill-conditioned for sin and cos (the
    weight vanishes at z = 0): its output moves between machines. It gave the C constants to
    2 ulp where they were derived and on the CI machine of 2026-12; on an AMD EPYC with AVX-512
    (numpy 2.2.6 and 2.4.6 alike) it gives SIN_C2 0.06 % and COS_C2 0.11 % away, and it jumps by
    as much for a 1 % change of the range. The coefficients' own error hardly moves: so each is
    within 0.25 % of the derived one, and the kernel's error (float64 evaluation, the
    derivation's weight: relative for sin and atan, absolute for cos) is below 2^-26, an eighth
    of float32's ulp at 1: the float32 evaluation's rounding, not the polynomial, sets fw_sinf's
    error (test_sin_cos_dense_grid_within_100, test_atan_against_numpy)."""
    derived = fw_math_coeffs.main(verbose=False)
    in_c = c_float_defines()
    for name, want in derived.items():
        assert name in in_c, f"FW_{name} missing from fw_math.c/h"
        have = in_c[name]
        if name[:-1].endswith(("SIN_C", "COS_C", "ATAN_C")):
            assert abs(have / want - 1.0) <= 2.5e-3, (name, have, want)
        else:
            assert have == want, (name, have, want)
    for kernel, target, weight, rng, degree in KERNELS:
        z = np.linspace(0.0, getattr(fw_math_coeffs, rng) ** 2, 200001)
        c = np.array([in_c[f"{kernel}_C{j}"] for j in range(degree + 1)])
        err = getattr(fw_math_coeffs, weight)(z) * (
            np.polyval(c[::-1], z) - getattr(fw_math_coeffs, target)(z))
        assert np.max(np.abs(err)) < 2.0 ** -26, (kernel, float(np.max(np.abs(err))))


def test_cody_waite_split_is_exact_for_the_valid_range():
    # k*P1 and k*P2 exact in float32 for |k| < 2^16: at most 8 significant bits each
    for p in (lib_const("HALF_PI_P1"), lib_const("HALF_PI_P2")):
        m, e = np.frexp(p)
        assert float(m * 2 ** 8) == int(m * 2 ** 8)
    kmax = int(np.ceil(float(lib.FW_TRIG_MAX_ARG_RAD) * 2 / np.pi))
    assert kmax < 2 ** 16


def lib_const(name: str) -> float:
    return c_float_defines()[name]


def test_header_constants():
    assert lib.FW_PI_F == float(np.float32(np.pi))
    assert lib.FW_HALF_PI_F == float(np.float32(np.pi / 2))
    assert lib.FW_TWO_PI_F == float(np.float32(2 * np.pi))
    assert lib.FW_TRIG_MAX_ARG_RAD == 1.0e5


# ---------------------------------------------------------------- sin / cos

def test_sin_cos_dense_grid_within_100():
    xs = np.linspace(-100.0, 100.0, 400_001).astype(np.float32)
    for f, ref in ((lib.fw_sinf, np.sin), (lib.fw_cosf, np.cos)):
        err = np.abs(call1(f, xs) - ref(f64(xs)))
        assert err.max() <= TOL, (f, err.max(), xs[err.argmax()])


def test_sin_cos_near_multiples_of_half_pi():
    xs = nearest_f32_to_multiples(np.pi / 2, 64, 8)               # |x| <= 100
    xs = np.concatenate([xs, nearest_f32_to_multiples(np.pi / 2, 63_000, 0)[::7]])
    for f, ref in ((lib.fw_sinf, np.sin), (lib.fw_cosf, np.cos)):
        err = np.abs(call1(f, xs) - ref(f64(xs)))
        assert err.max() <= TOL, (f, err.max(), xs[err.argmax()])


def test_sin_cos_up_to_the_range_limit():
    rng = np.random.default_rng(7)
    xs = rng.uniform(-1e5, 1e5, 100_000).astype(np.float32)
    xs = np.concatenate([xs, np.float32([1e5, -1e5, 99_999.99, 65_536.0, 12_345.678])])
    for f, ref in ((lib.fw_sinf, np.sin), (lib.fw_cosf, np.cos)):
        err = np.abs(call1(f, xs) - ref(f64(xs)))
        assert err.max() <= TOL, (f, err.max(), xs[err.argmax()])


def test_sin_small_arguments_are_relatively_accurate():
    # near 0 sin must keep its relative precision, not just 2e-7 absolute
    xs = np.float32(np.logspace(-30, -0.2, 20_000)) * np.where(np.arange(20_000) % 2, 1, -1)
    xs = xs.astype(np.float32)
    got = call1(lib.fw_sinf, xs)
    rel = np.abs(got - np.sin(f64(xs))) / np.abs(np.sin(f64(xs)))
    assert rel.max() <= 2.5e-7, (rel.max(), xs[rel.argmax()])


@settings(max_examples=2000, deadline=None)
@given(st.floats(-1e5, 1e5, width=32))
def test_sin_cos_hypothesis(x):
    assert abs(lib.fw_sinf(x) - np.sin(x)) <= TOL
    assert abs(lib.fw_cosf(x) - np.cos(x)) <= TOL


@settings(max_examples=500, deadline=None)
@given(finite_f32)
def test_sincos_is_bitwise_sin_and_cos(x):
    s = ffi.new("float *")
    c = ffi.new("float *")
    lib.fw_sincosf(x, s, c)
    assert bits(s[0]) == bits(lib.fw_sinf(x))
    assert bits(c[0]) == bits(lib.fw_cosf(x))


def test_sincos_accepts_null_outputs():
    c = ffi.new("float *")
    lib.fw_sincosf(1.0, ffi.NULL, c)
    assert c[0] == lib.fw_cosf(1.0)
    lib.fw_sincosf(1.0, ffi.NULL, ffi.NULL)  # must not crash


def test_sin_cos_special_values():
    assert bits(lib.fw_sinf(0.0)) == 0x00000000
    assert bits(lib.fw_sinf(-0.0)) == 0x80000000
    assert lib.fw_cosf(0.0) == 1.0 and lib.fw_cosf(-0.0) == 1.0
    assert lib.fw_sinf(F32_SUB) == F32_SUB and lib.fw_sinf(-F32_SUB) == -F32_SUB
    assert lib.fw_sinf(1e-20) == np.float32(1e-20)
    assert lib.fw_cosf(1e-20) == 1.0
    limit = float(lib.FW_TRIG_MAX_ARG_RAD)
    beyond = float(np.nextafter(np.float32(limit), np.float32(np.inf)))
    assert np.isfinite(lib.fw_sinf(limit)) and np.isfinite(lib.fw_cosf(-limit))
    s = ffi.new("float *")
    c = ffi.new("float *")
    for x in (np.inf, -np.inf, np.nan, beyond, -beyond, 1e6, -3e38, F32_MAX):
        assert bits(lib.fw_sinf(x)) == NAN_BITS, x
        assert bits(lib.fw_cosf(x)) == NAN_BITS, x
        lib.fw_sincosf(x, s, c)
        assert bits(s[0]) == NAN_BITS and bits(c[0]) == NAN_BITS
    # quadrant signs at exact float multiples
    assert lib.fw_sinf(float(PI_F)) < 0 < lib.fw_sinf(float(np.nextafter(PI_F, np.float32(0))))
    assert lib.fw_cosf(float(PI_F)) == -1.0


def test_sin_cos_symmetry_and_pythagoras():
    xs = np.linspace(0, 100, 50_001).astype(np.float32)
    s = call1(lib.fw_sinf, xs)
    sn = call1(lib.fw_sinf, -xs)
    c = call1(lib.fw_cosf, xs)
    cn = call1(lib.fw_cosf, -xs)
    assert np.array_equal(s, -sn) and np.array_equal(c, cn)   # odd / even, exactly
    assert np.abs(s * s + c * c - 1).max() < 5e-7
    assert np.abs(s).max() <= 1 and np.abs(c).max() <= 1


# ---------------------------------------------------------------- atan2 / atan

def test_atan2_dense_circle():
    th = np.linspace(-np.pi, np.pi, 200_001)
    for radius in (1.0, 1e-30, 3e30):
        ys = (radius * np.sin(th)).astype(np.float32)
        xs = (radius * np.cos(th)).astype(np.float32)
        err = np.abs(call2(lib.fw_atan2f, ys, xs) - np.arctan2(f64(ys), f64(xs)))
        assert err.max() <= TOL, (radius, err.max())


def test_atan2_random_magnitudes():
    rng = np.random.default_rng(3)
    n = 100_000
    mag_y = 10.0 ** rng.uniform(-37, 38, n)
    mag_x = 10.0 ** rng.uniform(-37, 38, n)
    ys = (mag_y * rng.choice([-1, 1], n)).astype(np.float32)
    xs = (mag_x * rng.choice([-1, 1], n)).astype(np.float32)
    ys[: n // 4] = rng.standard_normal(n // 4).astype(np.float32)
    xs[: n // 4] = rng.standard_normal(n // 4).astype(np.float32)
    # ratios near the branch points tan(pi/8) and 1, where the reduction switches
    t = np.float32(np.sqrt(2) - 1)
    xs[n // 4: n // 2] = rng.uniform(0.1, 10, n // 4).astype(np.float32)
    ys[n // 4: n // 2] = (xs[n // 4: n // 2] * (t + rng.uniform(-1e-6, 1e-6, n // 4))).astype(np.float32)
    err = np.abs(call2(lib.fw_atan2f, ys, xs) - np.arctan2(f64(ys), f64(xs)))
    assert err.max() <= TOL, (err.max(), ys[err.argmax()], xs[err.argmax()])


def test_atan2_subnormal_and_huge_arguments():
    vals = np.float32([F32_SUB, 3 * F32_SUB, F32_TINY, 1e-38, 1.0, 3e38, F32_MAX, 8.6e37])
    ys, xs = [], []
    for a in vals:
        for b in vals:
            for sy in (1, -1):
                for sx in (1, -1):
                    ys.append(sy * a)
                    xs.append(sx * b)
    ys = np.float32(ys)
    xs = np.float32(xs)
    err = np.abs(call2(lib.fw_atan2f, ys, xs) - np.arctan2(f64(ys), f64(xs)))
    assert err.max() <= TOL, (err.max(), ys[err.argmax()], xs[err.argmax()])


@settings(max_examples=3000, deadline=None)
@given(finite_f32, finite_f32)
def test_atan2_hypothesis(y, x):
    got = lib.fw_atan2f(y, x)
    assert abs(got - np.arctan2(y, x)) <= TOL
    assert -float(PI_F) <= got <= float(PI_F)


def test_atan2_special_values_follow_c99():
    specials = [0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, F32_SUB, -F32_SUB, F32_MAX, -F32_MAX]
    for y in specials:
        for x in specials:
            got = lib.fw_atan2f(y, x)
            want = np.arctan2(np.float64(y), np.float64(x))
            assert abs(got - want) <= TOL, (y, x, got, want)
            if want == 0.0:
                assert np.signbit(got) == np.signbit(want), (y, x)
    assert bits(lib.fw_atan2f(0.0, 0.0)) == 0
    assert bits(lib.fw_atan2f(-0.0, 0.0)) == 0x80000000
    assert lib.fw_atan2f(0.0, -0.0) == float(PI_F)
    assert lib.fw_atan2f(-0.0, -0.0) == -float(PI_F)
    for y, x in ((np.nan, 1.0), (1.0, np.nan), (np.nan, np.nan), (np.inf, np.nan), (-np.nan, 0.0)):
        assert bits(lib.fw_atan2f(y, x)) == NAN_BITS


def test_atan_against_numpy():
    xs = np.concatenate([np.linspace(-50, 50, 100_001), 10.0 ** np.linspace(-40, 38, 5_000),
                         -(10.0 ** np.linspace(-40, 38, 5_000))]).astype(np.float32)
    got = call1(lib.fw_atanf, xs)
    assert np.abs(got - np.arctan(f64(xs))).max() <= TOL
    assert all(bits(lib.fw_atanf(float(x))) == bits(lib.fw_atan2f(float(x), 1.0)) for x in xs[::97])
    assert lib.fw_atanf(np.inf) == float(np.float32(np.pi / 2))
    assert lib.fw_atanf(-np.inf) == -float(np.float32(np.pi / 2))
    assert bits(lib.fw_atanf(-0.0)) == 0x80000000
    assert bits(lib.fw_atanf(np.nan)) == NAN_BITS


# ---------------------------------------------------------------- sqrt and small helpers

@settings(max_examples=1000, deadline=None)
@given(st.floats(min_value=0.0, width=32, allow_infinity=True))
def test_sqrt_is_correctly_rounded(x):
    assert bits(lib.fw_sqrtf(x)) == bits(np.sqrt(np.float32(x)))


def test_sqrt_special_values():
    assert bits(lib.fw_sqrtf(-0.0)) == 0x80000000
    assert lib.fw_sqrtf(np.inf) == np.inf
    for x in (-1.0, -F32_SUB, -np.inf, np.nan):
        assert bits(lib.fw_sqrtf(x)) == NAN_BITS
    xs = np.float32(np.random.default_rng(5).uniform(0, 1e6, 20_000))
    got = np.float32(call1(lib.fw_sqrtf, xs))
    assert np.array_equal(got.view(np.uint32), np.sqrt(xs).view(np.uint32))


def test_isfinite_fabs_clamp():
    for x, want in ((0.0, 1), (-0.0, 1), (F32_MAX, 1), (F32_SUB, 1), (np.inf, 0), (-np.inf, 0),
                    (np.nan, 0)):
        assert lib.fw_isfinite(x) == want, x
    assert lib.fw_isfinite(from_bits(0xFFC00001)) == 0      # negative NaN with payload
    assert bits(lib.fw_fabsf(-0.0)) == 0
    assert lib.fw_fabsf(-3.5) == 3.5 and lib.fw_fabsf(-np.inf) == np.inf
    assert bits(lib.fw_fabsf(from_bits(0xFFC00001))) == 0x7FC00001
    assert lib.fw_clampf(5.0, -1.0, 2.0) == 2.0
    assert lib.fw_clampf(-5.0, -1.0, 2.0) == -1.0
    assert lib.fw_clampf(0.5, -1.0, 2.0) == 0.5
    assert lib.fw_clampf(np.inf, -1.0, 2.0) == 2.0
    assert lib.fw_clampf(-np.inf, -1.0, 2.0) == -1.0
    assert np.isnan(lib.fw_clampf(np.nan, -1.0, 2.0))
    assert lib.fw_clampf(0.0, 3.0, 1.0) == 3.0                # lo > hi: documented as lo


# ---------------------------------------------------------------- wrap_pi

def check_wrap(xs: np.ndarray) -> None:
    got = np.float32(call1(lib.fw_wrap_pi, xs))
    assert np.all(got >= -PI_F) and np.all(got < PI_F), (got.min(), got.max())
    d = f64(xs) - got.astype(np.float64)
    k = np.round(d / (2 * np.pi))
    err = np.abs(d - 2 * np.pi * k)
    assert err.max() <= TOL, (err.max(), xs[err.argmax()])


def test_wrap_pi_range_and_modulus():
    rng = np.random.default_rng(11)
    check_wrap(rng.uniform(-1e5, 1e5, 100_000).astype(np.float32))
    check_wrap(np.linspace(-50, 50, 100_001).astype(np.float32))
    # the boundaries: odd multiples of pi, where k = round(x / 2pi) is a coin toss
    check_wrap(nearest_f32_to_multiples(np.pi, 31_000, 0))
    check_wrap(nearest_f32_to_multiples(np.pi, 100, 16))


@settings(max_examples=2000, deadline=None)
@given(st.floats(-1e5, 1e5, width=32))
def test_wrap_pi_hypothesis(x):
    check_wrap(np.float32([x]))


def test_wrap_pi_leaves_in_range_values_bit_identical():
    xs = np.concatenate([np.linspace(-PI_F, np.nextafter(PI_F, np.float32(0)), 10_001,
                                     dtype=np.float32), np.float32([-0.0, 0.0, F32_SUB, -PI_F])])
    got = np.float32(call1(lib.fw_wrap_pi, xs))
    assert np.array_equal(got.view(np.uint32), xs.view(np.uint32))


def test_wrap_pi_special_values():
    assert lib.fw_wrap_pi(float(PI_F)) == float(np.nextafter(-PI_F, np.float32(0)))
    assert lib.fw_wrap_pi(float(-PI_F)) == float(-PI_F)
    beyond = float(np.nextafter(np.float32(1e5), np.float32(np.inf)))
    for x in (np.inf, -np.inf, np.nan, beyond, -beyond, F32_MAX):
        assert bits(lib.fw_wrap_pi(x)) == NAN_BITS, x
    assert np.isfinite(lib.fw_wrap_pi(1e5)) and np.isfinite(lib.fw_wrap_pi(-1e5))


# ---------------------------------------------------------------- Cortex-M4F under QEMU

QEMU_DIR = Path(__file__).resolve().parent / "qemu_fwmath"
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
             "-O2", "-ffp-contract=off", "-fno-math-errno", "-std=c99",
             "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion"]


def qemu_inputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(2024)
    specials = np.float32([0.0, -0.0, np.inf, -np.inf, np.nan, F32_SUB, -F32_SUB, F32_TINY,
                           F32_MAX, -F32_MAX, 1e5, -1e5, 1.00001e5, np.pi, -np.pi, 1.0, -1.0,
                           0.5, 2.0, 1e-20, 3e38])
    parts = [specials,
             rng.uniform(-100, 100, n // 2),
             rng.uniform(-1e5, 1e5, n // 8),
             nearest_f32_to_multiples(np.pi / 2, 60, 2)[: n // 8],
             rng.standard_normal(n // 8) * 1e-3,
             np.float32(10.0 ** rng.uniform(-40, 38, n // 8)) * rng.choice([-1, 1], n // 8)]
    x = np.concatenate([np.asarray(p, dtype=np.float32) for p in parts])[:n]
    y = rng.standard_normal(len(x)).astype(np.float32)
    x2 = rng.standard_normal(len(x)).astype(np.float32)
    m = len(specials)
    y[:m * 2] = np.concatenate([specials, specials[::-1]])      # special pairs for atan2
    x2[:m * 2] = np.concatenate([np.roll(specials, 3), specials])
    y[m * 2: m * 2 + 500] *= np.float32(10.0 ** rng.uniform(-30, 30, 500))
    return x, y, x2


def qemu_matrices(n: int) -> np.ndarray:
    rng = np.random.default_rng(99)
    mats = rng.standard_normal((n, 16)).astype(np.float32)
    mats[0] = np.float32([1, 2, 3, 4, 2, 4, 6, 8, 0, 1, 0, 1, 1, 0, 1, 0])   # singular
    mats[1] = np.eye(4, dtype=np.float32).ravel()
    return mats


def write_inputs_h(path: Path, x, y, x2, mats) -> None:
    def arr(name, a):
        words = ", ".join(f"0x{int(v):08x}u" for v in np.asarray(a, np.float32).view(np.uint32))
        return f"static const uint32_t {name}[{len(a)}] = {{{words}}};\n"
    rows = ",\n".join("{" + ", ".join(f"0x{int(v):08x}u" for v in m.view(np.uint32)) + "}"
                      for m in mats)
    path.write_text(f"#define N_IN {len(x)}u\n" + arr("X_BITS", x) + arr("Y_BITS", y)
                    + arr("X2_BITS", x2) + f"#define N_MAT {len(mats)}u\n"
                    + f"static const uint32_t MAT_BITS[{len(mats)}][16] = {{\n{rows}\n}};\n")


def host_words(x, y, x2, mats) -> list[list[int]]:
    s = ffi.new("float *")
    c = ffi.new("float *")
    lines = []
    for xi, yi, x2i in zip(x.tolist(), y.tolist(), x2.tolist()):
        lib.fw_sincosf(xi, s, c)
        lines.append([bits(v) for v in (lib.fw_sinf(xi), lib.fw_cosf(xi), s[0], c[0],
                                        lib.fw_atan2f(yi, x2i), lib.fw_atanf(xi),
                                        lib.fw_sqrtf(xi), lib.fw_wrap_pi(xi))])
    for m in mats:
        a = ffi.new("float[16]", m.tolist())
        inv = ffi.new("float[16]")
        at = ffi.new("float[16]")
        prod = ffi.new("float[16]")
        A, I, T, P = (ffi.new("arm_matrix_instance_f32 *", [4, 4, buf]) for buf in (a, inv, at, prod))
        lib.arm_mat_trans_f32(A, T)
        lib.arm_mat_mult_f32(A, T, P)
        status = lib.arm_mat_inverse_f32(A, I)
        lines.append([bits(float(status))]
                     + [bits(inv[j] if status == lib.ARM_MATH_SUCCESS else 0.0) for j in range(16)])
        lines.append([bits(prod[j]) for j in range(16)])
    return lines


@pytest.mark.qemu
def test_bit_identical_on_cortex_m4f_under_qemu(tmp_path):
    gcc = shutil.which("arm-none-eabi-gcc")
    qemu = shutil.which("qemu-system-arm")
    if not gcc or not qemu:
        pytest.skip("arm-none-eabi-gcc or qemu-system-arm not installed")
    x, y, x2 = qemu_inputs(4000)
    mats = qemu_matrices(200)
    write_inputs_h(tmp_path / "inputs.h", x, y, x2, mats)
    elf = tmp_path / "fwmath.elf"
    core = ROOT / "firmware" / "core"
    cmd = [gcc, *ARM_FLAGS, f"-I{core / 'include'}", f"-I{tmp_path}", "-nostdlib",
           "-T", str(QEMU_DIR / "link.ld"), str(QEMU_DIR / "startup.S"),
           str(QEMU_DIR / "driver.c"), str(core / "src" / "fw_math.c"),
           *sorted(str(p) for p in (core / "src").glob("arm_mat_*.c")), "-lgcc", "-o", str(elf)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    run = subprocess.run([qemu, "-M", "mps2-an386", "-display", "none", "-serial", "null",
                          "-monitor", "none", "-semihosting-config", "enable=on,target=native",
                          "-kernel", str(elf)], capture_output=True, text=True, timeout=300,
                         stdin=subprocess.DEVNULL)
    assert run.returncode == 0, run.stderr[-2000:]
    # QEMU 7.2 sends semihosting SYS_WRITE0 to stderr; accept either stream.
    text = run.stdout + run.stderr
    assert "END" in text
    target = [[int(w, 16) for w in ln.split()] for ln in text.splitlines()
              if re.fullmatch(r"[0-9a-f]{8}( [0-9a-f]{8})*", ln)]
    host = host_words(x, y, x2, mats)
    assert len(target) == len(host)
    names = ["sin", "cos", "sincos.s", "sincos.c", "atan2", "atan", "sqrt", "wrap_pi"]
    bad = []
    for i, (t, h) in enumerate(zip(target, host)):
        if t != h:
            bad.append((i, t, h))
    if bad:
        i, t, h = bad[0]
        what = names[[a != b for a, b in zip(t, h)].index(True)] if i < len(x) else "matrix"
        pytest.fail(f"{len(bad)} of {len(host)} lines differ; first at {i} ({what}): "
                    f"target {[hex(v) for v in t]} host {[hex(v) for v in h]}")
