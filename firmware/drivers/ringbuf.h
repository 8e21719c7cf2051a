/* ringbuf.h - single-producer single-consumer byte ring for UART interrupts: the ISR puts, the
 * main loop gets. A full ring drops the byte and counts an overrun, which the consumer sees. */
#ifndef RINGBUF_H
#define RINGBUF_H

#include <stdint.h>

typedef struct {
    uint8_t *buf;
    uint16_t mask;                  /* size - 1, size a power of two */
    volatile uint16_t head;         /* written by the producer only */
    volatile uint16_t tail;         /* written by the consumer only */
    volatile uint16_t overruns;     /* producer: bytes dropped (ring full or hardware overrun) */
    uint16_t overruns_seen;         /* consumer: value of overruns at the last check */
} ringbuf_t;

/* size must be a power of two, 2..32768; returns -1 otherwise. */
int ringbuf_init(ringbuf_t *r, uint8_t *storage, uint16_t size);
/* Producer. 0, or -1 when full (byte dropped, overrun counted). */
int ringbuf_put(ringbuf_t *r, uint8_t byte);
/* Producer: a loss outside the ring (UART hardware overrun) that the consumer must know about. */
void ringbuf_mark_overrun(ringbuf_t *r);
/* Consumer. 1 and *byte, or 0 when empty. */
int ringbuf_get(ringbuf_t *r, uint8_t *byte);
uint16_t ringbuf_count(const ringbuf_t *r);
uint16_t ringbuf_free(const ringbuf_t *r);
/* Consumer: number of overruns since the last call (0 when the stream is intact). */
uint16_t ringbuf_take_overruns(ringbuf_t *r);

#endif
