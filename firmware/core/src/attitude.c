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

float attitude_mag_yaw(const float mag[3], float roll_rad, float pitch_rad)
{
    float sr, cr, sp, cp;
    float bxh, byh;
    fw_sincosf(roll_rad, &sr, &cr);
    fw_sincosf(pitch_rad, &sp, &cp);
    /* Rows 1 and 2 of R_theta R_psi B_m (4.22). */
    bxh = mag[0] * cp + mag[1] * sr * sp + mag[2] * cr * sp;
    byh = mag[1] * cr - mag[2] * sr;
    /* (4.19): B_y = -B cos(delta) sin(phi), B_x = B cos(delta) cos(phi). */
    return fw_atan2f(-byh, bxh);
}

void attitude_level_accel(const float accel[3], float roll_rad, float pitch_rad, float g_m_s2,
                          float level[3])
{
    float sr, cr, sp, cp, yr, zr;
    fw_sincosf(roll_rad, &sr, &cr);
    fw_sincosf(pitch_rad, &sp, &cp);
    /* R_psi then R_theta applied to the specific force, as (4.21) does for B. */
    yr = accel[1] * cr - accel[2] * sr;
    zr = accel[1] * sr + accel[2] * cr;
    level[0] = accel[0] * cp + zr * sp;
    level[1] = yr;
    level[2] = -accel[0] * sp + zr * cp - g_m_s2;
}
