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
 * Accuracy, asserted by tests/test_fw_math.py against numpy float64 (bench/bench_numerics.py
 * measures the maxima):
 *   fw_sinf, fw_cosf   abs error <= 2e-7 on |x| <= FW_TRIG_MAX_ARG_RAD = 1e5. The
 *                      Cody-Waite reduction is exact over that whole range (k < 2^16), so
 *                      the error does not grow with |x|; sin keeps relative accuracy near 0.
 *                      Beyond: |x| > 1e5, +-inf and NaN give NaN (the exact-product split
 *                      would stop being exact; callers with growing angles wrap first).
 *   fw_atan2f, fw_atanf abs error <= 2e-7 rad (most of it the float32 rounding of a result
 *                      near pi) for all finite and infinite inputs.
 *   fw_wrap_pi          x already in [-FW_PI_F, FW_PI_F) is returned unchanged; otherwise
 *                      abs error <= 2e-7 against x mod 2 pi for |x| <= 1e5;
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

/* The trig core, inline so the control step's callers (control_error, odometry, the trajectory)
 * keep sin and cos in registers (no call, no store and reload through pointers;
 * bench/bench_firmware.py measures the cost); fw_sinf, fw_cosf and fw_sincosf
 * (fw_math.c) are built on the same functions, so all agree bit for bit. The coefficients are
 * printed by tests/fw_math_coeffs.py (tests/test_fw_math.py checks them). */

/* sin r = r + r^3 p(r^2), relative minimax on |r| <= 0.800 (error 7.5e-9). */
#define FW_SIN_C0 (-0.166666538f)
#define FW_SIN_C1 (0.00833200756f)
#define FW_SIN_C2 (-0.000194914071f)
/* cos r = 1 - r^2/2 + r^4 p(r^2), absolute minimax on |r| <= 0.800 (error 1.2e-10). */
#define FW_COS_C0 (0.0416666456f)
#define FW_COS_C1 (-0.00138872513f)
#define FW_COS_C2 (2.4424924e-05f)
/* Cody-Waite: pi/2 = P1 + P2 + P3 + 5.4e-15. P1 = 201/128 and P2 = 127/2^18 have at most 8
 * significant bits, so k*P1 and k*P2 are exact for |k| < 2^16, and x - k*P1 - k*P2 is exact
 * too (it is a multiple of the coarser grid and smaller than 2^6); only k*P3 rounds. */
#define FW_HALF_PI_P1 (1.5703125f)
#define FW_HALF_PI_P2 (0.000484466553f)
#define FW_HALF_PI_P3 (-6.39757843e-07f)
#define FW_TWO_OVER_PI (0.636619747f)
#define FW_QUARTER_PI_F (0.785398185f)

/* One NaN bit pattern for every NaN result: x86 makes 0xffc00000 on invalid operations and
 * ARM 0x7fc00000, and input NaN payloads propagate differently, so never let arithmetic make
 * the NaN we return. */
static inline float fw_nan(void)
{
    union {
        float f;
        uint32_t u;
    } v;
    v.u = 0x7fc00000u;
    return v.f;
}

/* fw_fabsf, inline: the sign bit cleared (one instruction with GCC's builtin, vabs.f32 on the
 * M4F: the same bits, NaN included). */
static inline float fw_fabsf_inline(float x)
{
#if defined(__GNUC__)
    return __builtin_fabsf(x);
#else
    union {
        float f;
        uint32_t u;
    } v;
    v.f = x;
    v.u &= 0x7fffffffu;
    return v.f;
#endif
}

/* r = x - k pi/2 with k = nearest integer to x 2/pi; |r| <= 0.796 for |x| <= 1e5.
 * Precondition |x| <= FW_TRIG_MAX_ARG_RAD, so the int conversion cannot overflow. */
static inline float fw_reduce_half_pi(float x, uint32_t *quadrant)
{
    float kx = x * FW_TWO_OVER_PI;
    int32_t k = (int32_t)(kx + ((kx >= 0.0f) ? 0.5f : -0.5f));
    float kf = (float)k;
    *quadrant = (uint32_t)k & 3u;
    return ((x - kf * FW_HALF_PI_P1) - kf * FW_HALF_PI_P2) - kf * FW_HALF_PI_P3;
}

