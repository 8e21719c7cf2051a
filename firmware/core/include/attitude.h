/* attitude.h - angles from the accelerometer and magnetometer, tilt compensation and
 * gravity removal (4.10-4.14, 4.20-4.23). Angle names follow the thesis: roll psi,
 * pitch theta, yaw phi. */
#ifndef ATTITUDE_H
#define ATTITUDE_H

/* sin/cos of roll and pitch, computed once per sample and shared by the functions below. */
typedef struct {
    float sr, cr;           /* roll psi */
    float sp, cp;           /* pitch theta */
} attitude_trig_t;

void attitude_trig(float roll_rad, float pitch_rad, attitude_trig_t *t);
float attitude_mag_yaw_trig(const float mag[3], const attitude_trig_t *t);
void attitude_level_accel_trig(const float accel[3], const attitude_trig_t *t, float g_m_s2,
                               float level[3]);

/* Roll psi = atan2(a_y, a_z) (4.11) and pitch theta = atan2(-a_x, sqrt(a_y^2 + a_z^2)) (4.13). */
void attitude_from_accel(const float accel[3], float *roll_rad, float *pitch_rad);
/* Tilt-compensated magnetometer yaw (4.23), full range via atan2: phi = atan2(-B_yh, B_xh). */
float attitude_mag_yaw(const float mag[3], float roll_rad, float pitch_rad);
/* Gravity-free acceleration in the level (yaw-only) frame: de-rotates the calibrated specific
 * force by pitch and roll (as 4.21 does for B) and removes g on the vertical axis (4.9, 4.14). */
void attitude_level_accel(const float accel[3], float roll_rad, float pitch_rad, float g_m_s2,
                          float level[3]);

#endif
