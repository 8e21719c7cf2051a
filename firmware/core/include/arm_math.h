/* arm_math.h - the CMSIS-DSP float32 matrix subset the Kalman filters (5.8), (5.12)-(5.14) use, with
 * CMSIS's names, types and status codes, implemented portably in firmware/core/src/arm_mat_*.c.
 *
 * Drop-in rule: every name, type and argument order here is CMSIS-DSP's, so the real library
 * can be linked instead on the target. To do that, put CMSIS-DSP's Include/ directory before
 * firmware/core/include on the include path (the compiler then never reads this file) and
 * leave firmware/core/src/arm_mat_*.c out of the build (they define the same symbols).
 * If a real CMSIS-DSP arm_math.h or arm_math_types.h was already included, this file's body
 * is skipped (the #if below); including this file first and the real one after is an error
 * (two typedefs of float32_t), so do not mix them in one translation unit.
 *
 * Behaviour of this implementation (the real library may differ where marked "extension"):
 *  - Size checks are always on, as with CMSIS's ARM_MATH_MATRIX_CHECK defined: mismatched
 *    dimensions return ARM_MATH_SIZE_MISMATCH and leave pDst untouched.
 *  - Extension: a NULL instance or pData returns ARM_MATH_ARGUMENT_ERROR.
 *  - Extension: arm_mat_mult_f32 and arm_mat_trans_f32 return ARM_MATH_ARGUMENT_ERROR when
 *    the destination storage overlaps a source (CMSIS forbids it but does not check; the
 *    thesis's Appendix A code does `arm_mat_mult_f32(&A, &Pk, &Pk)`, which is such a bug).
 *  - arm_mat_add_f32, arm_mat_sub_f32 and arm_mat_scale_f32 may be used in place (pDst the
 *    same instance or the same pData as a source); partial overlap is not allowed.
 *  - arm_mat_inverse_f32: Gauss-Jordan with partial pivoting; the source is overwritten.
 *    Extensions: non-finite input -> ARM_MATH_NANINF; a pivot that is zero, subnormal or
 *    below ARM_MAT_INVERSE_REL_TOL times the size of its column (numerically singular in
 *    float32) -> ARM_MATH_SINGULAR. See arm_mat_inverse_f32.c.
 * Matrices are row-major: element (i, j) is pData[i * numCols + j].
 */
#ifndef FW_ARM_MATH_SUBSET_H
#define FW_ARM_MATH_SUBSET_H

/* Guards of the real CMSIS-DSP headers: up to v1.9 (_ARM_MATH_H, _ARM_MATH_TYPES_H_) and
 * from v1.10 (ARM_MATH_H, ARM_MATH_TYPES_H_). */
#if !defined(ARM_MATH_H) && !defined(_ARM_MATH_H) && \
    !defined(ARM_MATH_TYPES_H_) && !defined(_ARM_MATH_TYPES_H_)

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** 32-bit IEEE float, as CMSIS names it. */
typedef float float32_t;

/** Status of a CMSIS-DSP function (values as in CMSIS-DSP). */
typedef enum {
    ARM_MATH_SUCCESS = 0,                  /**< no error */
    ARM_MATH_ARGUMENT_ERROR = -1,          /**< one or more arguments are incorrect */
    ARM_MATH_LENGTH_ERROR = -2,            /**< length of data buffer is incorrect */
    ARM_MATH_SIZE_MISMATCH = -3,           /**< matrix dimensions do not fit the operation */
    ARM_MATH_NANINF = -4,                  /**< not-a-number or infinity in the input */
    ARM_MATH_SINGULAR = -5,                /**< the matrix is singular (cannot be inverted) */
    ARM_MATH_TEST_FAILURE = -6,            /**< test failed */
    ARM_MATH_DECOMPOSITION_FAILURE = -7    /**< a decomposition failed */
} arm_status;

/** A row-major float32 matrix viewing caller-owned storage of numRows * numCols floats. */
typedef struct {
    uint16_t numRows;     /**< number of rows */
    uint16_t numCols;     /**< number of columns */
    float32_t *pData;     /**< row-major data, numRows * numCols elements */
} arm_matrix_instance_f32;

/* Relative pivot threshold of arm_mat_inverse_f32, times the matrix order n: a pivot of
 * magnitude <= n * ARM_MAT_INVERSE_REL_TOL * (largest |element| of its working column) is
 * taken as zero. 8 * FLT_EPSILON: enough margin that float32 round-off left over from an
 * exactly dependent column is always caught (tests/test_arm_mat.py). */
#ifndef ARM_MAT_INVERSE_REL_TOL
#define ARM_MAT_INVERSE_REL_TOL (9.53674316e-07f)
#endif

/**
 * @brief Set up a matrix instance over existing storage (nothing is copied or cleared).
 * @param[out] S        instance to fill
 * @param[in]  nRows    number of rows
 * @param[in]  nColumns number of columns
 * @param[in]  pData    storage of nRows * nColumns floats, owned by the caller
 */
