/* clock_k64f.c - FEI -> FBE -> PBE -> PEE: 120 MHz core from the FRDM-K64F's 50 MHz reference
 * (the Ethernet PHY's clock into EXTAL0), PLL 50 MHz / 20 * 48; bus 60, FlexBus 40, flash 24 MHz
 * (hardware-notes 2). Every wait has a bound: on a time-out the MCG is taken back to FEI
 * (internal 32 kHz reference, FLL x640 = 20.97 MHz, K64 RM 25.4.1.1) and the caller is told,
 * instead of hanging, or running the FLL from a missing external clock. */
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

/* Back to FEI from FBE/PBE (or from a switch that never happened): PLLS = 0 (PBE -> FBE), then
 * CLKS = FLL and IREFS = 1 (FBE -> FEI). ERR007993: change C4[DRST_DRS] before the FLL reference
 * goes from external to internal and restore it afterwards (as NXP's fsl_clock.c does), else the
 * FLL may settle at a wrong frequency. Returns 0 when the status bits say FEI. */
static int back_to_fei(void)
{
    uint8_t c4 = REG8(MCG_C4);
    int ext = (REG8(MCG_S) & MCG_S_IREFST) == 0u;
    int rc;
    REG8(MCG_C6) = (uint8_t)(REG8(MCG_C6) & (uint8_t)~MCG_C6_PLLS);
    (void)wait_s(MCG_S_PLLST, 0u);
    if (ext)
        REG8(MCG_C4) = (uint8_t)(c4 ^ MCG_C4_DRST_DRS_LSB);
    REG8(MCG_C1) = (uint8_t)((REG8(MCG_C1) & 0x38u) | MCG_C1_IREFS);   /* CLKS = 00, FRDIV kept */
    rc = wait_s(MCG_S_IREFST, MCG_S_IREFST);
    if (ext)
        REG8(MCG_C4) = c4;
    if (rc == 0)
        rc = wait_s((uint8_t)(3u << MCG_S_CLKST_SHIFT), 0u);
    k64f_core_hz = 20971520u;
    k64f_bus_hz = 20971520u / 2u;
    return rc;
}

int k64f_clock_init(void)
{
    /* Final dividers first: /1 core, /2 bus, /3 FlexBus, /5 flash are within limits at the
     * 20.97 MHz reset clock and at 50 MHz FBE as well. */
    REG32(SIM_CLKDIV1) = 0x01240000u;
    k64f_core_hz = 20971520u;
    k64f_bus_hz = 20971520u / 2u;
    /* OSC0 in external-clock mode (no crystal: EREFS0 = 0), very-high frequency range. */
    REG8(OSC_CR) = 0x00u;
    /* RANGE0 = 2 (very high), HGO0 = 0, EREFS0 = 0 (external clock); the other bits (LOCRE0,
     * LP, IRCS) keep their values: read-modify-write. */
    REG8(MCG_C2) = (uint8_t)((REG8(MCG_C2) & (uint8_t)~(MCG_C2_RANGE0_MASK | MCG_C2_HGO0 |
                                                      MCG_C2_EREFS0)) | (2u << 4));
    REG8(MCG_C7) = 0x00u;                       /* OSCSEL = OSC0 */
    /* FBE: CLKS = external reference, IREFS = 0, FRDIV = 6: with RANGE0 != 0 that divides by
     * 1280 (RM 25.3.1), 50 MHz / 1280 = 39.0625 kHz, inside the FLL's 31.25-39.0625 kHz. */
    REG8(MCG_C1) = (uint8_t)((2u << 6) | (6u << 3));
    if (wait_s(MCG_S_IREFST, 0u) != 0 || wait_s((uint8_t)(3u << MCG_S_CLKST_SHIFT),
                                                 (uint8_t)(2u << MCG_S_CLKST_SHIFT)) != 0) {
        (void)back_to_fei();        /* no external clock: the switch never happened */
        return -1;
    }
    k64f_core_hz = 50000000u;
    k64f_bus_hz = 25000000u;
    /* PBE: PRDIV0 = 0x13 (/20 -> 2.5 MHz), VDIV0 = 0x18 (x48 -> 120 MHz), PLLS = 1. */
    REG8(MCG_C5) = 0x13u;
    REG8(MCG_C6) = (uint8_t)(0x40u | 0x18u);
    if (wait_s(MCG_S_PLLST, MCG_S_PLLST) != 0 || wait_s(MCG_S_LOCK0, MCG_S_LOCK0) != 0) {
        (void)back_to_fei();
        return -1;
    }
    /* PEE: CLKS = PLL output. */
    REG8(MCG_C1) = (uint8_t)(6u << 3);
    if (wait_s((uint8_t)(3u << MCG_S_CLKST_SHIFT), (uint8_t)(3u << MCG_S_CLKST_SHIFT)) != 0) {
        REG8(MCG_C1) = (uint8_t)((2u << 6) | (6u << 3));       /* PEE -> PBE first */
        (void)wait_s((uint8_t)(3u << MCG_S_CLKST_SHIFT), (uint8_t)(2u << MCG_S_CLKST_SHIFT));
        (void)back_to_fei();
        return -1;
    }
    k64f_core_hz = K64F_CORE_HZ;
    k64f_bus_hz = K64F_BUS_HZ;
    return 0;
}
