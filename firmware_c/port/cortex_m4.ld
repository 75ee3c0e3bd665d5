/*
 * cortex_m4.ld - minimal Cortex-M4 image for processor-in-the-loop runs in an emulator.
 *
 * Flash at 0x08000000 (512 KiB), SRAM at 0x20000000 (128 KiB), the sizes of an
 * STM32G4-class part. No HAL: the vector table, .text and .rodata (the const weight tables,
 * 1 KiB aligned) stay in flash; .data is stored in flash and copied to SRAM by pil_init()
 * (startup_pil.c); .bss is zeroed there. The stack grows down from the top of SRAM; no heap.
 */
ENTRY(pil_reset)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 512K
    SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

_estack = ORIGIN(SRAM) + LENGTH(SRAM);

SECTIONS
{
    .isr_vector : ALIGN(4)
    {
        KEEP(*(.isr_vector))
    } > FLASH

    .text : ALIGN(4)
    {
        *(.text .text.*)
        . = ALIGN(4);
    } > FLASH

    /* Const tables on their own 1 KiB pages (the emulator's page size), so the harness can
     * watch data reads from flash without watching instruction fetches. */
    .rodata : ALIGN(1024)
    {
        _srodata = .;
        *(.rodata .rodata.*)
        . = ALIGN(1024);
        _erodata = .;
    } > FLASH

    .ARM.exidx : ALIGN(4)
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    .data : ALIGN(4)
    {
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > SRAM AT > FLASH
    _sidata = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(4)
    {
        _sbss = .;
        *(.bss .bss.* COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > SRAM

    /* Everything above _ebss up to _estack is free for the stack and the harness arena. */
    _end_of_static_ram = .;
}
