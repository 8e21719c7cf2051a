/* arm_mat_init_f32.c - matrix instance setup (CMSIS-DSP API), used by the filters (5.8)-(5.14). */
#include "arm_math.h"

void arm_mat_init_f32(arm_matrix_instance_f32 *S, uint16_t nRows, uint16_t nColumns,
                      float32_t *pData)
{
    if (S == 0) {
        return;
    }
    S->numRows = nRows;
    S->numCols = nColumns;
    S->pData = pData;
}
