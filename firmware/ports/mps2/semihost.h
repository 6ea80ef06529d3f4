/// clusterspace mps2 port: Arm semihosting (QEMU `-semihosting-config enable=on,target=native`).
///
/// The console collects characters into one fixed line buffer and hands each complete line to the debugger with
/// SYS_WRITE0 (QEMU prints it on its standard error). mps2_exit() ends the emulation with SYS_EXIT_EXTENDED, so QEMU's
/// own exit status is the program's. SYS_OPEN/SYS_READ/SYS_WRITE/SYS_CLOSE reach host files (QEMU: the host's open(),
/// read() and write() in its CPU thread, paths relative to QEMU's working directory), FIFOs included: main.c's HIL
/// lockstep link and radio over --hil-fifos and --radio-fifos. Without a debugger attached these calls stop the core
/// (BKPT): use them only in test, bench and selftest images, never in a flight image that runs without semihosting.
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

/// SYS_OPEN modes (the ISO C fopen() mode strings of the semihosting specification).
#define MPS2_SEMIHOST_MODE_RB 1u      ///< "rb": read; a FIFO blocks until a writer opens it.
#define MPS2_SEMIHOST_MODE_RPLUSB 3u  ///< "r+b": read and write, never creates (a FIFO opens at once on Linux).
#define MPS2_SEMIHOST_MODE_WB 5u      ///< "wb": write, creates or truncates.

/// Opens the host file at path (NUL-terminated) with SYS_OPEN in mode (MPS2_SEMIHOST_MODE_*). Blocks as the host's
/// open() does. Returns the handle (>= 0), CS_ERR_ARGUMENT for a NULL path, a path of 4096 characters or more or a
/// mode above 11, or CS_ERR_NOT_FOUND when the debugger cannot open it.
int mps2_semihost_open(const char *path, uint32_t mode);

/// SYS_CLOSE of a handle from mps2_semihost_open(). Returns CS_OK, or CS_ERR_ARGUMENT when the debugger refuses.
int mps2_semihost_close(int handle);

/// One SYS_READ of at most capacity bytes into buffer: blocks as the host's read() does (on a FIFO: until some
/// bytes are there, or every writer has closed it). Returns the bytes read (0..capacity; 0 is the end of the file
/// or an error: the debugger tells them apart only by errno, which is not asked for), or CS_ERR_ARGUMENT for a
/// negative handle, a NULL buffer or a capacity of 0 or above INT32_MAX.
int mps2_semihost_read(int handle, uint8_t *buffer, size_t capacity);

/// One SYS_WRITE of length bytes: blocks as the host's write() does (on a FIFO: until there is room; up to 4096
/// bytes go in at once or not at all). Returns the bytes written (0..length; 0 for an error, e.g. no reader), or
/// CS_ERR_ARGUMENT for a negative handle, NULL bytes or a length of 0 or above INT32_MAX.
int mps2_semihost_write(int handle, const uint8_t *bytes, size_t length);

/// SYS_TIME: the host's clock, seconds since 1970-01-01 UTC (0 when the debugger refuses).
uint32_t mps2_semihost_time_s(void);

/// Reads the host file at path (SYS_OPEN "rb", SYS_READ, SYS_CLOSE) into buffer. Returns the byte count (>= 0),
/// CS_ERR_ARGUMENT for NULL or capacity 0, CS_ERR_NOT_FOUND when the debugger cannot open it, CS_ERR_CAPACITY when
/// the file holds more than capacity bytes or the read fails.
int mps2_semihost_read_file(const char *path, uint8_t *buffer, size_t capacity);

/// Flushes the console and ends the program: QEMU exits with status (0..255 are reported exactly). Never returns.
void mps2_exit(int status) __attribute__((noreturn));

#endif
