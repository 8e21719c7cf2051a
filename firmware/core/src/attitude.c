/* attitude.c - accelerometer roll/pitch (4.11, 4.13), tilt-compensated magnetometer yaw
 * (4.21-4.23) and gravity removal in the level frame (4.9, 4.14). */
#include "attitude.h"
#include "fw_math.h"

void attitude_from_accel(const float accel[3], float *roll_rad, float *pitch_rad)
{
    const float ax = accel[0], ay = accel[1], az = accel[2];
    /* atan2 rather than atan keeps the quadrant (the thesis's atan is the same for |angle| < pi/2). */
    *roll_rad = fw_atan2f(ay, az);
    *pitch_rad = fw_atan2f(-ax, fw_sqrtf(ay * ay + az * az));
}

void attitude_trig(float roll_rad, float pitch_rad, attitude_trig_t *t)
{
    fw_sincosf(roll_rad, &t->sr, &t->cr);
    fw_sincosf(pitch_rad, &t->sp, &t->cp);
}

float attitude_mag_yaw_trig(const float mag[3], const attitude_trig_t *t)
{
    /* Rows 1 and 2 of R_theta R_psi B_m (4.22). */
    const float bxh = mag[0] * t->cp + mag[1] * t->sr * t->sp + mag[2] * t->cr * t->sp;
    const float byh = mag[1] * t->cr - mag[2] * t->sr;
    /* (4.19): B_y = -B cos(delta) sin(phi), B_x = B cos(delta) cos(phi). */
    return fw_atan2f(-byh, bxh);
}

void attitude_level_accel_trig(const float accel[3], const attitude_trig_t *t, float g_m_s2,
                               float level[3])
{
    /* R_psi then R_theta applied to the specific force, as (4.21) does for B. */
    const float yr = accel[1] * t->cr - accel[2] * t->sr;
    const float zr = accel[1] * t->sr + accel[2] * t->cr;
    level[0] = accel[0] * t->cp + zr * t->sp;
    level[1] = yr;
    level[2] = -accel[0] * t->sp + zr * t->cp - g_m_s2;
}

float attitude_mag_yaw(const float mag[3], float roll_rad, float pitch_rad)
{
    attitude_trig_t t;
    attitude_trig(roll_rad, pitch_rad, &t);
    return attitude_mag_yaw_trig(mag, &t);
}

void attitude_level_accel(const float accel[3], float roll_rad, float pitch_rad, float g_m_s2,
                          float level[3])
{
    attitude_trig_t t;
    attitude_trig(roll_rad, pitch_rad, &t);
    attitude_level_accel_trig(accel, &t, g_m_s2, level);
}
