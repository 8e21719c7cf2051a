/* tilt_fusion.c - accelerometer + gyro roll/pitch with gyro-bias states (5.21, 5.22): the
 * accelerometer gate with its recovery time-out, and the start from the accelerometer. */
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

/* The steady-state (5.21) pattern: two decoupled [angle, bias] pairs,
 * A = [[1 a 0 0] [0 1 0 0] [0 0 1 c] [0 0 0 1]], B = [[b 0] [0 0] [0 d] [0 0]],
 * C = [[1 0 0 0] [0 0 1 0]], K = [[k0 0] [k1 0] [0 k2] [0 k3]]. */
static uint8_t has_tilt_shape(const kf_model_t *m)
{
    static const uint8_t a_zero[] = { 2, 3, 4, 6, 7, 8, 9, 12, 13, 14 };
    static const uint8_t b_zero[] = { 1, 2, 3, 4, 6, 7 };
    static const uint8_t k_zero[] = { 1, 3, 4, 6 };
    unsigned i;
    if (!m->steady || m->A[0] != 1.0f || m->A[5] != 1.0f || m->A[10] != 1.0f ||
        m->A[15] != 1.0f || m->C[0] != 1.0f || m->C[6] != 1.0f) {
        return 0u;
    }
    for (i = 0; i < sizeof(a_zero); i++) {
        if (m->A[a_zero[i]] != 0.0f) {
            return 0u;
        }
    }
    for (i = 0; i < sizeof(b_zero); i++) {
        if (m->B[b_zero[i]] != 0.0f) {
            return 0u;
        }
    }
    for (i = 0; i < sizeof(k_zero); i++) {
        if (m->K_ss[k_zero[i]] != 0.0f) {
            return 0u;
        }
    }
    for (i = 0; i < 8u; i++) {
        if (i != 0u && i != 6u && m->C[i] != 0.0f) {
            return 0u;
        }
    }
    return 1u;
}

arm_status tilt_fusion_init(tilt_fusion_t *tf, const kf_model_t *model, float gravity_m_s2,
                            float reject_m_s2, float recovery_s)
{
    const float ts = model->B[0];
    float n_samples, lo;
    if (model->n != 4u || model->m != 2u || model->p != 2u || !(reject_m_s2 >= 0.0f) ||
        !(recovery_s > 0.0f) || !(ts > 0.0f) || !(gravity_m_s2 > 0.0f)) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    n_samples = recovery_s / ts + 0.5f;
    if (!(n_samples < 4.0e9f)) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    memset(tf, 0, sizeof(*tf));
    tf->gravity_m_s2 = gravity_m_s2;
    tf->reject_m_s2 = reject_m_s2;
    tf->recovery_samples = (n_samples < 1.0f) ? 1u : (uint32_t)n_samples;
    lo = gravity_m_s2 - reject_m_s2;
    tf->norm_lo_sq = (lo > 0.0f) ? lo * lo : 0.0f;
    tf->norm_hi_sq = (gravity_m_s2 + reject_m_s2) * (gravity_m_s2 + reject_m_s2);
    tf->closed_form = has_tilt_shape(model);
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

/* | |a| - g | <= reject, as (g - r)^2 <= |a|^2 <= (g + r)^2 (no square root). */
static int norm_is_gravity(const tilt_fusion_t *tf, const float a[3])
{
    const float n2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    return n2 >= tf->norm_lo_sq && n2 <= tf->norm_hi_sq;
}

/* 1 when this sample's accelerometer update is to be applied. |a - g_body| <= r implies
 * | |a| - g | <= r (|g_body| = g), so while the estimate-based test passes the norm test
 * would add nothing; it decides only before the start and during a recovery. */
static int accept_accel(tilt_fusion_t *tf, const float a[3])
{
    const float r = tf->reject_m_s2;
    if (!(r > 0.0f)) {
        return 1;
    }
    if (!tf->primed || tf->recovering) {
        if (tf->primed && gravity_residual_sq(tf, a) <= r * r) {
            tf->recovering = 0u;            /* back within the gate: recovery over */
            tf->reject_run = 0u;
            return 1;
        }
        return norm_is_gravity(tf, a);
    }
    if (gravity_residual_sq(tf, a) <= r * r) {
        tf->reject_run = 0u;
        return 1;
    }
    if (++tf->reject_run >= tf->recovery_samples) {
        tf->recovering = 1u;                /* time-out: from the next sample on */
    }
    return 0;
}

/* kf_predict + kf_update (steady) written out for has_tilt_shape: the same operations in the
 * same order on the entries that are not structurally zero. Adding the general path's
 * zero products (0 * x) leaves a finite sum unchanged unless the sum is -0, which neither
 * path produces (each of kf.c's sums starts at +0), so the states are bit-identical
 * (tests/test_core_fastpaths.py checks it). */
static void closed_predict(kf_t *kf, const float u[2])
{
    const float *A = kf->model.A, *B = kf->model.B;
    float *x = kf->x;
    x[0] = x[0] + A[1] * x[1] + B[0] * u[0];
    x[2] = x[2] + A[11] * x[3] + B[5] * u[1];
}

static void closed_update(kf_t *kf, const float innov[2])
{
    const float *K = kf->model.K_ss;
    float *x = kf->x;
    x[0] += K[0] * innov[0];
    x[1] += K[2] * innov[0];
    x[2] += K[5] * innov[1];
    x[3] += K[7] * innov[1];
    kf->status = ARM_MATH_SUCCESS;
}

void tilt_fusion_step(tilt_fusion_t *tf, const float gyro_rad_s[3], const float accel_m_s2[3],
                      float *roll_rad, float *pitch_rad)
{
    /* u = [w_theta, w_psi]: pitch rate about body y, roll rate about body x (5.21). */
    const float u[2] = { gyro_rad_s[1], gyro_rad_s[0] };
    float roll_acc, pitch_acc, innov[2];

    if (tf->closed_form) {
        closed_predict(&tf->kf, u);
    } else {
        kf_predict(&tf->kf, u);
    }
    if (!accept_accel(tf, accel_m_s2)) {
        tf->rejected++;
    } else {
        attitude_from_accel(accel_m_s2, &roll_acc, &pitch_acc);
        if (!tf->primed) {
            /* Start at the measured tilt (+0.0f: never -0, as kf.c's sums). */
            tf->kf.x[0] = pitch_acc + 0.0f;
            tf->kf.x[2] = roll_acc + 0.0f;
            tf->primed = 1u;
        } else {
            innov[0] = fw_wrap_pi(pitch_acc - tf->kf.x[0]);
            innov[1] = fw_wrap_pi(roll_acc - tf->kf.x[2]);
            if (tf->closed_form) {
                closed_update(&tf->kf, innov);
            } else {
                (void)kf_update(&tf->kf, innov);   /* S = C P C' + R > 0 for R > 0 */
            }
        }
    }
    *pitch_rad = tf->kf.x[0];
    *roll_rad = tf->kf.x[2];
}
