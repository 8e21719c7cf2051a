/* odometry.h - differential-drive dead reckoning from encoder counts (2.5, 2.6). */
#ifndef ODOMETRY_H
#define ODOMETRY_H

#include <stdint.h>
#include "imu_types.h"

typedef struct {
    float wheel_base_m;
    float wheel_radius_m;
    float counts_per_rev;
} odometry_params_t;

typedef struct {
    odometry_params_t prm;
    float pose[3];              /* x_m, y_m, phi_rad (phi unwrapped) */
    float v_m_s, w_rad_s;       /* velocities measured over the last step */
    encoder_sample_t last;
    uint8_t primed;             /* 0 until the first encoder sample sets 'last' */
} odometry_t;

void odometry_default_params(odometry_params_t *prm);
void odometry_init(odometry_t *od, const odometry_params_t *prm, const float pose0[3]);
/* One control step of dt_s: wheel rim distances from the count deltas, v = (d_r + d_l)/(2 dt),
 * w = (d_r - d_l)/(L dt), then p += dt J(phi) [v w]' with phi = heading_rad (2.5). Pass the
 * odometry's own pose[2] as heading for pure odometry, or the fused yaw. */
void odometry_step(odometry_t *od, const encoder_sample_t *enc, float heading_rad, float dt_s);

#endif
