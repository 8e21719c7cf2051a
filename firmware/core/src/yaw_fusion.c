/* yaw_fusion.c - gyro + magnetometer yaw with gyro-bias state (5.19, 5.20): predict with the gyro,
 * update with the magnetometer yaw, innovation and state wrapped to [-pi, pi) (Appendix A). */
#include <string.h>
#include "yaw_fusion.h"
#include "fw_math.h"
#include "kalman_gains.h"

void yaw_fusion_default_model(kf_model_t *model)
{
    static const float A[] = YAW_KF_A_INIT, B[] = YAW_KF_B_INIT, C[] = YAW_KF_C_INIT;
    static const float Q[] = YAW_KF_Q_INIT, R[] = YAW_KF_R_INIT, P0[] = YAW_KF_P0_INIT;
    static const float K[] = YAW_KF_K_INIT;
    kf_model_set(model, YAW_KF_N, YAW_KF_M, YAW_KF_P, A, B, C, Q, R, P0, K, YAW_KF_STEADY);
}

/* The steady (5.19) pattern: A = [[1 a] [0 1]], B = [b 0]', C = [1 0]. */
static uint8_t has_yaw_shape(const kf_model_t *m)
{
    return (uint8_t)(m->steady && m->A[0] == 1.0f && m->A[2] == 0.0f && m->A[3] == 1.0f &&
                     m->B[1] == 0.0f && m->C[0] == 1.0f && m->C[1] == 0.0f);
}

arm_status yaw_fusion_init(yaw_fusion_t *yf, const kf_model_t *model, float yaw0_rad)
{
    /* + 0.0f: the state is never -0, as none of kf.c's sums is (see yaw_fusion_step). */
    const float x0[2] = { fw_wrap_pi(yaw0_rad) + 0.0f, 0.0f };
    arm_status st;
    if (model->n != 2u || model->m != 1u || model->p != 1u) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    memset(yf, 0, sizeof(*yf));
    yf->gyro_only_rad = fw_wrap_pi(yaw0_rad);
    yf->mag_yaw_rad = yf->gyro_only_rad;
    st = kf_init(&yf->kf, model, x0);
    yf->closed_form = has_yaw_shape(model);
    return st;
}

float yaw_fusion_step(yaw_fusion_t *yf, float gyro_z_rad_s, float mag_yaw_rad)
{
    float innov;
    kf_t *kf = &yf->kf;
    /* B = [Ts, 0]': the gyro-only integral uses the same Ts as the filter. */
    yf->gyro_only_rad = fw_wrap_pi(yf->gyro_only_rad + kf->model.B[0] * gyro_z_rad_s);
    yf->mag_yaw_rad = mag_yaw_rad;

    if (yf->closed_form) {
        /* kf_predict + kf_update (steady) written out for has_yaw_shape: the same operations
         * on the entries that are not structurally zero; the general path's extra 0 * x terms
         * cannot change a finite sum that is not -0, so the bits are the same
         * (tests/test_core_fastpaths.py). */
        kf->x[0] = fw_wrap_pi(kf->x[0] + kf->model.A[1] * kf->x[1] + kf->model.B[0] * gyro_z_rad_s);
        innov = fw_wrap_pi(mag_yaw_rad - kf->x[0]);
        kf->x[0] += kf->model.K_ss[0] * innov;
        kf->x[1] += kf->model.K_ss[1] * innov;
        kf->status = ARM_MATH_SUCCESS;
    } else {
        kf_predict(kf, &gyro_z_rad_s);
        kf->x[0] = fw_wrap_pi(kf->x[0]);
        /* The magnetometer yaw lives in [-pi, pi] and so does the state: the shortest way round. */
        innov = fw_wrap_pi(mag_yaw_rad - kf->x[0]);
        (void)kf_update(kf, &innov);       /* m = 1: S = P00 + R > 0 for R > 0 */
    }
    kf->x[0] = fw_wrap_pi(kf->x[0]);
    return kf->x[0];
}
