/* i2c_k64f.c - polled I2C master for the IMU (FXOS8700CQ, FXAS21002C) implementing i2c_bus_t.
 * Every wait is bounded (timeout_us per byte); a NACK ends the transfer with a STOP; arbitration
 * loss and time-outs reset the module so the next transfer starts clean. MULT stays 0 (the
 * Kinetis repeated-START erratum concerns non-zero MULT). */
#include "k64f_regs.h"
#include "board_k64f.h"

/* SCL divider for ICR = 0x00..0x3F (K64 RM, I2C divider and hold values table). */
static const uint16_t k_scl_div[64] = {
    20, 22, 24, 26, 28, 30, 34, 40, 28, 32, 36, 40, 44, 48, 56, 68,
    48, 56, 64, 72, 80, 88, 104, 128, 80, 96, 112, 128, 144, 160, 192, 240,
    160, 192, 224, 256, 288, 320, 384, 480, 320, 384, 448, 512, 576, 640, 768, 960,
    640, 768, 896, 1024, 1152, 1280, 1536, 1920, 1280, 1536, 1792, 2048, 2304, 2560, 3072, 3840,
};

static void wait_us(uint32_t us)
{
    uint32_t t0 = k64f_time_us();
    while ((uint32_t)(k64f_time_us() - t0) < us) {
    }
}

/* Bus recovery (as NXP's board code does before I2C init): a slave that was reset or lost
 * power mid-read may hold SDA low, and then every START loses arbitration. With the pins as
 * open-drain GPIO, clock SCL nine times (the slave shifts out the rest of its byte and sees a
 * NACK), then send a STOP (SDA low -> high while SCL is high); then give the pins back to I2C.
 * 5 us half periods: 100 kHz. */
static void bus_recover(k64f_i2c_t *i2c)
{
    const uint32_t scl = 1u << i2c->scl_pin, sda = 1u << i2c->sda_pin;
    const uint32_t gpio = PCR_MUX(1) | PCR_ODE | PCR_PE | PCR_PS;
    int i;
    REG8(I2C_C1(i2c->base)) = 0u;
    REG32(GPIO_PSOR(i2c->port)) = scl | sda;
    REG32(GPIO_PDDR(i2c->port)) = (REG32(GPIO_PDDR(i2c->port)) | scl) & ~sda;
    REG32(PORT_PCR(i2c->port, i2c->scl_pin)) = gpio;
    REG32(PORT_PCR(i2c->port, i2c->sda_pin)) = gpio;
    for (i = 0; i < 9; ++i) {
        REG32(GPIO_PCOR(i2c->port)) = scl;
        wait_us(5u);
        REG32(GPIO_PSOR(i2c->port)) = scl;
        wait_us(5u);
    }
    /* STOP: SDA low while SCL is high, then SDA high. */
    REG32(GPIO_PCOR(i2c->port)) = scl;
    wait_us(5u);
    REG32(GPIO_PCOR(i2c->port)) = sda;
    REG32(GPIO_PDDR(i2c->port)) |= sda;
    wait_us(5u);
    REG32(GPIO_PSOR(i2c->port)) = scl;
    wait_us(5u);
    REG32(GPIO_PSOR(i2c->port)) = sda;
    wait_us(5u);
    REG32(GPIO_PDDR(i2c->port)) &= ~(scl | sda);
    REG32(PORT_PCR(i2c->port, i2c->scl_pin)) = PCR_MUX(i2c->mux) | PCR_ODE | PCR_PE | PCR_PS;
    REG32(PORT_PCR(i2c->port, i2c->sda_pin)) = PCR_MUX(i2c->mux) | PCR_ODE | PCR_PE | PCR_PS;
    i2c->recoveries++;
}

void k64f_i2c_init(k64f_i2c_t *i2c, uint32_t base, uint32_t bus_hz, uint32_t scl_hz,
                   uint32_t timeout_us, uint8_t port, uint8_t scl_pin, uint8_t sda_pin,
                   uint8_t mux)
{
    uint32_t want = (bus_hz + scl_hz - 1u) / scl_hz, best = 0x3Fu, i;
    for (i = 0u; i < 64u; ++i) {     /* the smallest divider that is not too fast */
        if (k_scl_div[i] >= want && k_scl_div[i] < k_scl_div[best])
            best = i;
    }
    i2c->base = base;
    i2c->timeout_us = timeout_us;
    i2c->errors = 0u;
    i2c->recoveries = 0u;
    i2c->port = port;
    i2c->scl_pin = scl_pin;
    i2c->sda_pin = sda_pin;
    i2c->mux = mux;
    bus_recover(i2c);
    REG8(I2C_C1(base)) = 0u;
    REG8(I2C_F(base)) = (uint8_t)best;             /* MULT = 0 */
    REG8(I2C_S(base)) = I2C_S_IICIF | I2C_S_ARBL;  /* write 1 to clear */
    REG8(I2C_C1(base)) = I2C_C1_IICEN;
}

static void i2c_reset(k64f_i2c_t *i2c)
{
    bus_recover(i2c);
    REG8(I2C_C1(i2c->base)) = 0u;
    REG8(I2C_S(i2c->base)) = I2C_S_IICIF | I2C_S_ARBL;
    REG8(I2C_C1(i2c->base)) = I2C_C1_IICEN;
}

