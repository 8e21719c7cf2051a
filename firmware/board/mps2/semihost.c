/* semihost.c - semihosting calls for the QEMU target (operation numbers from the ARM
 * semihosting specification: SYS_OPEN 0x01, SYS_CLOSE 0x02, SYS_WRITE0 0x04, SYS_WRITE 0x05,
 * SYS_READ 0x06, SYS_GET_CMDLINE 0x15, SYS_EXIT_EXTENDED 0x20). */
#include "semihost.h"

static int sh_call(int op, void *arg)
{
    register int r0 __asm("r0") = op;
    register void *r1 __asm("r1") = arg;
    __asm volatile ("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static size_t sh_strlen(const char *s)
{
    size_t n = 0u;
    while (s[n] != '\0')
        ++n;
    return n;
}

int sh_open(const char *path, int mode)
{
    uint32_t a[3];
    a[0] = (uint32_t)(uintptr_t)path;
    a[1] = (uint32_t)mode;
    a[2] = (uint32_t)sh_strlen(path);
    return sh_call(0x01, a);
}

int sh_close(int fd)
{
    uint32_t a[1];
    a[0] = (uint32_t)fd;
    return sh_call(0x02, a);
}

size_t sh_read(int fd, void *buf, size_t n)
{
    uint32_t a[3];
    int left;
    a[0] = (uint32_t)fd;
    a[1] = (uint32_t)(uintptr_t)buf;
    a[2] = (uint32_t)n;
    left = sh_call(0x06, a);
    return (left < 0 || (size_t)left > n) ? 0u : n - (size_t)left;
}

size_t sh_write(int fd, const void *buf, size_t n)
{
    uint32_t a[3];
    int left;
    a[0] = (uint32_t)fd;
    a[1] = (uint32_t)(uintptr_t)buf;
    a[2] = (uint32_t)n;
    left = sh_call(0x05, a);
    return (left < 0 || (size_t)left > n) ? 0u : n - (size_t)left;
}

void sh_puts(const char *s)
{
    (void)sh_call(0x04, (void *)(uintptr_t)s);
}

int sh_cmdline(char *buf, size_t cap)
{
    uint32_t a[2];
    a[0] = (uint32_t)(uintptr_t)buf;
    a[1] = (uint32_t)cap;
    return sh_call(0x15, a) == 0 ? 0 : -1;
}

void mps2_exit(int code)
{
    uint32_t a[2];
    a[0] = 0x20026u;            /* ADP_Stopped_ApplicationExit */
    a[1] = (uint32_t)code;
    for (;;)
        (void)sh_call(0x20, a);
}
