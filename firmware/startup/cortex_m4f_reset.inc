/* cortex_m4f_reset.inc - the reset steps both startups share (K64F and QEMU mps2-an386), as GNU
 * as macros: FPU access before any float instruction, and the C runtime's .data/.bss set-up.
 * Clobbers r0-r3. The linker scripts define __data_load__/__data_start__/__data_end__ and
 * __bss_start__/__bss_end__ (word aligned). */

/* CPACR (0xE000ED88): CP10 and CP11 full access, then DSB/ISB so that the very next
 * instruction may be a float one. */
    .macro fpu_enable
    ldr     r0, =0xE000ED88
    ldr     r1, [r0]
    orr     r1, r1, #(0xF << 20)
    str     r1, [r0]
    dsb
    isb
    .endm

/* .data: copy the load image from flash; .bss: zero. */
    .macro c_runtime_init
    ldr     r0, =__data_load__
    ldr     r1, =__data_start__
    ldr     r2, =__data_end__
1:  cmp     r1, r2
    ittt    lo
    ldrlo   r3, [r0], #4
    strlo   r3, [r1], #4
    blo     1b
    ldr     r1, =__bss_start__
    ldr     r2, =__bss_end__
    movs    r3, #0
2:  cmp     r1, r2
    itt     lo
    strlo   r3, [r1], #4
    blo     2b
    .endm