void arm_mat_init_f32(arm_matrix_instance_f32 *S, uint16_t nRows, uint16_t nColumns,
                      float32_t *pData);

/**
 * @brief pDst = pSrcA * pSrcB.
 * @param[in]  pSrcA m x n
 * @param[in]  pSrcB n x p
 * @param[out] pDst  m x p; must not overlap either source (checked: ARM_MATH_ARGUMENT_ERROR)
 * @return ARM_MATH_SUCCESS, ARM_MATH_SIZE_MISMATCH or ARM_MATH_ARGUMENT_ERROR
 */
arm_status arm_mat_mult_f32(const arm_matrix_instance_f32 *pSrcA,
                            const arm_matrix_instance_f32 *pSrcB,
                            arm_matrix_instance_f32 *pDst);

/**
 * @brief pDst = pSrcA + pSrcB, element by element.
 * @param[in]  pSrcA m x n
 * @param[in]  pSrcB m x n
 * @param[out] pDst  m x n; may be the same storage as pSrcA and/or pSrcB
 * @return ARM_MATH_SUCCESS, ARM_MATH_SIZE_MISMATCH or ARM_MATH_ARGUMENT_ERROR
 */
arm_status arm_mat_add_f32(const arm_matrix_instance_f32 *pSrcA,
                           const arm_matrix_instance_f32 *pSrcB,
                           arm_matrix_instance_f32 *pDst);

/**
 * @brief pDst = pSrcA - pSrcB, element by element.
 * @param[in]  pSrcA m x n
 * @param[in]  pSrcB m x n
 * @param[out] pDst  m x n; may be the same storage as pSrcA and/or pSrcB
 * @return ARM_MATH_SUCCESS, ARM_MATH_SIZE_MISMATCH or ARM_MATH_ARGUMENT_ERROR
 */
arm_status arm_mat_sub_f32(const arm_matrix_instance_f32 *pSrcA,
                           const arm_matrix_instance_f32 *pSrcB,
                           arm_matrix_instance_f32 *pDst);

/**
 * @brief pDst = pSrc^T.
 * @param[in]  pSrc m x n
 * @param[out] pDst n x m; must not overlap pSrc (checked: ARM_MATH_ARGUMENT_ERROR)
 * @return ARM_MATH_SUCCESS, ARM_MATH_SIZE_MISMATCH or ARM_MATH_ARGUMENT_ERROR
 */
arm_status arm_mat_trans_f32(const arm_matrix_instance_f32 *pSrc, arm_matrix_instance_f32 *pDst);

/**
 * @brief pDst = scale * pSrc.
 * @param[in]  pSrc  m x n
 * @param[in]  scale factor
 * @param[out] pDst  m x n; may be the same storage as pSrc
 * @return ARM_MATH_SUCCESS, ARM_MATH_SIZE_MISMATCH or ARM_MATH_ARGUMENT_ERROR
 */
arm_status arm_mat_scale_f32(const arm_matrix_instance_f32 *pSrc, float32_t scale,
                             arm_matrix_instance_f32 *pDst);

/**
 * @brief pDst = pSrc^-1 by Gauss-Jordan elimination with partial pivoting.
 * @param[in,out] pSrc n x n; SIDE EFFECT: its data is overwritten (reduced towards the
 *                     identity), as in CMSIS. Copy it first if you still need it.
 * @param[out]    pDst n x n; must not overlap pSrc. On any status other than
 *                     ARM_MATH_SUCCESS its contents are unspecified.
 * @return ARM_MATH_SUCCESS; ARM_MATH_SIZE_MISMATCH (not square, or pDst of another size);
 *         ARM_MATH_SINGULAR (zero, subnormal or relatively negligible pivot, also when that
 *         appears only after a row swap; or an inverse too large for float32);
 *         ARM_MATH_NANINF (NaN or infinity in pSrc); ARM_MATH_ARGUMENT_ERROR (NULL/overlap)
 */
arm_status arm_mat_inverse_f32(const arm_matrix_instance_f32 *pSrc, arm_matrix_instance_f32 *pDst);

/**
 * @brief pDst = pSrcMat * pVec (matrix times column vector). No status, as in CMSIS: the
 *        vector lengths are implied (numCols in, numRows out) and cannot be checked.
 * @param[in]  pSrcMat m x n
 * @param[in]  pVec    n floats
 * @param[out] pDst    m floats; must not overlap pVec or the matrix
 */
void arm_mat_vec_mult_f32(const arm_matrix_instance_f32 *pSrcMat, const float32_t *pVec,
                          float32_t *pDst);

#ifdef __cplusplus
}
#endif

#endif /* no real CMSIS-DSP header seen */
#endif /* FW_ARM_MATH_SUBSET_H */
