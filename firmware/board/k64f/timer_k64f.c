/* timer_k64f.c - the 50 Hz sampling tick of the fusion loop (6.2.3) on PIT0 and a microsecond
 * clock for deadlines and time-outs (PIT1 at 1 MHz chained into PIT2), both from the bus clock. */
#include "k64f_regs.h"
#include "board_k64f.h"

static volatile uint32_t g_ticks;

void k64f_timer_init(uint32_t tick_hz)
{
    REG32(SIM_SCGC6) |= 1u << 23;                  /* PIT clock gate */
    REG32(PIT_MCR) = 0x01u;                        /* MDIS = 0 (on), FRZ = 1 (stop in debug) */
    /* Microsecond clock: PIT1 expires every 1 us, PIT2 (chained) counts those down. */
    REG32(PIT_TCTRL(1)) = 0u;
    REG32(PIT_TCTRL(2)) = 0u;
    REG32(PIT_LDVAL(1)) = k64f_bus_hz / 1000000u - 1u;
    REG32(PIT_LDVAL(2)) = 0xFFFFFFFFu;
    REG32(PIT_TCTRL(2)) = PIT_TCTRL_CHN | PIT_TCTRL_TEN;
    REG32(PIT_TCTRL(1)) = PIT_TCTRL_TEN;
    /* Tick: 60 MHz / 50 Hz - 1 = 1199999. */
    REG32(PIT_TCTRL(0)) = 0u;
    REG32(PIT_LDVAL(0)) = k64f_bus_hz / tick_hz - 1u;
    REG32(PIT_TFLG(0)) = 1u;
    REG32(PIT_TCTRL(0)) = PIT_TCTRL_TIE | PIT_TCTRL_TEN;
    REG8(NVIC_IPR(IRQ_PIT0)) = 0x40u;              /* below the encoder edges and the UARTs */
    REG32(NVIC_ISER(IRQ_PIT0 / 32)) = 1u << (IRQ_PIT0 % 32);
}

void PIT0_IRQHandler(void);
void PIT0_IRQHandler(void)
{
    REG32(PIT_TFLG(0)) = 1u;                       /* write 1 to clear TIF */
    g_ticks = g_ticks + 1u;
}

uint32_t k64f_ticks(void)
{
    return g_ticks;
}

uint32_t k64f_time_us(void)
{
    return 0xFFFFFFFFu - REG32(PIT_CVAL(2));
}

void k64f_delay_ms(uint32_t ms)
{
    uint32_t t0 = k64f_time_us();
    while ((uint32_t)(k64f_time_us() - t0) < ms * 1000u) {
    }
}
