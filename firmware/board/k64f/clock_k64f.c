/* clock_k64f.c - FEI -> FBE -> PBE -> PEE: 120 MHz core from the FRDM-K64F's 50 MHz reference
 * (the Ethernet PHY's clock into EXTAL0), PLL 50 MHz / 20 * 48; bus 60, FlexBus 40, flash 24 MHz
 * (hardware-notes 2). Every wait has a bound: a missing reference leaves the part in FEI at
 * 20.97 MHz and the caller is told, instead of hanging with the motors in an unknown state. */
#include "k64f_regs.h"
#include "board_k64f.h"

#define CLOCK_SPIN_MAX 200000u

static int wait_s(uint8_t mask, uint8_t want)
{
    uint32_t i;
    for (i = 0u; i < CLOCK_SPIN_MAX; ++i) {
        if ((REG8(MCG_S) & mask) == want)
            return 0;
    }
    return -1;
}

uint32_t k64f_core_hz = 20971520u;   /* FEI out of reset */
uint32_t k64f_bus_hz = 20971520u;

int k64f_clock_init(void)
{
    /* Final dividers first: /1 core, /2 bus, /3 FlexBus, /5 flash are within limits at the
     * 20.97 MHz reset clock and at 50 MHz FBE as well. */
    REG32(SIM_CLKDIV1) = 0x01240000u;
    k64f_core_hz = 20971520u;
    k64f_bus_hz = 20971520u / 2u;
    /* OSC0 in external-clock mode (no crystal: EREFS0 = 0), very-high frequency range. */
    REG8(OSC_CR) = 0x00u;
    REG8(MCG_C2) = (uint8_t)(2u << 4);          /* RANGE0 = 2 */
    REG8(MCG_C7) = 0x00u;                       /* OSCSEL = OSC0 */
    /* FBE: CLKS = external reference, FRDIV = 5 (50 MHz / 1280 = 39 kHz for the FLL), IREFS = 0. */
    REG8(MCG_C1) = (uint8_t)((2u << 6) | (5u << 3));
    if (wait_s(MCG_S_IREFST, 0u) != 0 || wait_s((uint8_t)(3u << MCG_S_CLKST_SHIFT),
                                                 (uint8_t)(2u << MCG_S_CLKST_SHIFT)) != 0)
        return -1;  /* still FEI (the switch never happened) */
    k64f_core_hz = 50000000u;
    k64f_bus_hz = 25000000u;
    /* PBE: PRDIV0 = 0x13 (/20 -> 2.5 MHz), VDIV0 = 0x18 (x48 -> 120 MHz), PLLS = 1. */
    REG8(MCG_C5) = 0x13u;
    REG8(MCG_C6) = (uint8_t)(0x40u | 0x18u);
    if (wait_s(MCG_S_PLLST, MCG_S_PLLST) != 0 || wait_s(MCG_S_LOCK0, MCG_S_LOCK0) != 0)
        return -1;
    /* PEE: CLKS = PLL output. */
    REG8(MCG_C1) = (uint8_t)(5u << 3);
    if (wait_s((uint8_t)(3u << MCG_S_CLKST_SHIFT), (uint8_t)(3u << MCG_S_CLKST_SHIFT)) != 0)
        return -1;
    k64f_core_hz = K64F_CORE_HZ;
    k64f_bus_hz = K64F_BUS_HZ;
    return 0;
}
