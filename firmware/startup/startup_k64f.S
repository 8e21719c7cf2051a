/* startup_k64f.S - reset and vector table of the MK64FN1M0VLL12: 16 core + 86 device vectors,
 * FPU enabled before any C runs, watchdog unlocked and disabled inside its 256-bus-clock window,
 * .data copied from flash and .bss zeroed, then main(). Facts: hardware-notes 1 and 2.
 *
 * Why assembly: gcc may save d-registers (vpush) in the prologue of a C reset handler, which
 * faults (NOCP) while CPACR still denies the FPU; and the WDOG unlock needs two 16-bit writes no
 * more than 20 bus clocks apart, which C at -O0 cannot promise. */
    .syntax unified
    .cpu cortex-m4
    .fpu fpv4-sp-d16
    .thumb

#include "cortex_m4f_reset.inc"

/* One vector: a weak alias to Default_Handler that a C handler of the same name overrides. */
    .macro vec name
    .weak \name
    .thumb_set \name, Default_Handler
    .long \name
    .endm

    .section .isr_vector, "a", %progbits
    .align 2
    .globl __isr_vector
__isr_vector:
    .long __StackTop                /* initial MSP */
    .long Reset_Handler
    vec NMI_Handler                 /* PTA4 / SW3 on the FRDM-K64F */
    vec HardFault_Handler
    vec MemManage_Handler
    vec BusFault_Handler
    vec UsageFault_Handler
    .long 0, 0, 0, 0                /* reserved */
    vec SVC_Handler
    vec DebugMon_Handler
    .long 0                         /* reserved */
    vec PendSV_Handler
    vec SysTick_Handler
    /* IRQ 0..15 */
    vec DMA0_IRQHandler
    vec DMA1_IRQHandler
    vec DMA2_IRQHandler
    vec DMA3_IRQHandler
    vec DMA4_IRQHandler
    vec DMA5_IRQHandler
    vec DMA6_IRQHandler
    vec DMA7_IRQHandler
    vec DMA8_IRQHandler
    vec DMA9_IRQHandler
    vec DMA10_IRQHandler
    vec DMA11_IRQHandler
    vec DMA12_IRQHandler
    vec DMA13_IRQHandler
    vec DMA14_IRQHandler
    vec DMA15_IRQHandler
    /* IRQ 16..31 */
    vec DMA_Error_IRQHandler
    vec MCM_IRQHandler
    vec FTFE_IRQHandler
    vec Read_Collision_IRQHandler
    vec LVD_LVW_IRQHandler
    vec LLWU_IRQHandler
    vec WDOG_EWM_IRQHandler
    vec RNG_IRQHandler
    vec I2C0_IRQHandler             /* 24 */
    vec I2C1_IRQHandler             /* 25 */
    vec SPI0_IRQHandler
    vec SPI1_IRQHandler
    vec I2S0_Tx_IRQHandler
    vec I2S0_Rx_IRQHandler
    vec UART0_LON_IRQHandler
    vec UART0_RX_TX_IRQHandler      /* 31 */
    /* IRQ 32..47 */
    vec UART0_ERR_IRQHandler
    vec UART1_RX_TX_IRQHandler
    vec UART1_ERR_IRQHandler
    vec UART2_RX_TX_IRQHandler
    vec UART2_ERR_IRQHandler
    vec UART3_RX_TX_IRQHandler      /* 37: Roboteq */
    vec UART3_ERR_IRQHandler
    vec ADC0_IRQHandler
    vec CMP0_IRQHandler
    vec CMP1_IRQHandler
    vec FTM0_IRQHandler             /* 42 */
    vec FTM1_IRQHandler
    vec FTM2_IRQHandler             /* 44 */
    vec CMT_IRQHandler
    vec RTC_IRQHandler
    vec RTC_Seconds_IRQHandler
    /* IRQ 48..63 */
    vec PIT0_IRQHandler             /* 48: 50 Hz tick */
    vec PIT1_IRQHandler
    vec PIT2_IRQHandler
    vec PIT3_IRQHandler
    vec PDB0_IRQHandler
    vec USB0_IRQHandler
    vec USBDCD_IRQHandler
    vec Reserved71_IRQHandler
    vec DAC0_IRQHandler
    vec MCG_IRQHandler
    vec LPTMR0_IRQHandler
    vec PORTA_IRQHandler            /* 59 */
    vec PORTB_IRQHandler            /* 60: left encoder edges */
    vec PORTC_IRQHandler
    vec PORTD_IRQHandler
    vec PORTE_IRQHandler
    /* IRQ 64..79 */
    vec SWI_IRQHandler
    vec SPI2_IRQHandler
    vec UART4_RX_TX_IRQHandler      /* 66: HC-06 */
    vec UART4_ERR_IRQHandler
    vec UART5_RX_TX_IRQHandler
    vec UART5_ERR_IRQHandler
    vec CMP2_IRQHandler
    vec FTM3_IRQHandler
    vec DAC1_IRQHandler
    vec ADC1_IRQHandler
    vec I2C2_IRQHandler
    vec CAN0_ORed_Message_buffer_IRQHandler
    vec CAN0_Bus_Off_IRQHandler
    vec CAN0_Error_IRQHandler
    vec CAN0_Tx_Warning_IRQHandler
    vec CAN0_Rx_Warning_IRQHandler
    /* IRQ 80..85 */
    vec CAN0_Wake_Up_IRQHandler
    vec SDHC_IRQHandler
    vec ENET_1588_Timer_IRQHandler
    vec ENET_Transmit_IRQHandler
    vec ENET_Receive_IRQHandler
    vec ENET_Error_IRQHandler       /* 85 */
    .size __isr_vector, . - __isr_vector

    .text
    .align 2
    .thumb_func
    .globl Reset_Handler
    .type Reset_Handler, %function
Reset_Handler:
    cpsid   i
    fpu_enable                      /* before any float instruction: see the top */
    /* WDOG (0x40052000): UNLOCK = 0xC520 then 0xD928 (<= 20 bus clocks apart), then
     * STCTRLH = 0x01D2 (WDOGEN = 0), all within 256 bus clocks of reset. */
    ldr     r0, =0x40052000
    movw    r1, #0xC520
    movw    r2, #0xD928
    strh    r1, [r0, #0x0E]
    strh    r2, [r0, #0x0E]
    movw    r1, #0x01D2
    strh    r1, [r0, #0x00]
    c_runtime_init
    /* Interrupts stay masked: main() enables them once the board is configured. */
    bl      main
3:  wfi
    b       3b
    .pool
    .size Reset_Handler, . - Reset_Handler

    .align 2
    .thumb_func
    .weak Default_Handler
    .type Default_Handler, %function
Default_Handler:
    /* Unexpected exception: stop here. The motors stop through the Roboteq watchdog (^RWD). */
    b       Default_Handler
    .size Default_Handler, . - Default_Handler
