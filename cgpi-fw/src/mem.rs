//! Word-aligned `memcpy` and `memclr` in blocks of 32 bytes, for the
//! Thumb-2 cores (Cortex-M3, M4F, M7, M33).
//!
//! Owns: `__aeabi_memcpy4`/`__aeabi_memcpy8` and
//! `__aeabi_memclr4`/`__aeabi_memclr8`, the run-time ABI's copies and
//! clears of 4-byte-aligned memory (ARM IHI 0043, §4.3.4), which LLVM calls
//! for every aligned copy or zeroing it does not inline (the adapter's
//! 3.4-KB candidate state, its 1.4-KB evaluations, a memory entry).
//! Must not touch: anything else; unaligned copies, `memmove` and `memset`
//! stay `compiler_builtins`'.
//!
//! Why: `compiler_builtins` defines these weakly (so that a platform can
//! replace them) as one word per iteration, 7 estimated Cortex-M4 cycles
//! per word copied and 5 per word cleared (`cgpi-cycles`, docs/CYCLES.md).
//! Here eight registers move 32 bytes per `ldm`/`stm` pair: 1 + 8 cycles
//! each, about 21 cycles per 32 bytes copied and 12 per 32 bytes cleared;
//! the rest (0 to 31 bytes) a word, then a byte, at a time. What is copied
//! is unchanged, so every result is the same bits (each board's digests
//! and golden replays, `tests/tests/firmware_bench.rs`, `boards.rs`).
//!
//! The calling convention is the base procedure call standard: arguments
//! in `r0`-`r2`; `r0`-`r3`, `r12` and the flags may be changed; `r4`-`r8`
//! and `lr` (the block's other registers) are pushed and popped around the
//! block loop. `ldm`/`stm` of several registers are
//! interruptible and continuable on M-profile cores (ARMv7-M ARM, B1.5.10),
//! so the blocks do not lengthen interrupt latency.

core::arch::global_asm!(
    ".syntax unified",
    ".thumb",
    ".section .text.cgpi_fw_mem,\"ax\",%progbits",
    ".balign 4",
    // __aeabi_memcpy4(dst: r0, src: r1, n: r2): dst and src 4-aligned.
    ".global __aeabi_memcpy4",
    ".global __aeabi_memcpy8",
    ".type __aeabi_memcpy4,%function",
    ".thumb_func",
    "__aeabi_memcpy4:",
    "    subs    r2, r2, #32",
    "    blo     12f",
    "    push    {{r4-r8, lr}}",
    // 32 bytes: r3-r8, r12 and lr (saved above).
    "11: ldmia   r1!, {{r3-r8, r12, lr}}",
    "    subs    r2, r2, #32",
    "    stmia   r0!, {{r3-r8, r12, lr}}",
    "    bhs     11b",
    "    pop     {{r4-r8, lr}}",
    // 0 to 31 bytes left: words, then bytes.
    "12: adds    r2, r2, #32",
    "13: subs    r2, r2, #4",
    "    blo     14f",
    "    ldr     r3, [r1], #4",
    "    str     r3, [r0], #4",
    "    b       13b",
    "14: adds    r2, r2, #4",
    "    beq     16f",
    "15: ldrb    r3, [r1], #1",
    "    strb    r3, [r0], #1",
    "    subs    r2, r2, #1",
    "    bne     15b",
    "16: bx      lr",
    ".size __aeabi_memcpy4, . - __aeabi_memcpy4",
    ".thumb_set __aeabi_memcpy8, __aeabi_memcpy4",
    ".balign 4",
    // __aeabi_memclr4(dst: r0, n: r1): dst 4-aligned.
    ".global __aeabi_memclr4",
    ".global __aeabi_memclr8",
    ".type __aeabi_memclr4,%function",
    ".thumb_func",
    "__aeabi_memclr4:",
    "    movs    r2, #0",
    "    subs    r1, r1, #32",
    "    blo     22f",
    "    push    {{r4-r8, lr}}",
    "    movs    r3, #0",
    "    movs    r4, #0",
    "    movs    r5, #0",
    "    movs    r6, #0",
    "    movs    r7, #0",
    "    mov     r8, r2",
    "    mov     lr, r2",
    // 32 bytes: r2-r8 and lr, all zero.
    "21: stmia   r0!, {{r2-r8, lr}}",
    "    subs    r1, r1, #32",
    "    bhs     21b",
    "    pop     {{r4-r8, lr}}",
    "22: adds    r1, r1, #32",
    "23: subs    r1, r1, #4",
    "    blo     24f",
    "    str     r2, [r0], #4",
    "    b       23b",
    "24: adds    r1, r1, #4",
    "    beq     26f",
    "25: strb    r2, [r0], #1",
    "    subs    r1, r1, #1",
    "    bne     25b",
    "26: bx      lr",
    ".size __aeabi_memclr4, . - __aeabi_memclr4",
    ".thumb_set __aeabi_memclr8, __aeabi_memclr4",
);
