/* arm_mat_mult_f32.c - matrix product (CMSIS-DSP API), e.g. A x (5.1) and A P A' (5.14). */
#include <stdint.h>
#include "arm_math.h"

/* 1 when the n-float block at p and the m-float block at q share storage. Compared as
 * integers: relational operators on pointers into different objects are undefined in C. */
static int arm_mat_mult_overlap(const float32_t *p, uint32_t n, const float32_t *q, uint32_t m)
{
    uintptr_t p0 = (uintptr_t)p, q0 = (uintptr_t)q;
    uintptr_t p1 = p0 + (uintptr_t)n * sizeof(float32_t);
    uintptr_t q1 = q0 + (uintptr_t)m * sizeof(float32_t);
    return n != 0u && m != 0u && p0 < q1 && q0 < p1;
}

arm_status arm_mat_mult_f32(const arm_matrix_instance_f32 *pSrcA,
                            const arm_matrix_instance_f32 *pSrcB,
                            arm_matrix_instance_f32 *pDst)
{
    uint32_t i, j, k, rows, inner, cols, nA, nB, nD;
    const float32_t *a, *b;
    float32_t *d;
    if (pSrcA == 0 || pSrcB == 0 || pDst == 0 ||
        pSrcA->pData == 0 || pSrcB->pData == 0 || pDst->pData == 0) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    if (pSrcA->numCols != pSrcB->numRows || pSrcA->numRows != pDst->numRows ||
        pSrcB->numCols != pDst->numCols) {
        return ARM_MATH_SIZE_MISMATCH;
    }
    rows = pSrcA->numRows;
    inner = pSrcA->numCols;
    cols = pSrcB->numCols;
    a = pSrcA->pData;
    b = pSrcB->pData;
    d = pDst->pData;
    nA = rows * inner;
    nB = inner * cols;
    nD = rows * cols;
    /* Writing d[i][j] while a row of A or a column of B is still to be read would corrupt
     * the product (CMSIS leaves this unchecked). */
    if (arm_mat_mult_overlap(d, nD, a, nA) || arm_mat_mult_overlap(d, nD, b, nB)) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    for (i = 0u; i < rows; i++) {
        for (j = 0u; j < cols; j++) {
            /* One accumulator, k ascending: the same rounding sequence as CMSIS's plain C. */
            float32_t sum = 0.0f;
            for (k = 0u; k < inner; k++) {
                sum += a[i * inner + k] * b[k * cols + j];
            }
            d[i * cols + j] = sum;
        }
    }
    return ARM_MATH_SUCCESS;
}
