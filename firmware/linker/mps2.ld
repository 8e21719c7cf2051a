/* mps2.ld - layout for QEMU mps2-an386 (Cortex-M4F): "flash" 1 MB at 0 and RAM 192 KB at
 * 0x20000000, the K64F's flash + SRAM_U, so the same layout also boots on netduinoplus2
 * (hardware-notes 8). QEMU loads the ELF at its LMA; the startup copies .data itself. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (RX) : ORIGIN = 0x00000000, LENGTH = 0x00100000
    RAM   (RW) : ORIGIN = 0x20000000, LENGTH = 0x00030000
}

__stack_size__ = DEFINED(__stack_size__) ? __stack_size__ : 0x2000;

SECTIONS
{
    .isr_vector :
    {
        __vectors_start__ = .;
        KEEP(*(.isr_vector))
        __vectors_end__ = .;
    } > FLASH

    .text :
    {
        . = ALIGN(4);
        *(.text .text.*)
        *(.rodata .rodata.*)
        KEEP(*(.init))
        KEEP(*(.fini))
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    . = ALIGN(4);
    __etext = .;

    .data : AT(__etext)
    {
        . = ALIGN(4);
        __data_start__ = .;
        *(.data .data.*)
        . = ALIGN(4);
        __data_end__ = .;
    } > RAM
    __data_load__ = LOADADDR(.data);

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        __bss_start__ = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end__ = .;
    } > RAM

    .stack ORIGIN(RAM) + LENGTH(RAM) - __stack_size__ (NOLOAD) :
    {
        __StackLimit = .;
        . += __stack_size__;
        __StackTop = .;
    } > RAM

    end = __bss_end__;
    __end__ = end;
}

ASSERT(__vectors_end__ - __vectors_start__ == (16 + 32) * 4, "mps2-an386 vector table: 16 + 32 entries")
ASSERT(__bss_end__ <= __StackLimit, "RAM overflow: .bss runs into the stack")
