/* arm_mat_inverse_f32.c - matrix inverse (CMSIS-DSP API) for (C P- C' + R)^-1 of the Kalman
 * gain (5.12): Gauss-Jordan elimination with partial pivoting.
 *
 * Singularity test, and why it is relative: an exactly singular matrix that is not made of
 * small integers almost never produces an exact zero pivot in float32 - round-off leaves a
 * pivot of a few ulps, and dividing by it returns a huge, meaningless "inverse" with
 * ARM_MATH_SUCCESS (the failure a Kalman filter must not see). So a pivot counts as zero
 * when it is <= n * ARM_MAT_INVERSE_REL_TOL times the largest |element| of its working
 * column at that step (all rows, pivot included). That column is A's column k after the
 * row operations of steps 0..k-1, which do not depend on column k: the test is therefore
 * unchanged by scaling a column of A (diag(1, 1e-30) still inverts) while it catches what
 * is only round-off. Also singular: a pivot below FLT_MIN (its reciprocal could overflow)
 * and an inverse that overflows float32. The old CMSIS bugs this guards against: a zero
 * first pivot ([[0,3],[4,5]] must swap and succeed) and singularity that shows up only
 * after a swap ([[1,2],[2,4]] must fail).
 *
 * Known limitation: rows already divided by their pivots are compared with a later,
 * undivided pivot, so a matrix whose entries span more than ~1e6 in magnitude can be
 * reported singular although well conditioned ([[1, 1e-12], [1e-12, 1e-12]]). It errs on
 * the safe side; the Kalman innovation covariances this serves are SPD with entries of one
 * scale. (Row equilibration and a row-maximum test were tried: each traded this case for
 * missed rank deficiency or a worse pivot order.)
 *
 * Cost for n x n: n divisions (one reciprocal per pivot), about n^3 multiply-adds. */
#include <float.h>
#include <stdint.h>
#include "arm_math.h"

/* Bit tests instead of fw_math's (a call per element across files): |x| and isfinite that
 * hold with any floating-point optimisation flags. */
typedef union {
    float32_t f;
    uint32_t u;
} arm_mat_inverse_bits_t;

static float32_t arm_mat_inverse_fabs(float32_t x)
{
    arm_mat_inverse_bits_t v;
    v.f = x;
    v.u &= 0x7fffffffu;
    return v.f;
}

static int arm_mat_inverse_isfinite(float32_t x)
{
    arm_mat_inverse_bits_t v;
    v.f = x;
    return (v.u & 0x7f800000u) != 0x7f800000u;
}

arm_status arm_mat_inverse_f32(const arm_matrix_instance_f32 *pSrc, arm_matrix_instance_f32 *pDst)
{
    uint32_t n, i, j, k, p, count;
    float32_t *a, *b;
    float32_t tol;
    uintptr_t a0, a1, b0, b1;

    if (pSrc == 0 || pDst == 0 || pSrc->pData == 0 || pDst->pData == 0) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    if (pSrc->numRows != pSrc->numCols || pDst->numRows != pDst->numCols ||
        pSrc->numRows != pDst->numRows) {
        return ARM_MATH_SIZE_MISMATCH;
    }
    n = pSrc->numRows;
    count = n * n;
    a = pSrc->pData;
    b = pDst->pData;
    /* Integer compare: relational operators on pointers into different objects are undefined. */
    a0 = (uintptr_t)a;
    a1 = a0 + (uintptr_t)count * sizeof(float32_t);
    b0 = (uintptr_t)b;
    b1 = b0 + (uintptr_t)count * sizeof(float32_t);
    if (count != 0u && a0 < b1 && b0 < a1) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    for (i = 0u; i < count; i++) {
        if (!arm_mat_inverse_isfinite(a[i])) {
            return ARM_MATH_NANINF;
        }
    }
    /* Scale A by a power of two s (exact) so its largest |element| is in [1, 2), and start
     * from s I: Gauss-Jordan on [s A | s I] gives A^-1 unchanged, with the same pivot order.
     * The relative pivot test below compares a pivot (scaled like A) with rows already
     * divided by their pivots (O(1)); without this, any matrix smaller than ~1e-6 overall,
     * such as [[0, 1e-12], [1e-12, 1e-12]], was reported singular. */
    {
        arm_mat_inverse_bits_t amax, scale;
        uint32_t e;
        amax.f = 0.0f;
        for (i = 0u; i < count; i++) {
            float32_t v = arm_mat_inverse_fabs(a[i]);
            if (v > amax.f) {
                amax.f = v;
            }
        }
        e = (amax.u >> 23) & 0xffu;
        if (e == 0u) {
            return ARM_MATH_SINGULAR;       /* zero or subnormal matrix */
        }
        if (e > 253u) {
            e = 253u;                       /* 2^-127 is subnormal: A ends in [2, 4) */
        }
        scale.u = (254u - e) << 23;         /* 2^(127 - e) */
        for (i = 0u; i < count; i++) {
            a[i] *= scale.f;
        }
        for (i = 0u; i < n; i++) {
            for (j = 0u; j < n; j++) {
                b[i * n + j] = (i == j) ? scale.f : 0.0f;
            }
        }
    }
    tol = (float32_t)n * ARM_MAT_INVERSE_REL_TOL;

    for (k = 0u; k < n; k++) {
        float32_t pabs, cmax, inv;
        /* Partial pivoting: the largest candidate at or below the diagonal. */
        p = k;
        pabs = arm_mat_inverse_fabs(a[k * n + k]);
        for (i = k + 1u; i < n; i++) {
            float32_t v = arm_mat_inverse_fabs(a[i * n + k]);
            if (v > pabs) {
                pabs = v;
                p = i;
            }
        }
        cmax = pabs;
        for (i = 0u; i < k; i++) {
            float32_t v = arm_mat_inverse_fabs(a[i * n + k]);
            if (v > cmax) {
                cmax = v;
            }
        }
        if (!(pabs >= FLT_MIN) || pabs <= tol * cmax) {
            return ARM_MATH_SINGULAR;
        }
        if (p != k) {
            /* Columns < k of rows k..n-1 are already zero: swap from column k on. */
            for (j = k; j < n; j++) {
                float32_t t = a[k * n + j];
                a[k * n + j] = a[p * n + j];
                a[p * n + j] = t;
            }
            for (j = 0u; j < n; j++) {
                float32_t t = b[k * n + j];
                b[k * n + j] = b[p * n + j];
                b[p * n + j] = t;
            }
        }
        inv = 1.0f / a[k * n + k];
        a[k * n + k] = 1.0f;
        for (j = k + 1u; j < n; j++) {
            a[k * n + j] *= inv;
        }
        for (j = 0u; j < n; j++) {
            b[k * n + j] *= inv;
        }
        /* Clear column k in every other row, above the diagonal too (Jordan). */
        for (i = 0u; i < n; i++) {
            float32_t f;
            if (i == k) {
                continue;
            }
            f = a[i * n + k];
            if (f == 0.0f) {
                continue;
            }
            a[i * n + k] = 0.0f;
            for (j = k + 1u; j < n; j++) {
                a[i * n + j] -= f * a[k * n + j];
            }
            for (j = 0u; j < n; j++) {
                b[i * n + j] -= f * b[k * n + j];
            }
        }
    }
    /* Pivots above FLT_MIN can still yield an inverse beyond float32's range. */
    for (i = 0u; i < count; i++) {
        if (!arm_mat_inverse_isfinite(b[i])) {
            return ARM_MATH_SINGULAR;
        }
    }
    return ARM_MATH_SUCCESS;
}
