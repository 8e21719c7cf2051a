/* roboteq.h - Roboteq HDC2450 serial commands: wheel angular speed (3.10, 3.11 divided by r) to
 * driver units, !G / !M motion strings, boot configuration (^ECHOF, ^RWD, ^MMOD) and a reply
 * parser for '+', '-', echoes and NAME=v1:v2 answers. No I/O: the caller moves the bytes. */
#ifndef ROBOTEQ_H
#define ROBOTEQ_H

#include <stddef.h>
#include <stdint.h>

#define ROBOTEQ_FULL_SCALE 1000     /* !G / !M range is -1000..+1000 */
#define ROBOTEQ_LINE_MAX 32

typedef struct {
    uint8_t right_channel, left_channel;    /* 1 or 2 */
    int8_t right_sign, left_sign;           /* +1 / -1 */
    float units_per_wheel_rad_s;            /* 1000 * gear * 60 / (2 pi) / max_rpm */
    uint8_t dual;                           /* 1: one "!M a b" line; 0: two "!G ch v" lines */
} roboteq_cfg_t;

/* Driver units for one wheel: rounded to nearest, clipped to +-1000; NaN/Inf -> 0 (stop). */
int16_t roboteq_units(float wheel_rad_s, float units_per_wheel_rad_s, int8_t sign);
/* Motion command for wheel_rad_s = {right, left}. Returns the length written (no NUL counted),
 * 0 when cap is too small (worst case 26 bytes with the terminating NUL). */
size_t roboteq_format_motion(const roboteq_cfg_t *cfg, const float wheel_rad_s[2], char *buf,
                             size_t cap);
/* Boot configuration: "^ECHOF 1\r" (optional), "^RWD ms\r", "^MMOD ch mode\r" for both
 * channels. Returns the length, 0 when cap is too small. */
size_t roboteq_format_setup(const roboteq_cfg_t *cfg, uint16_t watchdog_ms, uint8_t mode,
                            uint8_t echo_off, char *buf, size_t cap);
/* Integer to decimal; returns characters written (at most 11), 0 if cap too small. */
size_t roboteq_itoa(int32_t v, char *buf, size_t cap);

enum {
    ROBOTEQ_EV_NONE = 0,
    ROBOTEQ_EV_ACK = 1,         /* "+": command accepted */
    ROBOTEQ_EV_NAK = 2,         /* "-": command rejected */
    ROBOTEQ_EV_VALUE = 3,       /* "NAME=v1:v2": query answer, text in line[] */
    ROBOTEQ_EV_ECHO = 4,        /* the driver echoing one of our commands */
    ROBOTEQ_EV_GARBAGE = 5      /* anything else, or a line longer than ROBOTEQ_LINE_MAX */
};

typedef struct {
    char line[ROBOTEQ_LINE_MAX + 1];
    uint8_t n;
    uint8_t overflow;
    uint32_t acks, naks, values, echoes, garbage;
} roboteq_parser_t;

/* A query answer "NAME=v1:v2..." in line: the values (up to max) into v; returns how many, or
 * -1 when line is not an answer for name. */
int roboteq_parse_values(const char *line, const char *name, int32_t *v, int max);
/* Closed-loop speed (^MMOD ch 1) needs an encoder configured as that motor's feedback: EMOD of
 * an encoder = usage (bit 1: feedback) + 16 x motor number. 1 when motor ch has one among the
 * n EMOD values. */
int roboteq_has_feedback(const int32_t *emod, int n, int ch);

void roboteq_parser_init(roboteq_parser_t *p);
/* One received byte; returns ROBOTEQ_EV_* when a line ended with CR (LF and NUL are ignored). */
int roboteq_parser_feed(roboteq_parser_t *p, uint8_t byte);

#endif
