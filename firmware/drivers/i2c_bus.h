/* i2c_bus.h - the injected I2C bus the sensor drivers talk through (no register access here).
 * The board layer (firmware/board/k64f/i2c_k64f.c) or a host test fake implements it. */
#ifndef I2C_BUS_H
#define I2C_BUS_H

#include <stdint.h>

#define I2C_OK            0
#define I2C_ERR_NACK     (-1)   /* address or data byte not acknowledged */
#define I2C_ERR_TIMEOUT  (-2)   /* a transfer step did not complete in time (bus stuck, no clock) */
#define I2C_ERR_ARB      (-3)   /* arbitration lost (another master or a glitch on SDA) */
#define I2C_ERR_ARG      (-4)   /* bad length or address */

typedef struct {
    void *ctx;
    /* START, addr+W, n data bytes, STOP. */
    int (*write)(void *ctx, uint8_t addr7, const uint8_t *data, uint16_t n);
    /* START, addr+W, reg, repeated START, addr+R, n bytes (NACK on the last), STOP. */
    int (*read_reg)(void *ctx, uint8_t addr7, uint8_t reg, uint8_t *data, uint16_t n);
} i2c_bus_t;

/* One register write [reg, val] and a burst read from reg: I2C_OK or the bus's I2C_ERR_*,
 * also stored in *last_err on failure (the drivers keep it for diagnostics). */
static inline int i2c_write_reg8(const i2c_bus_t *bus, uint8_t addr7, uint8_t reg, uint8_t val,
                                 int *last_err)
{
    uint8_t b[2];
    int rc;
    b[0] = reg;
    b[1] = val;
    rc = bus->write(bus->ctx, addr7, b, 2u);
    if (rc != I2C_OK) {
        *last_err = rc;
    }
    return rc;
}

static inline int i2c_read_regs(const i2c_bus_t *bus, uint8_t addr7, uint8_t reg, uint8_t *buf,
                                uint16_t n, int *last_err)
{
    int rc = bus->read_reg(bus->ctx, addr7, reg, buf, n);
    if (rc != I2C_OK) {
        *last_err = rc;
    }
    return rc;
}

#endif