static inline float fw_sin_kernel(float r)
{
    float z = r * r;
    float p = (FW_SIN_C2 * z + FW_SIN_C1) * z + FW_SIN_C0;
    if (z == 0.0f) {
        return r;   /* sin r = r in float32; and r + (+0) would turn -0 into +0 */
    }
    /* r is exact, the correction is < 11 % of it: the sum rounds once at the end. */
    return r + (r * z) * p;
}

static inline float fw_cos_kernel(float r)
{
    float z = r * r;
    float p = (FW_COS_C2 * z + FW_COS_C1) * z + FW_COS_C0;
    return (1.0f - 0.5f * z) + (z * z) * p;
}

/* Returns 0 and sets r, quadrant; returns 1 when the answer is NaN. */
static inline int fw_trig_reduce(float x, float *r, uint32_t *quadrant)
{
    const float ax = fw_fabsf_inline(x);
    if (!(ax <= FW_TRIG_MAX_ARG_RAD)) {   /* also NaN and +-inf */
        return 1;
    }
    if (ax <= FW_QUARTER_PI_F) {          /* keeps -0 and tiny x exact */
        *r = x;
        *quadrant = 0u;
    } else {
        *r = fw_reduce_half_pi(x, quadrant);
    }
    return 0;
}

/* fw_sincosf with both outputs required (not NULL), inline. */
static inline void fw_sincosf_inline(float x_rad, float *s, float *c)
{
    float r;
    uint32_t q;
    float sr, cr, sv, cv;
    if (fw_trig_reduce(x_rad, &r, &q)) {
        sv = fw_nan();
        cv = sv;
    } else {
        sr = fw_sin_kernel(r);
        cr = fw_cos_kernel(r);
        sv = (q & 1u) ? cr : sr;
        cv = (q & 1u) ? sr : cr;
        sv = (q & 2u) ? -sv : sv;
        cv = (((q + 1u) & 2u) != 0u) ? -cv : cv;
    }
    *s = sv;
    *c = cv;
}

/* fw_sinf, inline (the trajectory's chord; fw_sinf is this). */
static inline float fw_sinf_inline(float x_rad)
{
    float r;
    uint32_t q;
    float v;
    if (fw_trig_reduce(x_rad, &r, &q)) {
        return fw_nan();
    }
    v = (q & 1u) ? fw_cos_kernel(r) : fw_sin_kernel(r);
    return (q & 2u) ? -v : v;
}

/* fw_cosf, inline (the control step's feedforward). */
static inline float fw_cosf_inline(float x_rad)
{
    float r;
    uint32_t q;
    float v;
    if (fw_trig_reduce(x_rad, &r, &q)) {
        return fw_nan();
    }
    v = (q & 1u) ? fw_sin_kernel(r) : fw_cos_kernel(r);
    /* cos(r + q pi/2): +cos, -sin, -cos, +sin */
    return (((q + 1u) & 2u) != 0u) ? -v : v;
}

/* fw_clampf, inline. Written so a NaN x falls through both tests unchanged. */
static inline float fw_clampf_inline(float x, float lo, float hi)
{
    float y = (x > hi) ? hi : x;
    return (y < lo) ? lo : y;
}

/* x within [-m, m] (m >= 0), tested on |x| first: one comparison when x is inside, as a bias or
 * a correction that rarely reaches its limit is; NaN is returned as it is. */
static inline float fw_clamp_absf_inline(float x, float m)
{
    if (fw_fabsf_inline(x) > m) {
        return (x > 0.0f) ? m : -m;
    }
    return x;
}

/* fw_wrap_pi's out-of-range part (fw_math.c); fw_wrap_pi_inline is fw_wrap_pi with the in-range
 * test inline: the usual angle (an error, an innovation) is returned without a call. */
float fw_wrap_pi_reduce(float x_rad);
static inline float fw_wrap_pi_inline(float x_rad)
{
    if (x_rad >= -FW_PI_F && x_rad < FW_PI_F) {
        return x_rad;               /* untouched: wrapping an in-range angle changes no bit */
    }
    return fw_wrap_pi_reduce(x_rad);
}

#endif
