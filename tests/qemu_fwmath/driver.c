/* driver.c - prints the bit patterns of the fw_math functions (and a few matrix routines) for
 * the inputs in the generated inputs.h, one line per input, over semihosting; run under QEMU
 * by tests/test_fw_math.py, which compares every word with the host build. Test code only. */
#include <stdint.h>
#include "arm_math.h"
#include "fw_math.h"
#include "inputs.h"   /* N_IN, X_BITS[], Y_BITS[], X2_BITS[], N_MAT, MAT_BITS[][16] */

int main(void);

static void semihost_write0(const char *s)
{
    register uint32_t r0 __asm__("r0") = 0x04u;   /* SYS_WRITE0 */
    register const char *r1 __asm__("r1") = s;
    __asm__ volatile("bkpt #0xab" : "+r"(r0) : "r"(r1) : "memory");
}

typedef union {
    float f;
    uint32_t u;
} bits_t;

static float from_bits(uint32_t u)
{
    bits_t b;
    b.u = u;
    return b.f;
}

static char *put_hex(char *p, float f)
{
    static const char digits[] = "0123456789abcdef";
    bits_t b;
    int i;
    b.f = f;
    for (i = 7; i >= 0; i--) {
        *p++ = digits[(b.u >> (4 * i)) & 0xfu];
    }
    *p++ = ' ';
    return p;
}

int main(void)
{
    static char line[20 * 9];   /* up to 17 words of 9 chars + NUL */
    uint32_t i, j;
    for (i = 0u; i < N_IN; i++) {
        float x = from_bits(X_BITS[i]);
        float s, c;
        char *p = line;
        fw_sincosf(x, &s, &c);
        p = put_hex(p, fw_sinf(x));
        p = put_hex(p, fw_cosf(x));
        p = put_hex(p, s);
        p = put_hex(p, c);
        p = put_hex(p, fw_atan2f(from_bits(Y_BITS[i]), from_bits(X2_BITS[i])));
        p = put_hex(p, fw_atanf(x));
        p = put_hex(p, fw_sqrtf(x));
        p = put_hex(p, fw_wrap_pi(x));
        p[-1] = '\n';
        *p = '\0';
        semihost_write0(line);
    }
    for (i = 0u; i < N_MAT; i++) {
        /* inverse (status as a float-sized word, then 16 floats) and A * A^T of a 4x4 */
        float a[16], inv[16], at[16], prod[16];
        arm_matrix_instance_f32 A, I, T, P;
        arm_status st;
        char *p = line;
        for (j = 0u; j < 16u; j++) {
            a[j] = from_bits(MAT_BITS[i][j]);
        }
        arm_mat_init_f32(&A, 4u, 4u, a);
        arm_mat_init_f32(&I, 4u, 4u, inv);
        arm_mat_init_f32(&T, 4u, 4u, at);
        arm_mat_init_f32(&P, 4u, 4u, prod);
        (void)arm_mat_trans_f32(&A, &T);
        (void)arm_mat_mult_f32(&A, &T, &P);
        st = arm_mat_inverse_f32(&A, &I);
        p = put_hex(p, (float)(int)st);
        for (j = 0u; j < 16u; j++) {
            p = put_hex(p, (st == ARM_MATH_SUCCESS) ? inv[j] : 0.0f);
        }
        p[-1] = '\n';
        *p = '\0';
        semihost_write0(line);
        p = line;
        for (j = 0u; j < 16u; j++) {
            p = put_hex(p, prod[j]);
        }
        p[-1] = '\n';
        *p = '\0';
        semihost_write0(line);
    }
    semihost_write0("END\n");
    return 0;
}
