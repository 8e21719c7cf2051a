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

arm_status yaw_fusion_init(yaw_fusion_t *yf, const kf_model_t *model, float yaw0_rad)
{
    const float x0[2] = { fw_wrap_pi(yaw0_rad), 0.0f };
    if (model->n != 2u || model->m != 1u || model->p != 1u) {
        return ARM_MATH_ARGUMENT_ERROR;
    }
    memset(yf, 0, sizeof(*yf));
    yf->gyro_only_rad = x0[0];
    yf->mag_yaw_rad = x0[0];
    return kf_init(&yf->kf, model, x0);
}

float yaw_fusion_step(yaw_fusion_t *yf, float gyro_z_rad_s, float mag_yaw_rad)
{
    float innov;
    /* B = [Ts, 0]': the gyro-only integral uses the same Ts as the filter. */
    yf->gyro_only_rad = fw_wrap_pi(yf->gyro_only_rad + yf->kf.model.B[0] * gyro_z_rad_s);
    yf->mag_yaw_rad = mag_yaw_rad;

    kf_predict(&yf->kf, &gyro_z_rad_s);
    yf->kf.x[0] = fw_wrap_pi(yf->kf.x[0]);
    /* The magnetometer yaw lives in [-pi, pi] and so does the state: the shortest way round. */
    innov = fw_wrap_pi(mag_yaw_rad - yf->kf.x[0]);
    (void)kf_update(&yf->kf, &innov);      /* m = 1: S = P00 + R > 0 for R > 0 */
    yf->kf.x[0] = fw_wrap_pi(yf->kf.x[0]);
    return yf->kf.x[0];
}
