/* startup.S - minimal Cortex-M4F reset for the QEMU mps2-an386 bit-exactness test ELF only
 * (the firmware has its own startup). Enables the FPU before any C runs (a C prologue may
 * already save FP registers), copies .data, clears .bss, calls main and hands main's return
 * value to QEMU as its exit status via semihosting SYS_EXIT_EXTENDED. */
    .syntax unified
    .cpu cortex-m4
    .fpu fpv4-sp-d16
    .thumb

    .section .vectors, "a"
    .align 2
    .word _stack_top
    .word Reset_Handler
    .rept 14
    .word Fault_Handler         /* NMI, HardFault, ... SysTick: any of them ends the test */
    .endr

    .text
    .thumb_func
    .global Reset_Handler
Reset_Handler:
    ldr r0, =0xE000ED88         /* CPACR: CP10, CP11 full access */
    ldr r1, [r0]
    orr r1, r1, #(0xF << 20)
    str r1, [r0]
    dsb
    isb
    ldr r0, =_sidata
    ldr r1, =_sdata
    ldr r2, =_edata
1:  cmp r1, r2
    bhs 2f
    ldr r3, [r0], #4
    str r3, [r1], #4
    b 1b
2:  ldr r1, =_sbss
    ldr r2, =_ebss
    movs r3, #0
3:  cmp r1, r2
    bhs 4f
    str r3, [r1], #4
    b 3b
4:  bl main
    b exit_with_r0

    .thumb_func
Fault_Handler:
    movs r0, #99
    /* fall through */
    .thumb_func
exit_with_r0:
    mov r3, r0                  /* block {ADP_Stopped_ApplicationExit, code} at sp */
    ldr r2, =0x20026
    push {r2, r3}
    mov r1, sp
    movs r0, #0x20              /* SYS_EXIT_EXTENDED */
    bkpt #0xab
5:  b 5b
