/* cdef of firmware/core/include/arm_math.h: the CMSIS-DSP matrix subset (types, status codes,
 * functions). Enum values and the tolerance come from the compiler, never retyped here. */
typedef float float32_t;

typedef enum {
    ARM_MATH_SUCCESS = ...,
    ARM_MATH_ARGUMENT_ERROR = ...,
    ARM_MATH_LENGTH_ERROR = ...,
    ARM_MATH_SIZE_MISMATCH = ...,
    ARM_MATH_NANINF = ...,
    ARM_MATH_SINGULAR = ...,
    ARM_MATH_TEST_FAILURE = ...,
    ARM_MATH_DECOMPOSITION_FAILURE = ...
} arm_status;

typedef struct {
    uint16_t numRows;
    uint16_t numCols;
    float32_t *pData;
} arm_matrix_instance_f32;

static const float ARM_MAT_INVERSE_REL_TOL;

void arm_mat_init_f32(arm_matrix_instance_f32 *S, uint16_t nRows, uint16_t nColumns,
                      float32_t *pData);
arm_status arm_mat_mult_f32(const arm_matrix_instance_f32 *pSrcA,
                            const arm_matrix_instance_f32 *pSrcB, arm_matrix_instance_f32 *pDst);
arm_status arm_mat_add_f32(const arm_matrix_instance_f32 *pSrcA,
                           const arm_matrix_instance_f32 *pSrcB, arm_matrix_instance_f32 *pDst);
arm_status arm_mat_sub_f32(const arm_matrix_instance_f32 *pSrcA,
                           const arm_matrix_instance_f32 *pSrcB, arm_matrix_instance_f32 *pDst);
arm_status arm_mat_trans_f32(const arm_matrix_instance_f32 *pSrc, arm_matrix_instance_f32 *pDst);
arm_status arm_mat_scale_f32(const arm_matrix_instance_f32 *pSrc, float32_t scale,
                             arm_matrix_instance_f32 *pDst);
arm_status arm_mat_inverse_f32(const arm_matrix_instance_f32 *pSrc, arm_matrix_instance_f32 *pDst);
void arm_mat_vec_mult_f32(const arm_matrix_instance_f32 *pSrcMat, const float32_t *pVec,
                          float32_t *pDst);
