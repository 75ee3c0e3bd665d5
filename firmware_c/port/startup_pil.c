/*
 * startup_pil.c - the smallest start-up a processor-in-the-loop image needs (no HAL, no libc).
 *
 * The harness (verify/pil.py) loads the ELF's load segments as a flash programmer would,
 * calls pil_init() to copy .data and zero .bss, then calls any function with the link register set
 * to pil_halt, where the emulation stops. The vector table holds only the initial stack pointer and
 * the reset entry, which does the same on a board and then waits. memset and memcpy are here
 * because gcc emits calls to them even for freestanding code (struct initialization and copies) and
 * the image links no libc.
 */
#include <stddef.h>
#include <stdint.h>

void pil_init(void);
void pil_halt(void);
void pil_reset(void);

/* Symbols of cortex_m4.ld (addresses only; arrays of unknown size by convention). */
extern uint32_t _estack[];
extern uint32_t _sidata[];
extern uint32_t _sdata[];
extern uint32_t _edata[];
extern uint32_t _sbss[];
extern uint32_t _ebss[];

/** Words between two linker symbols (sizes from addresses, not pointer comparisons). */
static uint32_t pil_words(const uint32_t *start, const uint32_t *end)
{
    return (uint32_t)(((uintptr_t)end - (uintptr_t)start) / sizeof(uint32_t));
}

/** Copy .data from its flash image to SRAM and zero .bss (word loops: the sections are aligned). */
void pil_init(void)
{
    const volatile uint32_t *src = _sidata;
    volatile uint32_t *data = _sdata;
    volatile uint32_t *bss = _sbss;
    uint32_t n_data = pil_words(_sdata, _edata);
    uint32_t n_bss = pil_words(_sbss, _ebss);
    for (uint32_t i = 0; i < n_data; i++) {
        data[i] = src[i];
    }
    for (uint32_t i = 0; i < n_bss; i++) {
        bss[i] = 0u;
    }
}

void *memset(void *dst, int c, size_t n);
void *memcpy(void *restrict dst, const void *restrict src, size_t n);

/* Byte loops; the attribute keeps gcc from turning them back into memset/memcpy calls. */
__attribute__((optimize("no-tree-loop-distribute-patterns"))) void *memset(void *dst, int c,
                                                                           size_t n)
{
    unsigned char *d = dst;
    for (size_t i = 0; i < n; i++) {
        d[i] = (unsigned char)c;
    }
    return dst;
}

__attribute__((optimize("no-tree-loop-distribute-patterns"))) void *
memcpy(void *restrict dst, const void *restrict src, size_t n)
{
    unsigned char *d = dst;
    const unsigned char *s = src;
    for (size_t i = 0; i < n; i++) {
        d[i] = s[i];
    }
    return dst;
}

/** The return address of every harnessed call: the emulator stops when it reaches it. */
void pil_halt(void)
{
    for (;;) {
        __asm__ volatile("bkpt #0");
    }
}

/** Reset entry on a board: initialize memory, then halt (there is no main in a PIL image). */
void pil_reset(void)
{
    pil_init();
    pil_halt();
}

/* Vector table: initial SP and reset entry (an ARMv7-M table may stop after these two). */
__attribute__((section(".isr_vector"), used)) static void (*const pil_vectors[2])(void) = {
    (void (*)(void))(uintptr_t)_estack,
    pil_reset,
};
