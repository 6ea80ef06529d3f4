/* clusterspace mps2 port: memory layout for qemu-system-arm -M mps2-an386, sized to the robot budget.
 * FLASH is the first 64 KiB of ZBT SSRAM1 at 0 (QEMU's stand-in for flash), RAM the first 16 KiB of SSRAM2 at
 * 0x20000000. Anything that does not fit is a link error ("region ... overflowed").
 * RAM order: stack first (an overflow runs into the MPU no-access region below RAM, see startup.c), .data, .bss.
 * There is no heap: malloc does not link. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 64K
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 16K
}

__stack_size = DEFINED(__stack_size) ? __stack_size : 6K;

ENTRY(mps2_reset_handler)

SECTIONS
{
    .vectors : ALIGN(4)
    {
        LONG(__stack_top)
        KEEP(*(.vectors))
    } > FLASH

    .text : ALIGN(4)
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

    .stack (NOLOAD) : ALIGN(8)
    {
        __stack_bottom = .;
        . += __stack_size;
        . = ALIGN(8);
        __stack_top = .;
    } > RAM

    .data : ALIGN(4)
    {
        __data_start = .;
        *(.data .data.*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM AT > FLASH
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(4)
    {
        __bss_start = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > RAM

    ASSERT(__stack_bottom == ORIGIN(RAM), "the stack must start at the bottom of RAM (overflow guard)")

    /DISCARD/ : { *(.init) *(.fini) *(.init_array*) *(.fini_array*) *(.preinit_array*) }
}
