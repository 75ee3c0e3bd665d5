/*
 * cycles_kernels.S - hand-written routines with cycle counts known from the Cortex-M4 TRM
 * timing table, for tests/test_cycles.py (run in Unicorn through export/pil.py).
 */
    .syntax unified
    .thumb
    .text

/* loop_k(k >= 1): k iterations of subs + bne; the bne is taken k - 1 times. */
    .balign 16
    .global loop_k
    .type loop_k, %function
    .thumb_func
loop_k:
1:  subs r0, r0, #1
    bne 1b
    bx lr
    .size loop_k, . - loop_k

/* flash_reads(): one literal load, then three loads from a 16-byte aligned flash table, two of
 * them in the table's first 16-byte line. Returns table[0] + table[1] + table[4]. */
    .balign 16
    .global flash_reads
    .type flash_reads, %function
    .thumb_func
flash_reads:
    ldr r1, =flash_table
    ldr r0, [r1]
    ldr r2, [r1, #4]
    ldr r3, [r1, #16]
    add r0, r0, r2
    add r0, r0, r3
    bx lr
    .ltorg
    .size flash_reads, . - flash_reads

    .section .rodata
    .balign 16
flash_table:
    .word 1, 2, 3, 4, 100, 0, 0, 0

/* split_loads(p): p[0] + p[1]; the two loads straddle a 1 KiB page boundary, where the
 * emulator ends a block without a branch: the second load still pairs with the first. */
    .text
    .balign 1024
    .space 1022
    .global split_loads
    .type split_loads, %function
    .thumb_func
split_loads:
    ldr r1, [r0]
    ldr r2, [r0, #4]
    adds r0, r1, r2
    bx lr
    .size split_loads, . - split_loads
