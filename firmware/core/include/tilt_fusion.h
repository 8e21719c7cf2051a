/* tilt_fusion.h - accelerometer + gyro roll/pitch with bias states (5.21, 5.22), with the
 * accelerometer update skipped while the specific force is not gravity alone. */
#ifndef TILT_FUSION_H
#define TILT_FUSION_H

#include "kf.h"

typedef struct {
    kf_t kf;                /* x = [theta, b_theta, psi, b_psi] */
    float gravity_m_s2;
    float reject_m_s2;      /* skip the update when |a - g_body(estimate)| > this (0: never) */
    uint32_t rejected;      /* samples whose accelerometer update was skipped */
} tilt_fusion_t;

void tilt_fusion_default_model(kf_model_t *model);
arm_status tilt_fusion_init(tilt_fusion_t *tf, const kf_model_t *model, float gravity_m_s2,
                            float reject_m_s2);
/* Predict with the calibrated gyro y (pitch rate) and x (roll rate), update with the
 * accelerometer pitch and roll (4.11, 4.13). (4.11)/(4.13) hold only when the accelerometer
 * measures gravity alone: while the robot accelerates (or is kicked) the measured "tilt" is
 * a/g, and following it would make the gravity removal (4.9) cancel the very acceleration the
 * displacement estimate needs. So when the specific force differs from the gravity expected
 * at the predicted attitude by more than reject_m_s2, the update is skipped and the gyro
 * carries the attitude. */
void tilt_fusion_step(tilt_fusion_t *tf, const float gyro_rad_s[3], const float accel_m_s2[3],
                      float *roll_rad, float *pitch_rad);

#endif
