/* arm_mat_trans_f32.c - matrix transpose (CMSIS-DSP API), e.g. A' of (5.14) and C' of (5.12). */
#include <stdint.h>
#include "arm_math.h"

/* 1 when the n-float block at p and the m-float block at q share storage (integer compare:
 * relational operators on pointers into different objects are undefined in C). */
static int arm_mat_trans_overlap(const float32_t *p, uint32_t n, const float32_t *q, uint32_t m)
{
    uintptr_t p0 = (uintptr_t)p, q0 = (uintptr_t)q;
    uintptr_t p1 = p0 + (uintptr_t)n * sizeof(float32_t);
    uintptr_t q1 = q0 + (uintptr_t)m * sizeof(float32_t);
    return n != 0u && m != 0u && p0 < q1 && q0 < p1;
}

arm_status arm_mat_trans_f32(const arm_matrix_instance_f32 *pSrc, arm_matrix_instance_f32 *pDst)
{
    uint32_t i, j, rows, cols;
    const float32_t *s;
    float32_t *d;
    if (pSrc == 0 || pDst == 0 || pSrc->pData == 0 || pDst->pData == 0) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    if (pSrc->numRows != pDst->numCols || pSrc->numCols != pDst->numRows) {
        return ARM_MATH_SIZE_MISMATCH;
    }
    rows = pSrc->numRows;
    cols = pSrc->numCols;
    s = pSrc->pData;
    d = pDst->pData;
    /* In place would overwrite elements not yet read (CMSIS leaves this unchecked). */
    if (arm_mat_trans_overlap(d, rows * cols, s, rows * cols)) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    for (i = 0u; i < rows; i++) {
        for (j = 0u; j < cols; j++) {
            d[j * rows + i] = s[i * cols + j];
        }
    }
    return ARM_MATH_SUCCESS;
}
