/* kf.h - linear Kalman filter, recursive (5.1.1) and steady-state (5.15) forms.
 *
 * Fixed-size storage (no malloc); the dimensions in use are n states, m outputs, p inputs.
 * Matrices are row-major float32, as arm_matrix_instance_f32 expects.
 * The innovation is supplied by the caller so that angle states can wrap it (Appendix A). */
#ifndef KF_H
#define KF_H

#include <stdint.h>
#include "arm_math.h"

#define KF_MAX_N 4
#define KF_MAX_M 2
#define KF_MAX_P 2

typedef struct {
    uint16_t n, m, p;                   /* states, outputs, inputs (p may be 0) */
    float A[KF_MAX_N * KF_MAX_N];       /* n x n */
    float B[KF_MAX_N * KF_MAX_P];       /* n x p */
    float C[KF_MAX_M * KF_MAX_N];       /* m x n */
    float Q[KF_MAX_N * KF_MAX_N];       /* n x n, process noise covariance (5.3) */
    float R[KF_MAX_M * KF_MAX_M];       /* m x m, measurement noise covariance (5.4) */
    float P0[KF_MAX_N * KF_MAX_N];      /* n x n, initial covariance */
    float K_ss[KF_MAX_N * KF_MAX_M];    /* n x m, steady-state measurement-update gain (5.12 at the DARE solution) */
    uint8_t steady;                     /* 1: x += K_ss * innovation, P unused; 0: recursive */
} kf_model_t;

typedef struct {
    kf_model_t model;
    float x[KF_MAX_N];                  /* a posteriori state after kf_update, a priori after kf_predict */
    float P[KF_MAX_N * KF_MAX_N];       /* covariance (recursive mode) */
    float K[KF_MAX_N * KF_MAX_M];       /* gain used by the last update */
    arm_status status;                  /* result of the last kf_update */
} kf_t;

/* Fills a model from flat row-major arrays (B and K_ss may be NULL: zeros), e.g. the
 * generated <NAME>_KF_*_INIT initializers of kalman_gains.h. */
void kf_model_set(kf_model_t *model, uint16_t n, uint16_t m, uint16_t p, const float *A,
                  const float *B, const float *C, const float *Q, const float *R,
                  const float *P0, const float *K_ss, uint8_t steady);
/* Copies the model, sets x = x0 (NULL: zeros) and P = P0. ARM_MATH_ARGUMENT_ERROR on bad sizes. */
arm_status kf_init(kf_t *kf, const kf_model_t *model, const float *x0);
/* x- = A x + B u ; P- = A P A' + Q  (u may be NULL when p == 0). */
void kf_predict(kf_t *kf, const float *u);
/* innovation[m] = y - C x- (the caller computes it; it may wrap angles). */
void kf_innovation(const kf_t *kf, const float *y, float *innovation);
/* Recursive: K = P- C' (C P- C' + R)^-1, x = x- + K innov, P = (I - K C) P- (5.13).
 * Steady: x = x- + K_ss innov. ARM_MATH_SINGULAR when C P C' + R cannot be inverted
 * (the state is then left at the prediction). */
arm_status kf_update(kf_t *kf, const float *innovation);

#endif
