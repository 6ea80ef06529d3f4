/// clusterspace mps2 port: Arm semihosting (QEMU `-semihosting-config enable=on,target=native`).
///
/// The console collects characters into one fixed line buffer and hands each complete line to the debugger with
/// SYS_WRITE0 (QEMU prints it on its standard error). mps2_exit() ends the emulation with SYS_EXIT_EXTENDED, so QEMU's
/// own exit status is the program's. Without a debugger attached these calls stop the core (BKPT): use them only
/// in test, bench and selftest images, never in a flight image that runs without semihosting.
#ifndef MPS2_SEMIHOST_H
#define MPS2_SEMIHOST_H

#include <stddef.h>
#include <stdint.h>

/// Adds one character to the console line; a '\n' or a full buffer (128 bytes) writes the line out. Never fails.
void mps2_console_putc(int character);

/// Writes out whatever the console line holds. Never fails.
void mps2_console_flush(void);

/// Adds a NUL-terminated string to the console line. A NULL string writes "(null)".
void mps2_console_puts(const char *text);

/// Adds value in decimal, without padding.
void mps2_console_put_u64(uint64_t value);

/// Adds value as 0x followed by exactly 8 hexadecimal digits.
void mps2_console_put_hex32(uint32_t value);

/// Adds numerator / denominator in decimal with exactly two fraction digits, rounded to nearest; denominator 0 adds
/// "nan".
void mps2_console_put_ratio(uint64_t numerator, uint64_t denominator);

/// Copies the command line the debugger holds (QEMU: the -kernel path, a space, then the -append text) into
/// buffer, NUL-terminated. Returns its length (>= 0), or CS_ERR_ARGUMENT for a NULL buffer or capacity < 2, or
/// CS_ERR_CAPACITY when the line does not fit or the debugger refuses.
int mps2_semihost_cmdline(char *buffer, size_t capacity);

/// Reads the host file at path (SYS_OPEN "rb", SYS_READ, SYS_CLOSE) into buffer. Returns the byte count (>= 0),
/// CS_ERR_ARGUMENT for NULL or capacity 0, CS_ERR_NOT_FOUND when the debugger cannot open it, CS_ERR_CAPACITY when
/// the file holds more than capacity bytes or the read fails.
int mps2_semihost_read_file(const char *path, uint8_t *buffer, size_t capacity);

/// Flushes the console and ends the program: QEMU exits with status (0..255 are reported exactly). Never returns.
void mps2_exit(int status) __attribute__((noreturn));

#endif
