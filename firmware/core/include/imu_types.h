/* imu_types.h - sensor sample types shared by the fusion modules, the board layer and the host. */
#ifndef IMU_TYPES_H
#define IMU_TYPES_H

#include <stdint.h>

/* One 50 Hz IMU sample in SI units, body frame, before calibration (the core calibrates). */
typedef struct {
    float gyro_rad_s[3];    /* FXAS21002C, rad/s */
    float accel_m_s2[3];    /* FXOS8700CQ accelerometer, m/s^2 (specific force, +g on z at rest) */
    float mag_uT[3];        /* FXOS8700CQ magnetometer, uT (any consistent unit works) */
} imu_sample_t;

/* Cumulative wheel encoder counts (x4 quadrature), extended to 32 bits by the board layer. */
typedef struct {
    int32_t right_counts;
    int32_t left_counts;
} encoder_sample_t;

/* Extends a free-running 16-bit hardware counter to 32 bits: returns prev32 + (int16)(raw - (uint16)prev32).
 * Correct as long as fewer than 32768 counts pass between two calls. */
int32_t encoder_extend16(int32_t prev32, uint16_t raw16);

#endif
