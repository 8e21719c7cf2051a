/* ringbuf.c - SPSC byte ring with overrun accounting for the UART drivers. */
#include <stddef.h>
#include "ringbuf.h"

int ringbuf_init(ringbuf_t *r, uint8_t *storage, uint16_t size)
{
    if (r == NULL || storage == NULL || size < 2u || size > 32768u || (size & (size - 1u)) != 0u)
        return -1;
    r->buf = storage;
    r->mask = (uint16_t)(size - 1u);
    r->head = 0u;
    r->tail = 0u;
    r->overruns = 0u;
    r->overruns_seen = 0u;
    return 0;
}

uint16_t ringbuf_count(const ringbuf_t *r)
{
    return (uint16_t)((uint16_t)(r->head - r->tail) & r->mask);
}

uint16_t ringbuf_free(const ringbuf_t *r)
{
    /* One slot stays empty so that head == tail means empty. */
    return (uint16_t)(r->mask - ringbuf_count(r));
}

int ringbuf_put(ringbuf_t *r, uint8_t byte)
{
    uint16_t h = r->head;
    uint16_t next = (uint16_t)((h + 1u) & r->mask);
    if (next == r->tail) {
        r->overruns = (uint16_t)(r->overruns + 1u);
        return -1;
    }
    r->buf[h] = byte;
    /* Compiler barrier: buf[] is not volatile, so without it the byte store may be moved after
     * the head store and the consumer (main loop) could read a slot not yet written. A single
     * core needs no DMB for this ISR -> thread hand-over. */
    __asm__ volatile ("" ::: "memory");
    r->head = next;     /* publish after the byte is stored */
    return 0;
}

void ringbuf_mark_overrun(ringbuf_t *r)
{
    r->overruns = (uint16_t)(r->overruns + 1u);
}

int ringbuf_get(ringbuf_t *r, uint8_t *byte)
{
    uint16_t t = r->tail;
    if (t == r->head)
        return 0;
    *byte = r->buf[t];
    r->tail = (uint16_t)((t + 1u) & r->mask);
    return 1;
}

uint16_t ringbuf_take_overruns(ringbuf_t *r)
{
    uint16_t now = r->overruns;
    uint16_t d = (uint16_t)(now - r->overruns_seen);
    r->overruns_seen = now;
    return d;
}
