/* kf.c - linear Kalman filter: recursive predict/update (5.1.1) and the steady-state gain
 * form (5.15) used by the thesis firmware. */
#include <string.h>
#include "kf.h"

static void mat(arm_matrix_instance_f32 *m, uint16_t rows, uint16_t cols, float *data)
{
    arm_mat_init_f32(m, rows, cols, data);
}

arm_status kf_init(kf_t *kf, const kf_model_t *model, const float *x0)
{
    if (model->n == 0u || model->n > KF_MAX_N || model->m == 0u || model->m > KF_MAX_M ||
        model->p > KF_MAX_P) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    memset(kf, 0, sizeof(*kf));
    kf->model = *model;
    if (x0 != NULL) {
        memcpy(kf->x, x0, sizeof(float) * model->n);
    }
    memcpy(kf->P, model->P0, sizeof(float) * model->n * model->n);
    memcpy(kf->K, model->K_ss, sizeof(float) * model->n * model->m);
    return ARM_MATH_SUCCESS;
}

void kf_predict(kf_t *kf, const float *u)
{
    const kf_model_t *md = &kf->model;
    const uint16_t n = md->n;
    float xp[KF_MAX_N];
    uint16_t i, j;

    for (i = 0; i < n; i++) {
        float acc = 0.0f;
        for (j = 0; j < n; j++) {
            acc += md->A[i * n + j] * kf->x[j];
        }
        if (u != NULL) {
            for (j = 0; j < md->p; j++) {
                acc += md->B[i * md->p + j] * u[j];
            }
        }
        xp[i] = acc;
    }
    memcpy(kf->x, xp, sizeof(float) * n);

    if (!md->steady) {
        /* P- = A P A' + Q (5.14) */
        float AP[KF_MAX_N * KF_MAX_N], At[KF_MAX_N * KF_MAX_N], APAt[KF_MAX_N * KF_MAX_N];
        arm_matrix_instance_f32 mA, mP, mAP, mAt, mAPAt, mQ;
        mat(&mA, n, n, (float *)md->A);
        mat(&mP, n, n, kf->P);
        mat(&mAP, n, n, AP);
        mat(&mAt, n, n, At);
        mat(&mAPAt, n, n, APAt);
        mat(&mQ, n, n, (float *)md->Q);
        (void)arm_mat_mult_f32(&mA, &mP, &mAP);
        (void)arm_mat_trans_f32(&mA, &mAt);
        (void)arm_mat_mult_f32(&mAP, &mAt, &mAPAt);
        (void)arm_mat_add_f32(&mAPAt, &mQ, &mP);
    }
}

void kf_innovation(const kf_t *kf, const float *y, float *innovation)
{
    const kf_model_t *md = &kf->model;
    uint16_t i, j;
    for (i = 0; i < md->m; i++) {
        float acc = 0.0f;
        for (j = 0; j < md->n; j++) {
            acc += md->C[i * md->n + j] * kf->x[j];
        }
        innovation[i] = y[i] - acc;
    }
}

arm_status kf_update(kf_t *kf, const float *innovation)
{
    const kf_model_t *md = &kf->model;
    const uint16_t n = md->n, m = md->m;
    uint16_t i, j;

    if (!md->steady) {
        /* K = P- C' (C P- C' + R)^-1 (5.12); P = (I - K C) P- (5.13) */
        float Ct[KF_MAX_N * KF_MAX_M], PCt[KF_MAX_N * KF_MAX_M], CPCt[KF_MAX_M * KF_MAX_M];
        float S[KF_MAX_M * KF_MAX_M], Sinv[KF_MAX_M * KF_MAX_M];
        float KC[KF_MAX_N * KF_MAX_N], IKC[KF_MAX_N * KF_MAX_N], Pn[KF_MAX_N * KF_MAX_N];
        arm_matrix_instance_f32 mC, mCt, mP, mPCt, mCPCt, mR, mS, mSinv, mK, mKC, mIKC, mPn;
        arm_status st;

        mat(&mC, m, n, (float *)md->C);
        mat(&mCt, n, m, Ct);
        mat(&mP, n, n, kf->P);
        mat(&mPCt, n, m, PCt);
        mat(&mCPCt, m, m, CPCt);
        mat(&mR, m, m, (float *)md->R);
        mat(&mS, m, m, S);
        mat(&mSinv, m, m, Sinv);
        mat(&mK, n, m, kf->K);
        mat(&mKC, n, n, KC);
        mat(&mIKC, n, n, IKC);
        mat(&mPn, n, n, Pn);

        (void)arm_mat_trans_f32(&mC, &mCt);
        (void)arm_mat_mult_f32(&mP, &mCt, &mPCt);
        (void)arm_mat_mult_f32(&mC, &mPCt, &mCPCt);
        (void)arm_mat_add_f32(&mCPCt, &mR, &mS);
        st = arm_mat_inverse_f32(&mS, &mSinv);     /* destroys S */
        kf->status = st;
        if (st != ARM_MATH_SUCCESS) {
            return st;
        }
        (void)arm_mat_mult_f32(&mPCt, &mSinv, &mK);
        (void)arm_mat_mult_f32(&mK, &mC, &mKC);
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                IKC[i * n + j] = ((i == j) ? 1.0f : 0.0f) - KC[i * n + j];
            }
        }
        (void)arm_mat_mult_f32(&mIKC, &mP, &mPn);
        /* Keep P symmetric: (I - KC)P is only symmetric in exact arithmetic. */
        for (i = 0; i < n; i++) {
            kf->P[i * n + i] = Pn[i * n + i];
            for (j = (uint16_t)(i + 1u); j < n; j++) {
                float s = 0.5f * (Pn[i * n + j] + Pn[j * n + i]);
                kf->P[i * n + j] = s;
                kf->P[j * n + i] = s;
            }
        }
    }
    /* x = x- + K innovation (5.8) */
    for (i = 0; i < n; i++) {
        float acc = 0.0f;
        for (j = 0; j < m; j++) {
            acc += kf->K[i * m + j] * innovation[j];
        }
        kf->x[i] += acc;
    }
    kf->status = ARM_MATH_SUCCESS;
    return ARM_MATH_SUCCESS;
}
