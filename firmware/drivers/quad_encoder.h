/* quad_encoder.h - wheel encoder counting for the odometry (2.6): the 16-bit hardware counter
 * (FTM quadrature decoder) extended to 32 bits, and a software x4 quadrature decoder for the
 * encoder read through GPIO edge interrupts. */
#ifndef QUAD_ENCODER_H
#define QUAD_ENCODER_H

#include <stdint.h>

/* Hardware counter channel: count32 follows a free-running 16-bit counter (encoder_extend16). */
typedef struct {
    int32_t count32;            /* extended raw count */
    int8_t sign;                /* +1 / -1 applied on output */
} quad_hw_t;

void quad_hw_init(quad_hw_t *q, uint16_t raw16, int8_t sign);
/* Call at least once per 32768 counts. Returns the signed extended count. */
int32_t quad_hw_update(quad_hw_t *q, uint16_t raw16);

/* Software decoder: feed the A/B pin levels at every edge (ISR). */
typedef struct {
    volatile int32_t count;
    volatile uint32_t errors;   /* transitions where both phases changed: an edge was missed */
    uint8_t ab;                 /* last state, (A << 1) | B */
    int8_t sign;
} quad_sw_t;

void quad_sw_init(quad_sw_t *q, uint8_t a, uint8_t b, int8_t sign);
/* A leading B (00 -> 10 -> 11 -> 01) counts up. */
void quad_sw_edge(quad_sw_t *q, uint8_t a, uint8_t b);
int32_t quad_sw_count(const quad_sw_t *q);

#endif
