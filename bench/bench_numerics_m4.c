/* bench_numerics_m4.c - instruction-count proxy for the numerics layer on the emulated
 * Cortex-M4F (QEMU mps2-an386 with -icount shift=0: 1 instruction = 1 ns, SysTick at 25 MHz,
 * so one SysTick count is about 40 instructions retired; not an M4 cycle count, see
 * hardware-notes section 9). Run by bench/bench_numerics.py; prints "name ticks calls". */
#include <stdint.h>
#include "arm_math.h"
#include "fw_math.h"

int main(void);

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define CALLS 1000u

static volatile float sink;

static void write0(const char *s)
{
    register uint32_t r0 __asm__("r0") = 0x04u;
    register const char *r1 __asm__("r1") = s;
    __asm__ volatile("bkpt #0xab" : "+r"(r0) : "r"(r1) : "memory");
}

static void report(const char *name, uint32_t ticks)
{
    char line[48];
    char *p = line;
    char digits[12];
    int n = 0;
    while (*name != '\0') {
        *p++ = *name++;
    }
    *p++ = ' ';
    do {
        digits[n++] = (char)('0' + ticks % 10u);
        ticks /= 10u;
    } while (ticks != 0u);
    while (n > 0) {
        *p++ = digits[--n];
    }
    *p++ = '\n';
    *p = '\0';
    write0(line);
}

static uint32_t start(void)
{
    SYST_CSR = 0u;
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u;              /* enable, processor clock, no interrupt */
    return SYST_CVR;
}

static uint32_t elapsed(uint32_t t0)
{
    return (t0 - SYST_CVR) & 0x00FFFFFFu;   /* counts down */
}

static float input(uint32_t i)
{
    return (float)(int32_t)(i * 2654435761u >> 20) * 1.0e-3f - 2.0f;   /* about -2..2 */
}

int main(void)
{
    uint32_t i, t;
    float a[16], b[16], c[16], inv[16];
    arm_matrix_instance_f32 A, B, C, I;

    t = start();
    for (i = 0u; i < CALLS; i++) { sink = input(i); }
    report("loop_overhead", elapsed(t));
    t = start();
    for (i = 0u; i < CALLS; i++) { sink = fw_sinf(input(i) * 20.0f); }
    report("fw_sinf", elapsed(t));
    t = start();
    for (i = 0u; i < CALLS; i++) { float s, co; fw_sincosf(input(i) * 20.0f, &s, &co); sink = s + co; }
    report("fw_sincosf", elapsed(t));
    t = start();
    for (i = 0u; i < CALLS; i++) { sink = fw_atan2f(input(i), input(i + 7u)); }
    report("fw_atan2f", elapsed(t));
    t = start();
    for (i = 0u; i < CALLS; i++) { sink = fw_sqrtf(input(i) + 3.0f); }
    report("fw_sqrtf", elapsed(t));
    t = start();
    for (i = 0u; i < CALLS; i++) { sink = fw_wrap_pi(input(i) * 5.0f); }
    report("fw_wrap_pi", elapsed(t));

    for (i = 0u; i < 16u; i++) {
        a[i] = input(i);
        b[i] = input(i + 16u);
    }
    a[0] += 4.0f; a[5] += 4.0f; a[10] += 4.0f; a[15] += 4.0f;    /* well conditioned */
    for (uint32_t n = 2u; n <= 4u; n++) {
        static const char *names_mult[] = { "", "", "mat_mult_2x2", "mat_mult_3x3", "mat_mult_4x4" };
        static const char *names_inv[] = { "", "", "mat_inverse_2x2", "mat_inverse_3x3",
                                           "mat_inverse_4x4" };
        arm_mat_init_f32(&A, (uint16_t)n, (uint16_t)n, a);
        arm_mat_init_f32(&B, (uint16_t)n, (uint16_t)n, b);
        arm_mat_init_f32(&C, (uint16_t)n, (uint16_t)n, c);
        arm_mat_init_f32(&I, (uint16_t)n, (uint16_t)n, inv);
        t = start();
        for (i = 0u; i < CALLS; i++) { (void)arm_mat_mult_f32(&A, &B, &C); sink = c[0]; }
        report(names_mult[n], elapsed(t));
        t = start();
        for (i = 0u; i < CALLS; i++) {
            uint32_t j;
            for (j = 0u; j < n * n; j++) { c[j] = a[j]; }   /* inverse overwrites its source */
            arm_mat_init_f32(&C, (uint16_t)n, (uint16_t)n, c);
            (void)arm_mat_inverse_f32(&C, &I);
            sink = inv[0];
        }
        report(names_inv[n], elapsed(t));
        t = start();
        for (i = 0u; i < CALLS; i++) {
            uint32_t j;
            for (j = 0u; j < n * n; j++) { c[j] = a[j]; }
            sink = c[0];
        }
        report("copy_overhead", elapsed(t));
    }
    write0("END\n");
    return 0;
}
