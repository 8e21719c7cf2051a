/* accel_integrator.c - accelerometer double integration (5.23, 5.24) per navigation axis with the
 * threshold discriminator and zero-velocity update (ZVU) of 6.1.2. */
#include <string.h>
#include "accel_integrator.h"
#include "fw_math.h"
#include "kalman_gains.h"

void accel_integrator_default_model(kf_model_t *model, accel_conditioner_t *cond)
{
    static const float A[] = ACCEL_KF_A_INIT;
    static const float C[] = ACCEL_KF_C_INIT;
    static const float Q[] = ACCEL_KF_Q_INIT;
    static const float R[] = ACCEL_KF_R_INIT;
    static const float P0[] = ACCEL_KF_P0_INIT;
    memset(model, 0, sizeof(*model));
    model->n = ACCEL_KF_N;
    model->m = ACCEL_KF_M;
    model->p = 0u;
    memcpy(model->A, A, sizeof(A));
    memcpy(model->C, C, sizeof(C));
    memcpy(model->Q, Q, sizeof(Q));
    memcpy(model->R, R, sizeof(R));
    memcpy(model->P0, P0, sizeof(P0));
    model->steady = 0u;    /* (5.23) has unobservable unstable modes: no steady-state gain */
    cond->discriminator_m_s2 = ACCEL_KF_DISCRIMINATOR_M_S2;
    cond->zvu_buffer = ACCEL_KF_ZVU_BUFFER;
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
    }
    return ARM_MATH_SUCCESS;
}

static float axis_step(accel_axis_t *ax, float a_m_s2)
{
    /* Discriminator: accelerations below the threshold are noise or bias, not motion. */
    const float a = (fw_fabsf(a_m_s2) < ax->cond.discriminator_m_s2) ? 0.0f : a_m_s2;
    float innov;

    kf_predict(&ax->kf, NULL);
    kf_innovation(&ax->kf, &a, &innov);
    (void)kf_update(&ax->kf, &innov);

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
