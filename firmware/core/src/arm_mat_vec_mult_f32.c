/* arm_mat_vec_mult_f32.c - matrix times vector (CMSIS-DSP API), e.g. x- = A x (5.1). */
#include "arm_math.h"

void arm_mat_vec_mult_f32(const arm_matrix_instance_f32 *pSrcMat, const float32_t *pVec,
                          float32_t *pDst)
{
    uint32_t i, j, rows, cols;
    const float32_t *m;
    /* No status to report (the CMSIS signature is void): refuse silently rather than crash. */
    if (pSrcMat == 0 || pSrcMat->pData == 0 || pVec == 0 || pDst == 0) {
        return;
    }
    rows = pSrcMat->numRows;
    cols = pSrcMat->numCols;
    m = pSrcMat->pData;
    for (i = 0u; i < rows; i++) {
        float32_t sum = 0.0f;
        for (j = 0u; j < cols; j++) {
            sum += m[i * cols + j] * pVec[j];
        }
        pDst[i] = sum;
    }
}
