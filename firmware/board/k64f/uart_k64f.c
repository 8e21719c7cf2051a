/* uart_k64f.c - interrupt-driven UART (8N1) with receive/transmit rings: UART3 to the Roboteq,
 * UART4 to the HC-06. A hardware overrun (S1.OR) or a full receive ring is counted in the ring,
 * so the application knows the stream is broken and resynchronises (fw_app_poll). */
#include "k64f_regs.h"
#include "board_k64f.h"

void k64f_uart_set_baud(k64f_uart_t *u, uint32_t clk_hz, uint32_t baud)
{
    /* SBR = clk / (16 baud) with BRFA/32 as the fraction: sbr32 = 32 clk / (16 baud), rounded. */
    uint32_t sbr32 = (2u * clk_hz + baud / 2u) / baud;
    uint32_t sbr = sbr32 / 32u, brfa = sbr32 % 32u;
    uint8_t c2 = REG8(UART_C2(u->base));
    REG8(UART_C2(u->base)) = (uint8_t)(c2 & (uint8_t)~(UART_C2_TE | UART_C2_RE));
    REG8(UART_BDH(u->base)) = (uint8_t)((sbr >> 8) & 0x1Fu);
    REG8(UART_BDL(u->base)) = (uint8_t)(sbr & 0xFFu);
    REG8(UART_C4(u->base)) = (uint8_t)((REG8(UART_C4(u->base)) & 0xE0u) | brfa);
    REG8(UART_C2(u->base)) = c2;
}

void k64f_uart_init(k64f_uart_t *u, uint32_t base, uint32_t clk_hz, uint32_t baud,
                    uint8_t *rx_buf, uint16_t rx_size, uint8_t *tx_buf, uint16_t tx_size)
{
    u->base = base;
    u->framing_errors = 0u;
    (void)ringbuf_init(&u->rx, rx_buf, rx_size);
    (void)ringbuf_init(&u->tx, tx_buf, tx_size);
    REG8(UART_C2(base)) = 0u;
    REG8(UART_C1(base)) = 0u;                      /* 8 data bits, no parity */
    k64f_uart_set_baud(u, clk_hz, baud);
    REG8(UART_C2(base)) = UART_C2_TE | UART_C2_RE | UART_C2_RIE;
}

size_t k64f_uart_send(k64f_uart_t *u, const uint8_t *data, size_t n)
{
    size_t i;
    if (n > ringbuf_free(&u->tx))
        return 0u;                                  /* all or nothing: never half a frame */
    for (i = 0u; i < n; ++i)
        (void)ringbuf_put(&u->tx, data[i]);
    REG8(UART_C2(u->base)) = (uint8_t)(REG8(UART_C2(u->base)) | UART_C2_TIE);
    return n;
}

void k64f_uart_isr(k64f_uart_t *u)
{
    uint8_t s1 = REG8(UART_S1(u->base));
    if (s1 & (UART_S1_RDRF | UART_S1_OR)) {
        /* Reading S1 then D clears RDRF and OR; with OR set a byte was lost before this one. */
        uint8_t b = REG8(UART_D(u->base));
        if (s1 & UART_S1_OR)
            ringbuf_mark_overrun(&u->rx);
        if (s1 & UART_S1_FE)
            u->framing_errors = u->framing_errors + 1u;
        (void)ringbuf_put(&u->rx, b);
    }
    if ((REG8(UART_C2(u->base)) & UART_C2_TIE) && (s1 & UART_S1_TDRE)) {
        uint8_t b;
        if (ringbuf_get(&u->tx, &b))
            REG8(UART_D(u->base)) = b;
        else
            REG8(UART_C2(u->base)) = (uint8_t)(REG8(UART_C2(u->base)) & (uint8_t)~UART_C2_TIE);
    }
}
