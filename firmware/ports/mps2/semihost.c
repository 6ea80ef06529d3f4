/* clusterspace mps2 port: semihosting console and exit. */
#include "semihost.h"

#include "cs_common.h"

#define SEMIHOST_SYS_OPEN 0x01
#define SEMIHOST_SYS_CLOSE 0x02
#define SEMIHOST_SYS_WRITE0 0x04
#define SEMIHOST_SYS_WRITE 0x05
#define SEMIHOST_SYS_READ 0x06
#define SEMIHOST_OPEN_MODE_MAX 11u
#define SEMIHOST_PATH_MAX 4096u
#define SEMIHOST_SYS_TIME 0x11
#define SEMIHOST_SYS_GET_CMDLINE 0x15
#define SEMIHOST_SYS_EXIT_EXTENDED 0x20
#define SEMIHOST_ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define CONSOLE_LINE_BYTES 128u

typedef struct {
    char line[CONSOLE_LINE_BYTES + 1u];
    size_t length;
} console_t;

/* The one console of this core (port state: the port is the only place such state may live). */
static console_t g_console;

static int semihost_call(int operation, const void *argument) {
    register int r0 __asm__("r0") = operation;
    register const void *r1 __asm__("r1") = argument;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void mps2_console_flush(void) {
    if (g_console.length > 0u) {
        g_console.line[g_console.length] = '\0';
        (void)semihost_call(SEMIHOST_SYS_WRITE0, g_console.line); /* the console: nowhere to report to */
        g_console.length = 0u;
    }
}

void mps2_console_putc(int character) {
    g_console.line[g_console.length] = (char)character;
    g_console.length++;
    if (character == '\n' || g_console.length >= CONSOLE_LINE_BYTES) {
        mps2_console_flush();
    }
}

void mps2_console_puts(const char *text) {
    const char *cursor = (text != NULL) ? text : "(null)";
    while (*cursor != '\0') {
        mps2_console_putc(*cursor);
        cursor++;
    }
}

void mps2_console_put_u64(uint64_t value) {
    char digits[20];
    size_t count = 0u;
    do {
        digits[count] = (char)('0' + (int)(value % 10u));
        value /= 10u;
        count++;
    } while (value != 0u && count < sizeof digits);
    while (count > 0u) {
        count--;
        mps2_console_putc(digits[count]);
    }
}

void mps2_console_put_hex32(uint32_t value) {
    static const char hex[] = "0123456789abcdef";
    mps2_console_puts("0x");
    for (int shift = 28; shift >= 0; shift -= 4) {
        mps2_console_putc(hex[(value >> (uint32_t)shift) & 0xFu]);
    }
}

void mps2_console_put_ratio(uint64_t numerator, uint64_t denominator) {
    if (denominator == 0u) {
        mps2_console_puts("nan");
        return;
    }
    uint64_t hundredths = (numerator * 100u + denominator / 2u) / denominator;
    mps2_console_put_u64(hundredths / 100u);
    mps2_console_putc('.');
    mps2_console_putc('0' + (int)((hundredths / 10u) % 10u));
    mps2_console_putc('0' + (int)(hundredths % 10u));
}

int mps2_semihost_cmdline(char *buffer, size_t capacity) {
    if (buffer == NULL || capacity < 2u) {
        return CS_ERR_ARGUMENT;
    }
    /* The debugger writes at most length - 1 characters and a NUL, and sets length to the characters written. */
    uint32_t block[2] = {(uint32_t)(uintptr_t)buffer, (uint32_t)capacity};
    buffer[0] = '\0';
    if (semihost_call(SEMIHOST_SYS_GET_CMDLINE, block) != 0 || block[1] >= capacity) {
        buffer[0] = '\0';
        return CS_ERR_CAPACITY;
    }
    buffer[block[1]] = '\0';
    return (int)block[1];
}

int mps2_semihost_open(const char *path, uint32_t mode) {
    if (path == NULL || mode > SEMIHOST_OPEN_MODE_MAX) {
        return CS_ERR_ARGUMENT;
    }
    size_t path_len = 0u;
    while (path_len < SEMIHOST_PATH_MAX && path[path_len] != '\0') {
        path_len++;
    }
    if (path_len >= SEMIHOST_PATH_MAX) {
        return CS_ERR_ARGUMENT;
    }
    uint32_t block[3] = {(uint32_t)(uintptr_t)path, mode, (uint32_t)path_len};
    int handle = semihost_call(SEMIHOST_SYS_OPEN, block);
    return handle >= 0 ? handle : CS_ERR_NOT_FOUND;
}

int mps2_semihost_close(int handle) {
    uint32_t block[1] = {(uint32_t)handle};
    return semihost_call(SEMIHOST_SYS_CLOSE, block) == 0 ? CS_OK : CS_ERR_ARGUMENT;
}

/* SYS_READ and SYS_WRITE return the number of bytes NOT transferred (all of them for an error). */
static int semihost_transfer(int operation, int handle, const void *data, size_t length) {
    uint32_t block[3] = {(uint32_t)handle, (uint32_t)(uintptr_t)data, (uint32_t)length};
    int missing = semihost_call(operation, block);
    if (missing < 0 || (size_t)missing > length) {
        return 0;
    }
    return (int)(length - (size_t)missing);
}

int mps2_semihost_read(int handle, uint8_t *buffer, size_t capacity) {
    if (handle < 0 || buffer == NULL || capacity == 0u || capacity > (size_t)INT32_MAX) {
        return CS_ERR_ARGUMENT;
    }
    return semihost_transfer(SEMIHOST_SYS_READ, handle, buffer, capacity);
}

int mps2_semihost_write(int handle, const uint8_t *bytes, size_t length) {
    if (handle < 0 || bytes == NULL || length == 0u || length > (size_t)INT32_MAX) {
        return CS_ERR_ARGUMENT;
    }
    return semihost_transfer(SEMIHOST_SYS_WRITE, handle, bytes, length);
}

uint32_t mps2_semihost_time_s(void) {
    const int seconds = semihost_call(SEMIHOST_SYS_TIME, NULL); /* the specification wants R1 = 0 */
    return seconds > 0 ? (uint32_t)seconds : 0u;
}

int mps2_semihost_read_file(const char *path, uint8_t *buffer, size_t capacity) {
    if (path == NULL || buffer == NULL || capacity == 0u) {
        return CS_ERR_ARGUMENT;
    }
    int handle = mps2_semihost_open(path, MPS2_SEMIHOST_MODE_RB);
    if (handle < 0) {
        return CS_ERR_NOT_FOUND;
    }
    /* One byte more than capacity tells a too-long file. */
    uint8_t extra = 0u;
    int got = mps2_semihost_read(handle, buffer, capacity);
    int extra_got = mps2_semihost_read(handle, &extra, 1u);
    (void)mps2_semihost_close(handle); /* the file was read; a failed close leaks one host handle */
    if (got < 0 || extra_got != 0) {
        return CS_ERR_CAPACITY;
    }
    return got;
}

void mps2_exit(int status) {
    mps2_console_flush();
    uint32_t block[2] = {SEMIHOST_ADP_STOPPED_APPLICATION_EXIT, (uint32_t)status};
    for (;;) {
        (void)semihost_call(SEMIHOST_SYS_EXIT_EXTENDED, block); /* does not return when it works */
    }
}
