/* tilt_fusion.h - accelerometer + gyro roll/pitch with bias states (5.21, 5.22). */
#ifndef TILT_FUSION_H
#define TILT_FUSION_H

#include "kf.h"

typedef struct {
    kf_t kf;                /* x = [theta, b_theta, psi, b_psi] */
} tilt_fusion_t;

void tilt_fusion_default_model(kf_model_t *model);
arm_status tilt_fusion_init(tilt_fusion_t *tf, const kf_model_t *model);
/* Predict with the calibrated gyro y (pitch rate) and x (roll rate), update with the
 * accelerometer pitch and roll (4.11, 4.13). */
void tilt_fusion_step(tilt_fusion_t *tf, const float gyro_rad_s[3], const float accel_m_s2[3],
                      float *roll_rad, float *pitch_rad);

#endif
