/* arm_mat_scale_f32.c - matrix times scalar (CMSIS-DSP API), e.g. Q = q Gamma Gamma' of (5.20). */
#include "arm_math.h"

arm_status arm_mat_scale_f32(const arm_matrix_instance_f32 *pSrc, float32_t scale,
                             arm_matrix_instance_f32 *pDst)
{
    uint32_t i, count;
    if (pSrc == 0 || pDst == 0 || pSrc->pData == 0 || pDst->pData == 0) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    if (pSrc->numRows != pDst->numRows || pSrc->numCols != pDst->numCols) {
        return ARM_MATH_SIZE_MISMATCH;
    }
    count = (uint32_t)pSrc->numRows * pSrc->numCols;
    /* Element i is read before it is written, so pDst may alias pSrc exactly. */
    for (i = 0u; i < count; i++) {
        pDst->pData[i] = pSrc->pData[i] * scale;
    }
    return ARM_MATH_SUCCESS;
}
