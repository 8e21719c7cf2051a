/* imu_calib.h - sensor calibration applied in the core: accel/gyro offsets (4.24, 4.25),
 * magnetometer hard-iron and soft-iron correction (4.30). */
#ifndef IMU_CALIB_H
#define IMU_CALIB_H

#include "imu_types.h"

typedef struct {
    float accel_offset_m_s2[3];     /* a_c = a_m + offset (4.24) */
    float gyro_offset_rad_s[3];     /* w_c = w_m + offset (4.25) */
    float mag_hard_iron[3];         /* V of (4.26) */
    float mag_soft_iron_inv[9];     /* W^-1 of (4.30), row-major 3x3 */
} imu_calib_t;

/* Fills cal from the generated calibration.h. */
void imu_calib_default(imu_calib_t *cal);
/* out = calibrated copy of in. */
void imu_calib_apply(const imu_calib_t *cal, const imu_sample_t *in, imu_sample_t *out);

#endif
