/* semihost.h - ARM semihosting calls (BKPT 0xAB) used by the QEMU mps2 builds: files for the
 * replay, console text, the exit status. Handled by QEMU's -semihosting; on hardware without a
 * debugger BKPT faults, so only the mps2 board layer uses this. */
#ifndef SEMIHOST_H
#define SEMIHOST_H

#include <stddef.h>
#include <stdint.h>

#define SH_MODE_RB 1    /* fopen "rb" */
#define SH_MODE_WB 5    /* fopen "wb" */

int sh_open(const char *path, int mode);            /* handle, or -1 */
int sh_close(int fd);
/* Bytes transferred (the semihosting call returns what was NOT transferred). */
size_t sh_read(int fd, void *buf, size_t n);
size_t sh_write(int fd, const void *buf, size_t n);
void sh_puts(const char *s);                         /* to QEMU's stdout */
/* The command line (-append or -semihosting-config arg=...) into buf; 0 or -1. */
int sh_cmdline(char *buf, size_t cap);
void mps2_exit(int code);                            /* SYS_EXIT_EXTENDED: QEMU exits with code */

#endif
