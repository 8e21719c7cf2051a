/* accel_integrator.c - accelerometer double integration (5.23, 5.24) per navigation axis with the
 * threshold discriminator and zero-velocity update (ZVU) of 6.1.2. */
#include <float.h>
#include <string.h>
#include "accel_integrator.h"
#include "fw_math.h"
#include "kalman_gains.h"

void accel_integrator_default_model(kf_model_t *model, accel_conditioner_t *cond)
{
    static const float A[] = ACCEL_KF_A_INIT, C[] = ACCEL_KF_C_INIT, Q[] = ACCEL_KF_Q_INIT;
    static const float R[] = ACCEL_KF_R_INIT, P0[] = ACCEL_KF_P0_INIT;
    /* (5.23) has unobservable unstable modes: no steady-state gain, recursive only. */
    kf_model_set(model, ACCEL_KF_N, ACCEL_KF_M, 0u, A, NULL, C, Q, R, P0, NULL, 0u);
    cond->discriminator_m_s2 = ACCEL_KF_DISCRIMINATOR_M_S2;
    cond->zvu_buffer = ACCEL_KF_ZVU_BUFFER;
}

/* A = [[1, a, b], [0, 1, c], [0, 0, 1]] and C = [0, 0, 1], the shape of (5.23) at any T_s. */
static uint8_t has_integrator_shape(const kf_model_t *m)
{
    const float *A = m->A;
    return (uint8_t)(m->p == 0u && A[0] == 1.0f && A[3] == 0.0f && A[4] == 1.0f &&
                     A[6] == 0.0f && A[7] == 0.0f && A[8] == 1.0f && m->C[0] == 0.0f &&
                     m->C[1] == 0.0f && m->C[2] == 1.0f);
}

arm_status accel_integrator_init(accel_integrator_t *ai, const kf_model_t *model,
                                 const accel_conditioner_t *cond)
{
    int i;
    if (model->n != 3u || model->m != 1u || cond->zvu_buffer == 0u ||
        cond->zvu_buffer > ACCEL_ZVU_MAX) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    memset(ai, 0, sizeof(*ai));
    for (i = 0; i < 2; i++) {
        arm_status st = kf_init(&ai->axis[i].kf, model, NULL);
        if (st != ARM_MATH_SUCCESS) {
            return st;
        }
        ai->axis[i].cond = *cond;
        ai->axis[i].structured = has_integrator_shape(model);
    }
    return ARM_MATH_SUCCESS;
}

/* The recursive KF steps (5.1.1) written out for the (5.23) shape: P- = A P A' + Q touches
 * 6 distinct entries of the symmetric P, and C = [0 0 1] makes the update a column of P
 * over a scalar. About 40 multiply-adds instead of the ~120 of the general n = 3 loops; the
 * same C source runs on the host and the target, so results stay bit-identical. */
static void integrator_kf_step(kf_t *kf, float y)
{
    const float *A = kf->model.A, *Q = kf->model.Q;
    const float a = A[1], b = A[2], c = A[5];
    float *x = kf->x, *P = kf->P;
    float t00, t01, t02, t11, t12, t22, p00, p01, p02, p11, p12, p22, S, k0, k1, k2, innov;

    x[0] = x[0] + a * x[1] + b * x[2];
    x[1] = x[1] + c * x[2];
    t00 = P[0] + a * P[1] + b * P[2];       /* T = A P */
    t01 = P[1] + a * P[4] + b * P[5];
    t02 = P[2] + a * P[5] + b * P[8];
    t11 = P[4] + c * P[5];
    t12 = P[5] + c * P[8];
    t22 = P[8];
    p00 = t00 + a * t01 + b * t02 + Q[0];   /* P- = T A' + Q */
    p01 = t01 + c * t02 + Q[1];
    p02 = t02 + Q[2];
    p11 = t11 + c * t12 + Q[4];
    p12 = t12 + Q[5];
    p22 = t22 + Q[8];

    S = p22 + kf->model.R[0];
    if (!(S > 0.0f)) {
        kf->status = ARM_MATH_SINGULAR;
        return;
    }
    k2 = 1.0f / S;
    k0 = p02 * k2;                          /* K = P- C' / S */
    k1 = p12 * k2;
    k2 = p22 * k2;
    innov = y - x[2];
    x[0] += k0 * innov;
    x[1] += k1 * innov;
    x[2] += k2 * innov;
    P[0] = p00 - k0 * p02;                  /* P = P- - K C P- */
    P[1] = P[3] = p01 - k0 * p12;
    P[2] = P[6] = p02 - k0 * p22;
    P[4] = p11 - k1 * p12;
    P[5] = P[7] = p12 - k1 * p22;
    P[8] = p22 - k2 * p22;
    kf->K[0] = k0;
    kf->K[1] = k1;
    kf->K[2] = k2;
    kf->status = ARM_MATH_SUCCESS;
}

static float axis_step(accel_axis_t *ax, float a_m_s2)
{
    /* Discriminator: accelerations below the threshold are noise or bias, not motion. */
    const float a = (fw_fabsf(a_m_s2) < ax->cond.discriminator_m_s2) ? 0.0f : a_m_s2;

    if (ax->structured) {
        integrator_kf_step(&ax->kf, a);
    } else {
        float innov;
        kf_predict(&ax->kf, NULL);
        kf_innovation(&ax->kf, &a, &innov);
        (void)kf_update(&ax->kf, &innov);
    }
    /* With the discriminator's zeros as measurements the acceleration state decays by (1 - k2)
     * a sample and passes through the subnormal range (below FLT_MIN) on most samples; x86
     * handles subnormals in microcode, about twice the cost of the whole host step. Flush it:
     * the value is below 1.2e-38 m/s^2, far under any result's resolution, and the same C
     * decides on both targets, so host and Cortex-M4 stay bit-identical. */
    if (ax->kf.x[2] < FLT_MIN && ax->kf.x[2] > -FLT_MIN) {
        ax->kf.x[2] = 0.0f;
    }

    /* ZVU: N consecutive zero accelerations mean the body is not accelerating: the integrated
     * velocity is drift, so it is reset (the position keeps what was integrated). */
    if (a == 0.0f) {
        if (ax->zero_run < ax->cond.zvu_buffer) {
            ax->zero_run++;
        }
    } else {
        ax->zero_run = 0u;
    }
    if (ax->zero_run >= ax->cond.zvu_buffer) {
        ax->kf.x[1] = 0.0f;
    }
    return ax->kf.x[0];
}

void accel_integrator_step(accel_integrator_t *ai, const float a_nav_m_s2[2], float disp_m[2])
{
    disp_m[0] = axis_step(&ai->axis[0], a_nav_m_s2[0]);
    disp_m[1] = axis_step(&ai->axis[1], a_nav_m_s2[1]);
}
