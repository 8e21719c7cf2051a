/* startup_mps2.S - reset and vector table for QEMU mps2-an386 (Cortex-M4F, 16 core + 32 IRQ
 * vectors): FPU enabled in assembly before any C, .data copied (QEMU loads the ELF at its LMA and
 * does nothing else), .bss zeroed, then main(). No watchdog, clock or pin set-up: those K64F
 * registers do not exist here (hardware-notes 8). */
    .syntax unified
    .cpu cortex-m4
    .fpu fpv4-sp-d16
    .thumb

#include "cortex_m4f_reset.inc"

    .macro vec name
    .weak \name
    .thumb_set \name, Default_Handler
    .long \name
    .endm

    .section .isr_vector, "a", %progbits
    .align 2
    .globl __isr_vector
__isr_vector:
    .long __StackTop
    .long Reset_Handler
    vec NMI_Handler
    vec HardFault_Handler
    vec MemManage_Handler
    vec BusFault_Handler
    vec UsageFault_Handler
    .long 0, 0, 0, 0
    vec SVC_Handler
    vec DebugMon_Handler
    .long 0
    vec PendSV_Handler
    vec SysTick_Handler
    .rept 32
    .long Default_Handler
    .endr
    .size __isr_vector, . - __isr_vector

    .text
    .align 2
    .thumb_func
    .globl Reset_Handler
    .type Reset_Handler, %function
Reset_Handler:
    cpsid   i
    fpu_enable
    c_runtime_init
    bl      main
    bl      mps2_exit               /* main returned: leave QEMU with its status */
3:  b       3b
    .pool
    .size Reset_Handler, . - Reset_Handler

    .align 2
    .thumb_func
    .weak Default_Handler
    .type Default_Handler, %function
Default_Handler:
    /* Unexpected exception under QEMU: report it and exit with status 99 (not a hang). */
    movs    r0, #99
    bl      mps2_exit
    b       Default_Handler
    .size Default_Handler, . - Default_Handler
