/* imu_calib.c - accel/gyro offsets (4.24, 4.25) and magnetometer hard/soft-iron correction (4.30). */
#include <string.h>
#include "imu_calib.h"
#include "calibration.h"

void imu_calib_default(imu_calib_t *cal)
{
    static const float accel[3] = CAL_ACCEL_OFFSET_INIT;
    static const float gyro[3] = CAL_GYRO_OFFSET_INIT;
    static const float hard[3] = CAL_MAG_HARD_IRON_INIT;
    static const float soft_inv[9] = CAL_MAG_SOFT_IRON_INV_INIT;
    memcpy(cal->accel_offset_m_s2, accel, sizeof(accel));
    memcpy(cal->gyro_offset_rad_s, gyro, sizeof(gyro));
    memcpy(cal->mag_hard_iron, hard, sizeof(hard));
    memcpy(cal->mag_soft_iron_inv, soft_inv, sizeof(soft_inv));
}

void imu_calib_apply(const imu_calib_t *cal, const imu_sample_t *in, imu_sample_t *out)
{
    float d[3];
    int i;
    for (i = 0; i < 3; i++) {
        out->gyro_rad_s[i] = in->gyro_rad_s[i] + cal->gyro_offset_rad_s[i];
        out->accel_m_s2[i] = in->accel_m_s2[i] + cal->accel_offset_m_s2[i];
        d[i] = in->mag_uT[i] - cal->mag_hard_iron[i];
    }
    for (i = 0; i < 3; i++) {
        const float *w = &cal->mag_soft_iron_inv[3 * i];
        out->mag_uT[i] = w[0] * d[0] + w[1] * d[1] + w[2] * d[2];
    }
}
