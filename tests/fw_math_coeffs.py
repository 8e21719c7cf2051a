"""Derive the fw_math.c polynomial coefficients and the Cody-Waite split of pi/2.

Run: .venv/bin/python tests/fw_math_coeffs.py   (prints the C lines pasted into fw_math.c)

Each kernel is written as f(r) = r + r^3 p(r^2) (sin, atan) or 1 - r^2/2 + r^4 p(r^2) (cos),
so the leading terms are exact and p only carries a small correction. p(z) is the weighted
minimax polynomial of the chosen degree on [0, zmax], found by the Remez exchange in float64;
the weight makes the error of f relative (sin, atan) or absolute (cos, which stays near 1).
The targets (f - leading terms) / r^k are summed from their Taylor series, which converge fast
on these short intervals and avoid the cancellation of evaluating sin(r) - r directly.

The split of pi/2: P1 and P2 carry 8 significant bits each, so k*P1 and k*P2 are exact in
float32 for |k| < 2^16; P3 is the float32 nearest to the rest. Computed from a 60-digit
decimal pi with exact rationals.
"""
from __future__ import annotations

from fractions import Fraction
from math import factorial

import numpy as np

PI_DIGITS = "3.14159265358979323846264338327950288419716939937510582097494"
PI = Fraction(PI_DIGITS)

# Reduction ranges. sin/cos: |r| <= pi/4 plus the slack from computing k = round(x*2/pi) in
# float32: at |x| = 1e5 the product and the +0.5 round-off can misplace x*2/pi by ~0.0065,
# i.e. r by ~0.010 beyond pi/4 = 0.7854. atan: |t| <= tan(pi/8) = 0.41421 plus a little.
R_TRIG = 0.800
T_ATAN = 0.4145


def sin_target(z):  # (sin r - r) / r^3 = sum_{k>=1} (-1)^k z^(k-1) / (2k+1)!
    return sum((-1) ** k * z ** (k - 1) / factorial(2 * k + 1) for k in range(1, 14))


def cos_target(z):  # (cos r - 1 + r^2/2) / r^4 = sum_{k>=2} (-1)^k z^(k-2) / (2k)!
    return sum((-1) ** k * z ** (k - 2) / factorial(2 * k) for k in range(2, 15))


def atan_target(z):  # (atan t - t) / t^3 = sum_{k>=1} (-1)^k z^(k-1) / (2k+1)
    return sum((-1) ** k * z ** (k - 1) / (2 * k + 1) for k in range(1, 40))


def sin_weight(z):  # error of sin = r^3 e_p; relative: r^3 / sin r
    r = np.sqrt(z)
    return np.where(r > 0, r ** 3 / np.where(r > 0, np.sin(r), 1.0), 0.0) + 1e-300


def cos_weight(z):  # error of cos = r^4 e_p, absolute
    return z * z + 1e-300


def atan_weight(z):  # relative error of atan
    t = np.sqrt(z)
    return np.where(t > 0, t ** 3 / np.where(t > 0, np.arctan(t), 1.0), 0.0) + 1e-300


def remez(target, weight, zmax, degree, iters=40, grid=200001):
    """Weighted minimax p of `degree` for target on [0, zmax]: min max |w (p - g)|."""
    zs = np.linspace(0.0, zmax, grid)
    g = target(zs)
    w = weight(zs)
    n = degree + 2
    # Chebyshev-like initial reference
    ref = zmax * (1 - np.cos(np.pi * np.arange(n) / (n - 1))) / 2
    E = 0.0
    for _ in range(iters):
        gr = target(ref)
        wr = weight(ref)
        M = np.zeros((n, n))
        for j in range(degree + 1):
            M[:, j] = wr * ref ** j
        M[:, -1] = (-1.0) ** np.arange(n)
        sol = np.linalg.solve(M, wr * gr)
        c, E = sol[:-1], sol[-1]
        err = w * (np.polyval(c[::-1], zs) - g)
        # new reference: one extremum of each sign run, keeping alternation
        sign = np.sign(err)
        sign[sign == 0] = 1
        runs, start = [], 0
        for i in range(1, len(zs) + 1):
            if i == len(zs) or sign[i] != sign[start]:
                seg = slice(start, i)
                runs.append(start + int(np.argmax(np.abs(err[seg]))))
                start = i
        while len(runs) > n:  # drop the smallest end extremum
            if abs(err[runs[0]]) < abs(err[runs[-1]]):
                runs.pop(0)
            else:
                runs.pop()
        if len(runs) < n:
            break
        ref = zs[runs]
    return c, abs(E), float(np.max(np.abs(err)))


def split_half_pi():
    half = PI / 2
    p1 = Fraction(round(half * 2 ** 7), 2 ** 7)                 # 8 significant bits
    p2 = Fraction(round((half - p1) * 2 ** 18), 2 ** 18)        # <= 8 significant bits
    p3 = float(np.float32(float(half - p1 - p2)))
    tail = half - p1 - p2 - Fraction(p3)
    return p1, p2, p3, float(tail)


def f32(v: float) -> str:
    return f"{float(np.float32(v)):.9g}f"


def main(verbose: bool = True) -> dict[str, float]:
    """The named float32 constants of fw_math.c (name without the FW_ prefix -> value)."""
    out: dict[str, float] = {}
    say = print if verbose else (lambda *a: None)

    def put(name: str, value, note: str = "") -> None:
        out[name] = float(np.float32(float(value)))
        say(f"#define FW_{name} ({out[name]:.9g}f){note}")

    for name, tgt, wgt, zmax, deg in (
        ("SIN", sin_target, sin_weight, R_TRIG ** 2, 2),
        ("COS", cos_target, cos_weight, R_TRIG ** 2, 2),
        ("ATAN", atan_target, atan_weight, T_ATAN ** 2, 4),
    ):
        c, _, emax = remez(tgt, wgt, zmax, deg)
        say(f"/* {name}: degree {deg} in z, weighted minimax error {emax:.3g} */")
        for j, v in enumerate(c):
            put(f"{name}_C{j}", v)
    p1, p2, p3, tail = split_half_pi()
    say(f"/* pi/2 = P1 + P2 + P3 + {tail:.3g} */")
    put("HALF_PI_P1", p1, f"  /* {p1.numerator}/{p1.denominator} */")
    put("HALF_PI_P2", p2, f"  /* {p2.numerator}/{p2.denominator} */")
    put("HALF_PI_P3", p3)
    for j, v in enumerate((p1, p2, Fraction(p3)), start=1):  # x4 is exact in binary
        put(f"TWO_PI_P{j}", 4 * v)
    put("TWO_OVER_PI", 2 / PI)
    put("INV_TWO_PI", 1 / (2 * PI))
    put("TAN_PI_8", np.sqrt(2.0) - 1.0, "  /* picks a branch only */")
    put("QUARTER_PI_F", PI / 4)
    put("PI_F", PI)
    put("HALF_PI_F", PI / 2)
    put("TWO_PI_F", 2 * PI)
    # j*pi/4 as float32 hi + lo pairs for the atan2 octants
    for j in range(5):
        v = PI * j / 4
        hi = float(np.float32(float(v)))
        lo = float(np.float32(float(v - Fraction(hi))))
        out[f"QPI_HI{j}"], out[f"QPI_LO{j}"] = hi, lo
        say(f"/* {j}*pi/4 */ {hi:.9g}f, {lo:.9g}f")
    return out


if __name__ == "__main__":
    main()
