/* hal.h - the small hardware interface the application loop (fw_app.c) runs over. The K64F board
 * layer, the QEMU mps2 board layer and the host tests each supply one; only they touch hardware. */
#ifndef HAL_H
#define HAL_H

#include <stddef.h>
#include <stdint.h>
#include "imu_types.h"

#define HAL_OK              0
#define HAL_IMU_STALE     (-1)  /* the sensors answered but had no new sample */
#define HAL_IMU_ERROR     (-2)  /* bus error, wrong WHO_AM_I, invalid frame, not initialised */
#define HAL_ENCODER_ERROR (-3)
#define HAL_RX_OVERRUN    (-4)  /* received bytes were lost before the next one */

typedef struct {
    void *ctx;
    /* One IMU sample in SI units (gyro rad/s, accel m/s^2, mag uT): HAL_OK, HAL_IMU_STALE or
     * HAL_IMU_ERROR. */
    int (*imu_read)(void *ctx, imu_sample_t *imu);
    /* Cumulative signed counts, right and left: HAL_OK or HAL_ENCODER_ERROR. */
    int (*encoders_read)(void *ctx, encoder_sample_t *enc);
    /* Queue text for the motor driver UART; never blocks. Returns bytes accepted (all or 0). */
    size_t (*motor_send)(void *ctx, const uint8_t *data, size_t n);
    /* 1 and *byte when the motor driver sent a byte, 0 when none is waiting. */
    int (*motor_recv)(void *ctx, uint8_t *byte);
    /* Queue a frame for the host link (HC-06 / PIL UART); all or nothing, returns bytes queued. */
    size_t (*link_send)(void *ctx, const uint8_t *data, size_t n);
    /* 1 and *byte, 0 when empty, HAL_RX_OVERRUN once after bytes were lost (then call again). */
    int (*link_recv)(void *ctx, uint8_t *byte);
    /* Free-running microsecond clock (wraps at 2^32). */
    uint32_t (*time_us)(void *ctx);
    /* Show the run state (app_state_t) and whether a fault is latched. May be NULL. */
    void (*status_led)(void *ctx, uint8_t state, uint8_t fault);
} hal_t;

#endif
