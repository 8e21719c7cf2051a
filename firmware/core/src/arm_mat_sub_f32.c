/* arm_mat_sub_f32.c - element-wise matrix difference (CMSIS-DSP API), e.g. the innovation y - C x- (5.8). */
#include "arm_math.h"

arm_status arm_mat_sub_f32(const arm_matrix_instance_f32 *pSrcA,
                           const arm_matrix_instance_f32 *pSrcB,
                           arm_matrix_instance_f32 *pDst)
{
    uint32_t i, count;
    if (pSrcA == 0 || pSrcB == 0 || pDst == 0 ||
        pSrcA->pData == 0 || pSrcB->pData == 0 || pDst->pData == 0) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    if (pSrcA->numRows != pSrcB->numRows || pSrcA->numCols != pSrcB->numCols ||
        pSrcA->numRows != pDst->numRows || pSrcA->numCols != pDst->numCols) {
        return ARM_MATH_SIZE_MISMATCH;
    }
    count = (uint32_t)pSrcA->numRows * pSrcA->numCols;
    /* Element i is read before it is written, so pDst may alias either source exactly. */
    for (i = 0u; i < count; i++) {
        pDst->pData[i] = pSrcA->pData[i] - pSrcB->pData[i];
    }
    return ARM_MATH_SUCCESS;
}
