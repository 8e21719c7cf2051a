/* tilt_fusion.c - accelerometer + gyro roll/pitch with gyro-bias states (5.21, 5.22). */
#include <string.h>
#include "tilt_fusion.h"
#include "attitude.h"
#include "fw_math.h"
#include "kalman_gains.h"

void tilt_fusion_default_model(kf_model_t *model)
{
    static const float A[] = TILT_KF_A_INIT, B[] = TILT_KF_B_INIT, C[] = TILT_KF_C_INIT;
    static const float Q[] = TILT_KF_Q_INIT, R[] = TILT_KF_R_INIT, P0[] = TILT_KF_P0_INIT;
    static const float K[] = TILT_KF_K_INIT;
    kf_model_set(model, TILT_KF_N, TILT_KF_M, TILT_KF_P, A, B, C, Q, R, P0, K, TILT_KF_STEADY);
}

arm_status tilt_fusion_init(tilt_fusion_t *tf, const kf_model_t *model, float gravity_m_s2,
                            float reject_m_s2)
{
    if (model->n != 4u || model->m != 2u || model->p != 2u || !(reject_m_s2 >= 0.0f)) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    memset(tf, 0, sizeof(*tf));
    tf->gravity_m_s2 = gravity_m_s2;
    tf->reject_m_s2 = reject_m_s2;
    return kf_init(&tf->kf, model, NULL);
}

/* |a - g_body|^2 with g_body = g [-sin(theta), sin(psi) cos(theta), cos(psi) cos(theta)] (4.10). */
static float gravity_residual_sq(const tilt_fusion_t *tf, const float a[3])
{
    float sp, cp, sr, cr, d0, d1, d2;
    fw_sincosf(tf->kf.x[0], &sp, &cp);
    fw_sincosf(tf->kf.x[2], &sr, &cr);
    d0 = a[0] + tf->gravity_m_s2 * sp;
    d1 = a[1] - tf->gravity_m_s2 * sr * cp;
    d2 = a[2] - tf->gravity_m_s2 * cr * cp;
    return d0 * d0 + d1 * d1 + d2 * d2;
}

void tilt_fusion_step(tilt_fusion_t *tf, const float gyro_rad_s[3], const float accel_m_s2[3],
                      float *roll_rad, float *pitch_rad)
{
    /* u = [w_theta, w_psi]: pitch rate about body y, roll rate about body x (5.21). */
    const float u[2] = { gyro_rad_s[1], gyro_rad_s[0] };
    float roll_acc, pitch_acc, innov[2];

    kf_predict(&tf->kf, u);
    if (tf->reject_m_s2 > 0.0f &&
        gravity_residual_sq(tf, accel_m_s2) > tf->reject_m_s2 * tf->reject_m_s2) {
        tf->rejected++;
        *pitch_rad = tf->kf.x[0];
        *roll_rad = tf->kf.x[2];
        return;
    }
    attitude_from_accel(accel_m_s2, &roll_acc, &pitch_acc);
    innov[0] = fw_wrap_pi(pitch_acc - tf->kf.x[0]);
    innov[1] = fw_wrap_pi(roll_acc - tf->kf.x[2]);
    (void)kf_update(&tf->kf, innov);       /* S = C P C' + R is diagonal-dominant for R > 0 */
    *pitch_rad = tf->kf.x[0];
    *roll_rad = tf->kf.x[2];
}
