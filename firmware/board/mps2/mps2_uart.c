/* mps2_uart.c - the host link on CMSDK UART0 for the mps2 PIL and sim boards (hal.h link_*). */
#include "mps2_uart.h"
#include "hal.h"

size_t mps2_uart_send(void *ctx, const uint8_t *data, size_t n)
{
    size_t i;
    (void)ctx;
    for (i = 0u; i < n; ++i) {
        while (REG32(UART0_STATE) & STATE_TX_FULL) {
        }
        REG32(UART0_DATA) = data[i];
    }
    return n;
}

int mps2_uart_recv(void *ctx, uint8_t *b)
{
    uint32_t st = REG32(UART0_STATE);
    (void)ctx;
    if (st & STATE_RX_OVERRUN) {
        REG32(UART0_STATE) = STATE_RX_OVERRUN;     /* write 1 to clear */
        return HAL_RX_OVERRUN;
    }
    if (st & STATE_RX_FULL) {
        *b = (uint8_t)REG32(UART0_DATA);
        return 1;
    }
    return 0;
}
