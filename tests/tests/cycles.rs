//! The cycle estimator (`cgpi_tests::cycles`, `docs/CYCLES.md`) on a loop
//! whose cycles are counted by hand from the tables: a raw Cortex-M4 image
//! (hand-assembled below, listing beside the bytes) run under QEMU with the
//! same `-d in_asm,exec,nochain` log the estimator reads for the firmware.

use std::io::BufReader;

use cgpi_tests::cycles::{self, Class, Insn, Trace};

/// `llvm-mc -triple thumbv7em-none-eabihf -mcpu=cortex-m4` of the listing
/// below, linked at address 0 (`ld.lld -Ttext=0 --oformat binary`). Word 0
/// is the initial stack pointer, word 1 the reset vector (Thumb bit set).
///
/// Hand count per iteration (Cortex-M4 | Cortex-M7), with the rule used:
///
/// ```text
/// 0x08 reset: ldr r0, =0xE000ED88 ; ldr r1,[r0] ; orr r1,#0xF00000 ; str r1,[r0]
///             dsb ; isb ; adr r2, data ; movs r4, #10 ; sub sp, #16 ; b loop
///             (enables the FPU: outside the counted region)
/// 0x24 loop:  vldr s0, [r2]        2 | 1   previous (b / bne) is not a load
/// 0x28        vldr s1, [r2, #4]    1 | 1   pipelined after a load (s0 not in the address)
/// 0x2c        vmla.f32 s2, s0, s1  3 | 1   s2 not read next
/// 0x30        vmla.f32 s6, s0, s1  3 | 3   next reads s6 as its addend: no M4 stall; M7 waits 2
/// 0x34        vmla.f32 s6, s1, s0  3 | 1
/// 0x38        vmul.f32 s3, s0, s1  2 | 3   s3 read by the next instruction: +1 | +2
/// 0x3c        vadd.f32 s4, s4, s3  1 | 1
/// 0x40        vdiv.f32 s5, s0, s1 15 |18   14 | 16, s5 stored next: +1 | +2
/// 0x44        vstr s5, [sp]        2 | 1
/// 0x48        ldr r3, [r2, #8]     2 | 1   previous (vstr) is not a load
/// 0x4a        ldr r5, [r3]         2 | 1   address is the previous load's result: not pipelined
/// 0x4c        ldr r6, [r2, #12]    1 | 1   pipelined
/// 0x4e        adds r7, r2, #4      1 | 1
/// 0x50        ldr r7, [r7]         3 | 1   address from the previous data processing: +1
/// 0x52        str r7, [sp, #4]     1 | 1   immediate offset
/// 0x54        push {r4, r5}        3 | 2   1 + N | 1 + N/2
/// 0x56        pop {r4, r5}         3 | 2
/// 0x58        bl func              2 | 2   1 + P, P = 1 (target 16-bit)
/// 0x70 func:  bx lr                3 | 2   1 + P, P = 1 + 1 (register target)
/// 0x5c        cmp r4, #5           1 | 1
/// 0x5e        it eq                0 | 1   folded after a 16-bit instruction
/// 0x60        moveq r8, r4         1 | 1
/// 0x62        subs r4, r4, #1      1 | 1
/// 0x64        bne loop             2 | 2   taken: 1 + P, P = 1 (word-aligned target); last: 1 | 1
/// 0x66 exit:  movs r0, #0x18 ; ldr r1, =0x20026 ; bkpt 0xab   (semihosting exit)
/// ```
///
/// 24 instructions per iteration, 58 | 50 cycles with the branch taken;
/// 10 iterations: 240 instructions, 9 * 58 + 57 = 579 M4 cycles and
/// 9 * 50 + 49 = 499 M7 cycles.
const LOOP: [u8; 140] = [
    0x00, 0x10, 0x00, 0x20, 0x09, 0x00, 0x00, 0x00, 0x1e, 0x48, 0x01, 0x68, 0x41, 0xf4, 0x70, 0x01,
    0x01, 0x60, 0xbf, 0xf3, 0x4f, 0x8f, 0xbf, 0xf3, 0x6f, 0x8f, 0x16, 0xa2, 0x0a, 0x24, 0x84, 0xb0,
    0x00, 0xe0, 0x00, 0xbf, 0x92, 0xed, 0x00, 0x0a, 0xd2, 0xed, 0x01, 0x0a, 0x00, 0xee, 0x20, 0x1a,
    0x00, 0xee, 0x20, 0x3a, 0x00, 0xee, 0x80, 0x3a, 0x60, 0xee, 0x20, 0x1a, 0x32, 0xee, 0x21, 0x2a,
    0xc0, 0xee, 0x20, 0x2a, 0xcd, 0xed, 0x00, 0x2a, 0x93, 0x68, 0x1d, 0x68, 0xd6, 0x68, 0x17, 0x1d,
    0x3f, 0x68, 0x01, 0x97, 0x30, 0xb4, 0x30, 0xbc, 0x00, 0xf0, 0x0a, 0xf8, 0x05, 0x2c, 0x08, 0xbf,
    0xa0, 0x46, 0x64, 0x1e, 0xde, 0xd1, 0x18, 0x20, 0x07, 0x49, 0xab, 0xbe, 0xfb, 0xe7, 0x00, 0xbf,
    0x70, 0x47, 0x00, 0xbf, 0x00, 0x00, 0xc0, 0x3f, 0x00, 0x00, 0x20, 0x40, 0x74, 0x00, 0x00, 0x00,
    0x07, 0x00, 0x00, 0x00, 0x88, 0xed, 0x00, 0xe0, 0x26, 0x00, 0x02, 0x00,
];
const LOOP_START: u32 = 0x24;
const LOOP_EXIT: u32 = 0x66;

