/* hc06.c - HC-06 AT set-up for the telemetry link (the thesis streams data over an HC-06, 6.2.3).
 * Command and reply facts: hardware-notes 7. */
#include "hc06.h"

static const uint32_t k_bauds[8] = {1200u, 2400u, 4800u, 9600u, 19200u, 38400u, 57600u, 115200u};

static size_t slen(const char *s)
{
    size_t n = 0u;
    while (s[n] != '\0')
        ++n;
    return n;
}

int hc06_baud_code(uint32_t baud)
{
    int i;
    for (i = 0; i < 8; ++i) {
        if (k_bauds[i] == baud)
            return i + 1;
    }
    return -1;
}

static size_t cat2(const char *a, const char *b, char *buf, size_t cap)
{
    size_t na = slen(a), nb = slen(b), i;
    if (buf == NULL || na + nb + 1u > cap)
        return 0u;
    for (i = 0u; i < na; ++i)
        buf[i] = a[i];
    for (i = 0u; i < nb; ++i)
        buf[na + i] = b[i];
    buf[na + nb] = '\0';
    return na + nb;
}

size_t hc06_format_baud(uint32_t baud, char *buf, size_t cap)
{
    char d[2];
    int code = hc06_baud_code(baud);
    if (code < 0)
        return 0u;
    d[0] = (char)('0' + code);
    d[1] = '\0';
    return cat2("AT+BAUD", d, buf, cap);
}

size_t hc06_format_name(const char *name, char *buf, size_t cap)
{
    size_t i, n;
    if (name == NULL)
        return 0u;
    n = slen(name);
    if (n == 0u || n > 20u)
        return 0u;
    for (i = 0u; i < n; ++i) {
        char c = name[i];
        int ok = (c >= '0' && c <= '9') || (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') ||
                 c == '-' || c == '_';
        if (!ok)
            return 0u;
    }
    return cat2("AT+NAME", name, buf, cap);
}

int hc06_command(const hc06_port_t *port, const char *cmd, const char *expect, uint32_t timeout_ms)
{
    size_t want = slen(expect), got = 0u;
    int mismatch = 0;
    uint8_t b;
    port->write(port->ctx, (const uint8_t *)cmd, slen(cmd));
    while (got < want && port->read_byte(port->ctx, &b, timeout_ms) == 1) {
        if ((char)b != expect[got])
            mismatch = 1;
        ++got;
    }
    if (got == 0u)
        return HC06_NO_ANSWER;
    return (mismatch || got < want) ? HC06_ERR_REPLY : 0;
}

int hc06_setup(const hc06_port_t *port, uint32_t target_baud, const char *name)
{
    char cmd[32], expect[16];
    int rc, result;
    if (hc06_format_baud(target_baud, cmd, sizeof cmd) == 0u)
        return HC06_ERR_BAUD;
    port->set_baud(port->ctx, target_baud);
    rc = hc06_command(port, "AT", "OK", HC06_REPLY_TIMEOUT_MS);
    if (rc == 0) {
        result = HC06_ALREADY;
    } else {
        if (target_baud == 9600u)
            return rc;
        port->set_baud(port->ctx, 9600u);      /* the factory default */
        rc = hc06_command(port, "AT", "OK", HC06_REPLY_TIMEOUT_MS);
        if (rc != 0) {
            port->set_baud(port->ctx, target_baud);
            return rc;
        }
        {
            /* The reply is "OK" followed by the decimal rate: AT+BAUD8 -> OK115200. */
            char digits[12];
            uint32_t v = target_baud;
            size_t n = 0u, i;
            do {
                digits[n++] = (char)('0' + (int)(v % 10u));
                v /= 10u;
            } while (v != 0u);
            expect[0] = 'O';
            expect[1] = 'K';
            for (i = 0u; i < n; ++i)
                expect[2u + i] = digits[n - 1u - i];
            expect[2u + n] = '\0';
        }
        rc = hc06_command(port, cmd, expect, HC06_REPLY_TIMEOUT_MS);
        port->set_baud(port->ctx, target_baud);
        if (rc != 0)
            return rc;
        port->delay_ms(port->ctx, 100u);
        rc = hc06_command(port, "AT", "OK", HC06_REPLY_TIMEOUT_MS);
        if (rc != 0)
            return rc;
        result = HC06_CONFIGURED;
    }
    /* The name goes into the module's flash: write it only together with a baud change (a
     * module found at the target rate was configured before), not at every boot. */
    if (result == HC06_CONFIGURED && name != NULL && name[0] != '\0') {
        if (hc06_format_name(name, cmd, sizeof cmd) == 0u)
            return HC06_ERR_REPLY;
        rc = hc06_command(port, cmd, "OKsetname", HC06_REPLY_TIMEOUT_MS);
        if (rc != 0)
            return rc;
    }
    return result;
}
