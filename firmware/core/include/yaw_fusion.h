/* yaw_fusion.h - gyro + magnetometer yaw with gyro-bias state (5.19, 5.20), steady-state or
 * recursive Kalman filter, angle wrap as in Appendix A. */
#ifndef YAW_FUSION_H
#define YAW_FUSION_H

#include "kf.h"

typedef struct {
    kf_t kf;                /* x = [phi, b_phi] */
    float gyro_only_rad;    /* pure gyro integration, for comparison (Fig. 19) */
    float mag_yaw_rad;      /* last magnetometer yaw measurement */
    uint8_t closed_form;    /* 1: steady (5.19) shape: the KF steps written out (same bits) */
} yaw_fusion_t;

/* Generated defaults (kalman_gains.h) into model. */
void yaw_fusion_default_model(kf_model_t *model);
arm_status yaw_fusion_init(yaw_fusion_t *yf, const kf_model_t *model, float yaw0_rad);
/* One sample: predict with the calibrated z gyro rate, update with the magnetometer yaw.
 * The innovation is wrapped to [-pi, pi]; the yaw state is kept in [-pi, pi). Returns yaw. */
float yaw_fusion_step(yaw_fusion_t *yf, float gyro_z_rad_s, float mag_yaw_rad);

#endif