#[test]
fn the_hand_counted_loop_costs_what_the_tables_say() {
    cgpi_tests::qemu_available().unwrap_or_else(|e| panic!("{e}"));
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-cycles-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let image = dir.join("loop.bin");
    std::fs::write(&image, LOOP).unwrap();
    let board = cgpi_tests::Board::mps2_an386(image);
    let mut child = cycles::spawn_traced(&board).unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut trace = Trace::new(BufReader::new(stdout));
    let mix = cycles::region(&mut trace, LOOP_START, LOOP_EXIT);
    let status = child.wait().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        status.success(),
        "the loop image did not exit cleanly: {status}"
    );
    println!("{mix:#?}");
    assert!(
        mix.unknown.is_empty(),
        "unknown mnemonics: {:?}",
        mix.unknown
    );
    assert_eq!(mix.instructions, 240);
    assert_eq!(mix.cycles[0], 579, "Cortex-M4 cycles");
    assert_eq!(mix.cycles[1], 499, "Cortex-M7 cycles");
    // Per class, Cortex-M4: 30 vmla at 3, 20 vldr at 2 + 1, 10 vdiv at 15.
    assert_eq!(mix.by_class[&Class::VMac], [30, 90, 50]);
    assert_eq!(mix.by_class[&Class::VLoad], [20, 30, 20]);
    assert_eq!(mix.by_class[&Class::VDiv], [10, 150, 180]);
    assert_eq!(
        mix.by_class[&Class::Branch],
        [30, 9 * 2 + 1 + 10 * 2 + 10 * 3, 60 - 1]
    );
}

#[test]
fn qemu_lines_parse() {
    let i = Insn::parse("0x00000024:  ed92 0a00  vldr     s0, [r2]").unwrap();
    assert_eq!((i.addr, i.size, i.class), (0x24, 4, Class::VLoad));
    assert_eq!((i.dests, i.addr_regs), (1 << 16, 1 << 2));
    let i = Insn::parse("0x00000060:  46a0       moveq    r8, r4").unwrap();
    assert_eq!((i.size, i.class, i.conditional), (2, Class::Alu, true));
    assert_eq!((i.dests, i.srcs), (1 << 8, 1 << 4));
    let i = Insn::parse("0x00000064:  d1de       bne      #0x24").unwrap();
    assert_eq!(
        (i.class, i.conditional, i.indirect),
        (Class::Branch, true, false)
    );
    let i = Insn::parse("0x00000100:  e8bd 83f0  pop.w    {r4, r5, r6, r7, r8, r9, pc}").unwrap();
    assert_eq!(
        (i.class, i.words, i.indirect),
        (Class::LoadMultiple, 7, true)
    );
    let i = Insn::parse("0x00000104:  ed2d 8b10  vpush    {d8, d9, d10, d11, d12, d13, d14, d15}")
        .unwrap();
    assert_eq!((i.class, i.words), (Class::VStoreMultiple, 16));
    let i = Insn::parse("0x00000108:  ee00 1a20  vmla.f32 s2, s0, s1").unwrap();
    assert_eq!(
        (i.class, i.addend, i.srcs),
        (Class::VMac, 1 << 18, 0b11 << 16)
    );
}

/// `docs/CYCLES.md` is what the model implements: every row of its
/// Cortex-M4 table whose cycles are a plain number is checked here, for
/// every mnemonic the row names, on the instruction alone (no neighbours).
#[test]
fn the_documented_cortex_m4_table_is_the_model() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/CYCLES.md");
    let doc = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let table = doc
        .split("## Cortex-M4")
        .nth(1)
        .and_then(|t| t.split("## ").next())
        .expect("a Cortex-M4 section");
    let mut checked = 0;
    for row in table.lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let (names, cycles) = (cells[1], cells[2]);
        // Only plain numbers; "2; 1 when pipelined", "1 + N" are covered
        // by the hand-counted loop.
        let Ok(want) = cycles.parse::<u64>() else {
            continue;
        };
        for name in names.split('`').skip(1).step_by(2) {
            let m = name.split_whitespace().next().unwrap();
            if m.contains("...") || m.contains('/') {
                continue;
            }
            let memory = m.starts_with("ldr")
                || m.starts_with("str")
                || m.starts_with("vldr")
                || m.starts_with("vstr");
            let ops = match (m.starts_with('v'), memory) {
                (true, true) if names.contains("(double)") => "d0, [r1]",
                (true, true) => "s0, [r1]",
                (false, true) => "r0, [r1]",
                (true, false) => "s0, s1, s2",
                (false, false) => "r0, r1, r2",
            };
            let i = Insn::new(0x100, 4, m, ops);
            let got = cycles::Model::CortexM4.cycles(None, &i, None);
            assert_eq!(
                got, want,
                "docs/CYCLES.md says `{m}` costs {want}, the model {got}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} mnemonics checked");
}
