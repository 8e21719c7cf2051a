/* mps2_uart.h - CMSDK UART0 of QEMU's mps2-an386 (0x40004000, on QEMU's -serial) as the host
 * link of the PIL and sim boards, and the NVIC/SysTick registers both use. */
#ifndef MPS2_UART_H
#define MPS2_UART_H

#include <stddef.h>
#include <stdint.h>

#define UART0_DATA   0x40004000u
#define UART0_STATE  0x40004004u
#define UART0_CTRL   0x40004008u
#define UART0_INTCLR 0x4000400Cu
#define UART0_BAUD   0x40004010u
#define NVIC_ISER0   0xE000E100u
#define NVIC_ICPR0   0xE000E280u
#define IRQ_UART0_RX 0              /* mps2-an386: UART0 RX is IRQ 0 */
#define STATE_TX_FULL    0x1u
#define STATE_RX_FULL    0x2u
#define STATE_RX_OVERRUN 0x8u
#define SYST_CSR 0xE000E010u
#define SYST_RVR 0xE000E014u
#define SYST_CVR 0xE000E018u
#define REG32(a) (*(volatile uint32_t *)(uintptr_t)(a))

/* hal_t.link_send / link_recv over UART0 (blocking transmit; the emulated UART is fast). */
size_t mps2_uart_send(void *ctx, const uint8_t *data, size_t n);
int mps2_uart_recv(void *ctx, uint8_t *byte);

#endif
