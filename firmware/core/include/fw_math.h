/* fw_math.h - float32 elementary functions with bit-identical results on the host and on the
 * Cortex-M4F: the sin/cos of the kinematics (2.4) and the error rotation (2.12), the atan2 of
 * the reference heading (2.10), tilt (4.11, 4.13) and magnetometer yaw (4.20, 4.23).
 *
 * Why not libm: glibc and newlib compute sinf/cosf/atan2f differently, so a closed-loop trace
 * run on the host and on the target drifts apart within a few hundred steps. These functions
 * use only IEEE float32 + - * /, comparisons and sqrt (correctly rounded everywhere), with the
 * project's own minimax polynomials (derived in tests/fw_math_coeffs.py). The core is compiled
 * with -ffp-contract=off on both targets, so no fused multiply-add changes a rounding.
 *
 * NaN results are always the canonical quiet NaN 0x7fc00000 (x86 and ARM would otherwise
 * produce different NaN bit patterns).
 *
 * Accuracy, asserted by tests/test_fw_math.py against numpy float64 (measured maximum in
 * brackets, bench/bench_numerics.py):
 *   fw_sinf, fw_cosf   abs error <= 2e-7 (9.3e-8) on |x| <= FW_TRIG_MAX_ARG_RAD = 1e5. The
 *                      Cody-Waite reduction is exact over that whole range (k < 2^16), so
 *                      the error does not grow with |x|; sin keeps relative accuracy near 0.
 *                      Beyond: |x| > 1e5, +-inf and NaN give NaN (the exact-product split
 *                      would stop being exact; callers with growing angles wrap first).
 *   fw_atan2f, fw_atanf abs error <= 2e-7 rad (1.4e-7, of which up to 1.2e-7 is the float32
 *                      rounding of a result near pi) for all finite and infinite inputs.
 *   fw_wrap_pi          x already in [-FW_PI_F, FW_PI_F) is returned unchanged; otherwise
 *                      abs error <= 2e-7 (1.2e-7) against x mod 2 pi for |x| <= 1e5;
 *                      beyond, inf, NaN: NaN.
 * FMA: fw_atan2f's exact-product step (Dekker) and every rounding assume each * and + is
 * rounded on its own: build with -ffp-contract=off (host/core/build.py and the firmware do).
 */
#ifndef FW_MATH_H
#define FW_MATH_H

#include <stdint.h>

#define FW_PI_F                 (3.14159274f)   /* float32 nearest pi (8.7e-8 above pi) */
#define FW_HALF_PI_F            (1.57079637f)
#define FW_TWO_PI_F             (6.28318548f)
/* Largest |x| for which the Cody-Waite reduction is exact (k = x*2/pi < 2^16). */
#define FW_TRIG_MAX_ARG_RAD     (1.0e5f)

/* sin(x), x in rad. */
float fw_sinf(float x_rad);
/* cos(x), x in rad. */
float fw_cosf(float x_rad);
/* Both at once, one range reduction; *s, *c are bit-identical to fw_sinf(x), fw_cosf(x).
 * Either pointer may be NULL. */
void fw_sincosf(float x_rad, float *s, float *c);
/* atan2(y, x) in [-FW_PI_F, FW_PI_F], all four quadrants. Signed zeros and infinities as
 * C99 Annex F: atan2(+-0, +0) = +-0, atan2(+-0, -0) = +-pi, atan2(+-inf, +-inf) = +-pi/4 or
 * +-3pi/4; NaN in either argument gives NaN. */
float fw_atan2f(float y, float x);
/* atan(x) in [-pi/2, pi/2]; fw_atanf(x) == fw_atan2f(x, 1). */
float fw_atanf(float x);
/* Correctly rounded square root (the FPU instruction); x < 0 or NaN gives NaN, sqrt(-0) = -0. */
float fw_sqrtf(float x);
/* x wrapped to [-FW_PI_F, FW_PI_F): x - 2 pi k for the integer k that lands there. */
float fw_wrap_pi(float x_rad);
/* 1 when x is neither infinite nor NaN (a bit test: immune to -ffast-math). Inline: the app
 * tests every input and estimate of every tick, and a call costs more than the test. */
static inline int fw_isfinite(float x)
{
    union {
        float f;
        uint32_t u;
    } v;
    v.f = x;
    return (v.u & 0x7f800000u) != 0x7f800000u;
}
/* |x| by clearing the sign bit (also for NaN and -0). */
float fw_fabsf(float x);
/* x limited to [lo, hi] (lo <= hi required; if lo > hi the result is lo). NaN is returned
 * unchanged, so a caller can still detect it with fw_isfinite. */
float fw_clampf(float x, float lo, float hi);

#endif
