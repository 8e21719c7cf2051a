/* hc06.h - HC-06 Bluetooth module AT set-up ("linvor" firmware: commands without line ending,
 * replies "OK", "OK<baud>", "OKsetname"); the UART is injected, so it runs on the host too. */
#ifndef HC06_H
#define HC06_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    void *ctx;
    void (*set_baud)(void *ctx, uint32_t baud);
    void (*write)(void *ctx, const uint8_t *data, size_t n);
    /* 1 and *b set when a byte arrived within timeout_ms, 0 on time-out. */
    int (*read_byte)(void *ctx, uint8_t *b, uint32_t timeout_ms);
    void (*delay_ms)(void *ctx, uint32_t ms);
} hc06_port_t;

#define HC06_REPLY_TIMEOUT_MS 1200u  /* the module collects a command for about 1 s */

#define HC06_ALREADY      1     /* answered at the target baud: nothing to change */
#define HC06_CONFIGURED   2     /* found at 9600, reprogrammed to the target baud */
#define HC06_NO_ANSWER  (-1)    /* no module, or a Bluetooth link is up (AT is ignored then) */
#define HC06_ERR_BAUD   (-2)    /* target baud not one of the AT+BAUDn rates */
#define HC06_ERR_REPLY  (-3)    /* it answered, but not what the command expects */

/* AT+BAUDn code (1 = 1200 ... 4 = 9600 ... 8 = 115200), -1 for other rates. */
int hc06_baud_code(uint32_t baud);
/* Writes NUL-terminated commands; return the length, 0 if it does not fit or is invalid. */
size_t hc06_format_baud(uint32_t baud, char *buf, size_t cap);
size_t hc06_format_name(const char *name, char *buf, size_t cap);
/* Sends cmd, reads up to strlen(expect) bytes (or until a time-out) and compares.
 * 0 on a match, HC06_NO_ANSWER on silence, HC06_ERR_REPLY on other bytes. */
int hc06_command(const hc06_port_t *port, const char *cmd, const char *expect, uint32_t timeout_ms);
/* Probe at target_baud ("AT" -> "OK"); else at 9600 and send AT+BAUDn, switch the UART, check;
 * then set the name if one is given (only after a baud change: a module already at target_baud
 * keeps its name, no flash write at every boot). The UART is left at target_baud in every outcome. */
int hc06_setup(const hc06_port_t *port, uint32_t target_baud, const char *name);

#endif