/* Waits for the end of one byte; I2C_OK, I2C_ERR_TIMEOUT or I2C_ERR_ARB. */
static int wait_byte(k64f_i2c_t *i2c)
{
    uint32_t t0 = k64f_time_us();
    uint8_t s;
    while (((s = REG8(I2C_S(i2c->base))) & I2C_S_IICIF) == 0u) {
        if ((uint32_t)(k64f_time_us() - t0) > i2c->timeout_us)
            return I2C_ERR_TIMEOUT;
    }
    REG8(I2C_S(i2c->base)) = I2C_S_IICIF;
    if (s & I2C_S_ARBL) {
        REG8(I2C_S(i2c->base)) = I2C_S_ARBL;
        return I2C_ERR_ARB;
    }
    return I2C_OK;
}

static int send_byte(k64f_i2c_t *i2c, uint8_t b)
{
    int rc;
    REG8(I2C_D(i2c->base)) = b;
    if ((rc = wait_byte(i2c)) != I2C_OK)
        return rc;
    return (REG8(I2C_S(i2c->base)) & I2C_S_RXAK) ? I2C_ERR_NACK : I2C_OK;
}

static int start(k64f_i2c_t *i2c)
{
    uint32_t t0 = k64f_time_us();
    while (REG8(I2C_S(i2c->base)) & I2C_S_BUSY) {
        if ((uint32_t)(k64f_time_us() - t0) > i2c->timeout_us)
            return I2C_ERR_TIMEOUT;
    }
    REG8(I2C_C1(i2c->base)) = I2C_C1_IICEN | I2C_C1_MST | I2C_C1_TX;   /* MST 0 -> 1: START */
    return I2C_OK;
}

static int finish(k64f_i2c_t *i2c, int rc)
{
    uint32_t t0 = k64f_time_us();
    REG8(I2C_C1(i2c->base)) = I2C_C1_IICEN;        /* MST 1 -> 0: STOP */
    while (REG8(I2C_S(i2c->base)) & I2C_S_BUSY) {
        if ((uint32_t)(k64f_time_us() - t0) > i2c->timeout_us) {
            rc = rc == I2C_OK ? I2C_ERR_TIMEOUT : rc;
            break;
        }
    }
    if (rc == I2C_ERR_TIMEOUT || rc == I2C_ERR_ARB)
        i2c_reset(i2c);
    if (rc != I2C_OK)
        i2c->errors++;
    return rc;
}

static int i2c_write(void *ctx, uint8_t addr7, const uint8_t *data, uint16_t n)
{
    k64f_i2c_t *i2c = (k64f_i2c_t *)ctx;
    int rc;
    uint16_t i;
    if (addr7 > 0x7Fu || (n > 0u && data == 0))
        return I2C_ERR_ARG;
    if ((rc = start(i2c)) != I2C_OK)
        return finish(i2c, rc);
    rc = send_byte(i2c, (uint8_t)(addr7 << 1));
    for (i = 0u; rc == I2C_OK && i < n; ++i)
        rc = send_byte(i2c, data[i]);
    return finish(i2c, rc);
}

static int i2c_read_reg(void *ctx, uint8_t addr7, uint8_t reg, uint8_t *data, uint16_t n)
{
    k64f_i2c_t *i2c = (k64f_i2c_t *)ctx;
    int rc;
    uint16_t i;
    if (addr7 > 0x7Fu || n == 0u || data == 0)
        return I2C_ERR_ARG;
    if ((rc = start(i2c)) != I2C_OK)
        return finish(i2c, rc);
    if ((rc = send_byte(i2c, (uint8_t)(addr7 << 1))) != I2C_OK)
        return finish(i2c, rc);
    if ((rc = send_byte(i2c, reg)) != I2C_OK)
        return finish(i2c, rc);
    REG8(I2C_C1(i2c->base)) = I2C_C1_IICEN | I2C_C1_MST | I2C_C1_TX | I2C_C1_RSTA;
    {
        /* Let the repeated START finish before the address goes into D (NXP's fsl_i2c.c waits
         * a few cycles here too). */
        volatile uint32_t settle;
        for (settle = 0u; settle < 8u; ++settle) {
        }
    }
    if ((rc = send_byte(i2c, (uint8_t)((addr7 << 1) | 1u))) != I2C_OK)
        return finish(i2c, rc);
    /* Receive: TXAK set before the last byte so it is NACKed; the dummy read starts byte 0. */
    REG8(I2C_C1(i2c->base)) = (uint8_t)(I2C_C1_IICEN | I2C_C1_MST | (n == 1u ? I2C_C1_TXAK : 0u));
    (void)REG8(I2C_D(i2c->base));
    for (i = 0u; i < n; ++i) {
        if ((rc = wait_byte(i2c)) != I2C_OK)
            return finish(i2c, rc);
        if (i + 1u == n)
            REG8(I2C_C1(i2c->base)) = I2C_C1_IICEN;    /* STOP before reading the last byte */
        else if (i + 2u == n)
            REG8(I2C_C1(i2c->base)) = I2C_C1_IICEN | I2C_C1_MST | I2C_C1_TXAK;
        data[i] = REG8(I2C_D(i2c->base));
    }
    return finish(i2c, I2C_OK);
}

void k64f_i2c_bus(k64f_i2c_t *i2c, i2c_bus_t *bus)
{
    bus->ctx = i2c;
    bus->write = i2c_write;
    bus->read_reg = i2c_read_reg;
}
