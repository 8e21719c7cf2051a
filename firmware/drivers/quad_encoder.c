/* quad_encoder.c - 16-bit counter extension and software x4 quadrature decoding (2.6). */
#include "quad_encoder.h"
#include "imu_types.h"

void quad_hw_init(quad_hw_t *q, uint16_t raw16, int8_t sign)
{
    q->count32 = (int32_t)raw16;
    q->sign = sign;
}

int32_t quad_hw_update(quad_hw_t *q, uint16_t raw16)
{
    q->count32 = encoder_extend16(q->count32, raw16);
    return q->sign < 0 ? -q->count32 : q->count32;
}

/* Index (prev << 2) | cur. 0 = no change, +-1 = one step, 2 = both phases changed (invalid). */
static const int8_t k_step[16] = {
    /* prev 00 */ 0, -1, +1, 2,
    /* prev 01 */ +1, 0, 2, -1,
    /* prev 10 */ -1, 2, 0, +1,
    /* prev 11 */ 2, +1, -1, 0,
};

void quad_sw_init(quad_sw_t *q, uint8_t a, uint8_t b, int8_t sign)
{
    q->count = 0;
    q->errors = 0u;
    q->ab = (uint8_t)(((a & 1u) << 1) | (b & 1u));
    q->sign = sign;
}

void quad_sw_edge(quad_sw_t *q, uint8_t a, uint8_t b)
{
    uint8_t cur = (uint8_t)(((a & 1u) << 1) | (b & 1u));
    int8_t d = k_step[(q->ab << 2) | cur];
    if (d == 2)
        q->errors = q->errors + 1u;
    else
        q->count = q->count + d;
    q->ab = cur;
}

int32_t quad_sw_count(const quad_sw_t *q)
{
    return q->sign < 0 ? -q->count : q->count;
}
