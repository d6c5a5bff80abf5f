//! `cgpi-cycles`: estimated Cortex-M4 and Cortex-M7 cycles of the
//! on-device benchmark's steps (`docs/CYCLES.md`).
//!
//! ```text
//! cargo run --release -p cgpi-tests --bin cgpi-cycles -- [--board mps2-an386|mps2-an500] [--image ELF] [--by-address FILE]
//! ```
//!
//! Runs the benchmark image (`cgpi-fw-bench`, from `bash .ci/fw-build.sh
//! images`) under `qemu-system-arm -icount shift=0 -d in_asm,exec,nochain`
//! and reads QEMU's log as it is written (a pipe: gigabytes, never stored).
//! The steps are delimited where the benchmark delimits them: its
//! `board::ticks()` reads of the SysTick counter, a device register, in
//! `phase_profiles` (four per step: before and after `decide`, before and
//! after `observe`). Which steps are full (a proposal verified against a
//! full memory) comes from running the same stream on the host, which ends
//! in the same digest. Every executed instruction is charged its cycles by
//! the tables of `cgpi_tests::cycles`; the report gives, per profile, the
//! mean step and the full step in instructions, estimated cycles and
//! milliseconds, the benchmark's own `-icount` figures beside them (the
//! two instruction counts must agree to within the benchmark's 40-instruction
//! tick), and where the full step's cycles go, by instruction class and by
//! function (the image's symbols, `nm`). `--by-address FILE` also writes,
//! for the reference profile's full steps, one line per executed address:
//! `address function instructions M4-cycles M7-cycles` (totals over the
//! full steps), for reading a hot function against its disassembly.

use std::collections::HashSet;
use std::io::{BufReader, Read};
use std::path::PathBuf;
use std::process::Command;

use cgpi_core::{Adapter, Candidate};
use cgpi_tests::cycles::{spawn_traced, Class, Costing, Event, Mix, Trace};
use cgpi_tests::stream::{lively_config, Stream};
use cgpi_tests::Board;

/// The benchmark's stream (`cgpi-fw/src/bin/bench.rs`).
const STREAM_STEPS: usize = 400;
const STREAM_SEED: u64 = 0xC6_0001;
/// Clocks the milliseconds are given at: the Nucleo-F446RE's Cortex-M4
/// (180 MHz) and an STM32H743's Cortex-M7 (480 MHz; STM32F7 parts run at 216 MHz).
const M4_HZ: f64 = 180e6;
const M7_HZ: f64 = 480e6;
const M7_HZ_F7: f64 = 216e6;

/// Whether each of the stream's steps is full (`report.delta.is_some()`
/// with the memory full before `observe`), as the benchmark decides it, and
/// the candidates its verification evaluates (the memory's, before
/// `observe`; 0 for a step that is not full).
fn full_steps<const N: usize, const F: usize, const H: usize, const M: usize>() -> Vec<(bool, usize)>
{
    let mut adapter = Adapter::<N, F, H, M>::new(lively_config()).expect("lively config");
    let mut stream = Stream::new(STREAM_SEED);
    let mut buf = [Candidate::movement(0.0, [0.0; F], [0.0; 4]); N];
    let mut full = Vec::with_capacity(STREAM_STEPS);
    for i in 0..STREAM_STEPS {
        if i % 12 == 0 {
            adapter.begin_episode();
        }
        let n = stream.step(&mut buf);
        let scores = adapter.decide(&buf[..n]).expect("decide");
        let outcome = stream.outcome(&buf[..n], &scores.probs);
        let was_full = adapter.memory().len() == M;
        let evaluated: usize = adapter.memory().iter().map(|e| e.candidates.len()).sum();
        let report = adapter.observe(&outcome).expect("observe");
        let is_full = report.delta.is_some() && was_full;
        full.push((is_full, if is_full { evaluated } else { 0 }));
    }
    full
}

/// Address ranges of the benchmark's profile code (`phase_profiles` and
/// `profile`), among the image's [`functions`].
fn profile_ranges(
    fns: &[(u32, u32, String)],
    elf: &std::path::Path,
) -> Result<Vec<(u32, u32)>, String> {
    let ranges: Vec<(u32, u32)> = fns
        .iter()
        .filter(|(_, _, name)| name.contains("phase_profiles") || name.contains("bench::profile"))
        .map(|&(lo, hi, _)| (lo, hi))
        .collect();
    if ranges.is_empty() {
        return Err(format!("no phase_profiles symbol in {}", elf.display()));
    }
    Ok(ranges)
}

/// The image's functions, `(start, end, name)` sorted by start, from
/// `nm -S -C --defined-only` (text symbols with a size; Thumb addresses
/// with their low bit cleared).
fn functions(elf: &std::path::Path) -> Result<Vec<(u32, u32, String)>, String> {
    let out = Command::new("nm")
        .args(["-S", "-C", "--defined-only"])
        .arg(elf)
        .output()
        .map_err(|e| format!("nm (binutils) is needed: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut fns = Vec::new();
    for l in text.lines() {
        let mut w = l.splitn(4, ' ');
        let (Some(a), Some(s), Some(kind), Some(name)) = (w.next(), w.next(), w.next(), w.next())
        else {
            continue;
        };
        if !matches!(kind, "t" | "T" | "W" | "w") {
            continue;
        }
        let (Ok(a), Ok(s)) = (u32::from_str_radix(a, 16), u32::from_str_radix(s, 16)) else {
            continue;
        };
        // A size-0 symbol (a label, an exception vector's alias) holds no
        // instruction; inside a function it would hide the rest of it.
        if s == 0 {
            continue;
        }
        let a = a & !1;
        fns.push((a, a + s, name.to_string()));
    }
    fns.sort();
    Ok(fns)
}

/// The index in `fns` of the function holding `addr`, if any.
fn function_of(fns: &[(u32, u32, String)], addr: u32) -> Option<usize> {
    let i = fns.partition_point(|f| f.0 <= addr).checked_sub(1)?;
    (addr < fns.get(i)?.1).then_some(i)
}

/// The number after `key` in the first line of `log` that starts with `prefix`.
fn figure(log: &str, prefix: &str, key: &str) -> Option<u64> {
    let line = log
        .lines()
        .find(|l| l.starts_with(prefix) && l.contains(key))?;
    let rest = &line[line.find(key)? + key.len()..];
    rest.trim_start()
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

struct Profile {
    name: &'static str,
    steps: Vec<Mix>,
    /// Per step: full, and the candidates its verification evaluates.
    full: Vec<(bool, usize)>,
    /// The verification memory's capacity `M`.
    memory: usize,
    /// `(function, [instructions, M4 cycles, M7 cycles])` over the full steps.
    by_function: Vec<(String, [u64; 3])>,
}

fn ms(cycles: f64, hz: f64) -> f64 {
    cycles / hz * 1e3
}

fn report(p: &Profile, log: &str) {
    let mut all = Mix::default();
    let mut full = Mix::default();
    let mut nfull = 0u64;
    let mut max = [0u64; 3];
    let mut evaluated = 0usize;
    for (m, &(f, e)) in p.steps.iter().zip(&p.full) {
        all.merge(m);
        evaluated += e;
        if f {
            full.merge(m);
            nfull += 1;
            max[0] = max[0].max(m.instructions);
            max[1] = max[1].max(m.cycles[0]);
            max[2] = max[2].max(m.cycles[1]);
        }
    }
    let prefix = format!("bench {} N=", p.name);
    let bench_mean = figure(log, &prefix, "mean instructions/step");
    let bench_full = figure(
        log,
        &prefix,
        "full step (proposal + verification over |V| = M) mean",
    );
    // `... mean X max Y over Z steps`: the last " over ".
    let bench_nfull = log
        .lines()
        .find(|l| l.starts_with(&prefix))
        .and_then(|l| l.rsplit(" over ").next())
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse::<u64>().ok());
    let steps = p.steps.len() as f64;
    let row = |label: &str, mix: &Mix, k: f64, bench: Option<u64>| {
        let (i, c4, c7) = (
            mix.instructions as f64 / k,
            mix.cycles[0] as f64 / k,
            mix.cycles[1] as f64 / k,
        );
        println!(
            "  {label:<22} {i:>10.0} {:>10} {c4:>12.0} {:>8.3} {c7:>12.0} {:>8.3} {:>8.3} {:>6.2}",
            bench.map(|b| b.to_string()).unwrap_or_else(|| "-".into()),
            ms(c4, M4_HZ),
            ms(c7, M7_HZ),
            ms(c7, M7_HZ_F7),
            c4 / i,
        );
    };
    println!(
        "{} profile: {} steps, {nfull} full (the benchmark counted {})",
        p.name,
        p.steps.len(),
        bench_nfull
            .map(|n| n.to_string())
            .unwrap_or_else(|| "?".into())
    );
    println!(
        "  {:<22} {:>10} {:>10} {:>12} {:>8} {:>12} {:>8} {:>8} {:>6}",
        "", "instr", "bench", "M4 cycles", "ms@180", "M7 cycles", "ms@480", "ms@216", "M4 CPI"
    );
    row("mean step", &all, steps, bench_mean);
    row("full step (mean)", &full, nfull.max(1) as f64, bench_full);
    println!(
        "  {:<22} {:>10} {:>10} {:>12} {:>8.3} {:>12} {:>8.3}",
        "full step (max)",
        max[0],
        "-",
        max[1],
        ms(max[1] as f64, M4_HZ),
        max[2],
        ms(max[2] as f64, M7_HZ)
    );
    println!(
        "  the full step's verification evaluates {:.1} candidates (mean; the memory's {} entries)",
        evaluated as f64 / nfull.max(1) as f64,
        p.memory
    );
    println!("  where the full step's M4 cycles go (mean per full step):");
    let mut classes: Vec<(&Class, &[u64; 3])> = full.by_class.iter().collect();
    classes.sort_by_key(|(_, v)| std::cmp::Reverse(v[1]));
    let k = nfull.max(1) as f64;
    for (c, v) in classes {
        println!(
            "    {:<22} {:>10.0} instr ({:>5.1} %) {:>12.0} M4 cycles ({:>5.1} %) {:>12.0} M7",
            c.name(),
            v[0] as f64 / k,
            100.0 * v[0] as f64 / full.instructions.max(1) as f64,
            v[1] as f64 / k,
            100.0 * v[1] as f64 / full.cycles[0].max(1) as f64,
            v[2] as f64 / k,
        );
    }
    println!(
        "  by function (symbol; what it inlines is its own), mean per full step, the 14 costliest:"
    );
    let mut fns: Vec<&(String, [u64; 3])> = p.by_function.iter().collect();
    fns.sort_by_key(|(_, v)| std::cmp::Reverse(v[1]));
    for (name, v) in fns.iter().take(14) {
        let mut name = name.clone();
        if name.len() > 72 {
            name.truncate(69);
            name.push_str("...");
        }
        println!(
            "    {:<72} {:>10.0} instr {:>10.0} M4 cycles ({:>5.1} %)",
            name,
            v[0] as f64 / k,
            v[1] as f64 / k,
            100.0 * v[1] as f64 / full.cycles[0].max(1) as f64,
        );
    }
    if !all.unknown.is_empty() {
        println!(
            "  mnemonics the tables do not know (1 cycle each): {:?}",
            all.unknown
        );
    }
}

fn run() -> Result<(), String> {
    let mut board_name = "mps2-an386".to_string();
    let mut image: Option<PathBuf> = None;
    let mut by_address: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--board" => board_name = args.next().ok_or("--board needs a name")?,
            "--image" => image = Some(args.next().ok_or("--image needs a path")?.into()),
            "--by-address" => {
                by_address = Some(args.next().ok_or("--by-address needs a path")?.into())
            }
            "-h" | "--help" => {
                println!("usage: cgpi-cycles [--board mps2-an386|mps2-an500] [--image BENCH_ELF] [--by-address FILE]");
                return Ok(());
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    let elf = match image {
        Some(p) => p,
        None => match board_name.as_str() {
            "mps2-an386" => cgpi_tests::find_firmware("cgpi-fw-bench")?,
            other => cgpi_tests::find_image(&format!("cgpi-fw-bench-{other}"))?,
        },
    };
    let board = Board::with_image(&board_name, elf.clone())?;
    let fns = functions(&elf)?;
    let ranges = profile_ranges(&fns, &elf)?;
    let in_profile = |a: u32| ranges.iter().any(|&(lo, hi)| a >= lo && a < hi);
    eprintln!(
        "cgpi-cycles: {} on {} (QEMU -icount shift=0 -d in_asm,exec,nochain)",
        elf.display(),
        board.machine
    );

    let mut child = spawn_traced(&board)?;
    let mut stderr = child.stderr.take().ok_or("no stderr")?;
    let log_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let stdout = child.stdout.take().ok_or("no stdout")?;
    let mut trace = Trace::new(BufReader::with_capacity(1 << 20, stdout));

    const OUTSIDE: usize = usize::MAX;
    let mut steps: Vec<Mix> = vec![Mix::default(); 2 * STREAM_STEPS];
    let mut markers: HashSet<u32> = HashSet::new();
    let mut reads = 0usize;
    let mut slot = OUTSIDE;
    let mut costing = Costing::default();
    let mut total = 0u64;
    // Which steps are full, known before the run, so that the full steps'
    // instructions can be attributed to functions as they are charged.
    let full = [full_steps::<8, 8, 8, 32>(), full_steps::<16, 16, 16, 64>()];
    let mut by_fn: [std::collections::BTreeMap<Option<usize>, [u64; 3]>; 2] = Default::default();
    // The reference profile's full steps by address (`--by-address`).
    let mut by_addr: std::collections::BTreeMap<u32, [u64; 3]> = Default::default();
    let keep_addresses = by_address.is_some();
    let charge = |done: Option<(usize, std::rc::Rc<cgpi_tests::cycles::Insn>, u64, u64)>,
                  steps: &mut Vec<Mix>,
                  by_fn: &mut [std::collections::BTreeMap<Option<usize>, [u64; 3]>; 2],
                  by_addr: &mut std::collections::BTreeMap<u32, [u64; 3]>| {
        if let Some((s, insn, a, b)) = done {
            if let Some(m) = steps.get_mut(s) {
                m.add(&insn, a, b);
                let (p, i) = (s / STREAM_STEPS, s % STREAM_STEPS);
                if full.get(p).and_then(|f| f.get(i)).is_some_and(|f| f.0) {
                    if let Some(t) = by_fn.get_mut(p) {
                        let e = t.entry(function_of(&fns, insn.addr)).or_default();
                        e[0] += 1;
                        e[1] += a;
                        e[2] += b;
                        if keep_addresses && p == 1 {
                            let e = by_addr.entry(insn.addr).or_default();
                            e[0] += 1;
                            e[1] += a;
                            e[2] += b;
                        }
                    }
                }
            }
        }
    };
    while let Some(ev) = trace.next_event() {
        match ev {
            Event::DeviceAccess(a) => {
                if in_profile(a) {
                    markers.insert(a);
                }
            }
            Event::Executed { insn } => {
                total += 1;
                let mut this = slot;
                if markers.contains(&insn.addr) {
                    // A SysTick read: t0 (opens decide), t1 (closes it),
                    // t2 (opens observe), t3 (closes it).
                    let step = reads / 4;
                    match reads % 4 {
                        0 | 2 => {
                            this = OUTSIDE;
                            slot = step;
                        }
                        _ => {
                            this = slot;
                            slot = OUTSIDE;
                        }
                    }
                    reads += 1;
                }
                charge(
                    costing.push(insn, this),
                    &mut steps,
                    &mut by_fn,
                    &mut by_addr,
                );
            }
        }
    }
    charge(costing.finish(), &mut steps, &mut by_fn, &mut by_addr);
    let status = child.wait().map_err(|e| e.to_string())?;
    let log = log_thread.join().unwrap_or_default();
    eprintln!(
        "cgpi-cycles: {total} instructions executed in all, {reads} SysTick reads in the profile phase, {} unknown blocks, {} blocks left before they ran, {} unparsed lines",
        trace.unknown_blocks, trace.aborted, trace.unparsed
    );
    if trace.unparsed > 0 {
        eprintln!(
            "cgpi-cycles: unparsed lines such as {:?}",
            trace.unparsed_sample
        );
    }
    if !status.success() || !log.contains("bench done") {
        return Err(format!("the benchmark did not finish ({status}):\n{log}"));
    }
    if reads != 4 * 2 * STREAM_STEPS {
        return Err(format!(
            "expected {} SysTick reads in the profile phase, saw {reads}",
            8 * STREAM_STEPS
        ));
    }
    let mut reference = steps.split_off(STREAM_STEPS);
    reference.truncate(STREAM_STEPS);
    let named =
        |t: &std::collections::BTreeMap<Option<usize>, [u64; 3]>| -> Vec<(String, [u64; 3])> {
            t.iter()
                .map(|(f, v)| {
                    let name = f
                        .and_then(|i| fns.get(i))
                        .map(|f| f.2.clone())
                        .unwrap_or_else(|| "(no symbol)".into());
                    (name, *v)
                })
                .collect()
        };
    let [full_fw, full_ref] = full;
    let profiles = [
        Profile {
            name: "firmware",
            steps,
            full: full_fw,
            memory: 32,
            by_function: named(&by_fn[0]),
        },
        Profile {
            name: "reference",
            steps: reference,
            full: full_ref,
            memory: 64,
            by_function: named(&by_fn[1]),
        },
    ];
    println!(
        "cgpi-cycles: {} on {}; cycles from the tables of docs/CYCLES.md; ms at 180 MHz (M4, Nucleo-F446RE), 480 MHz (M7, STM32H743) and 216 MHz (M7, STM32F7)",
        elf.file_name().unwrap_or_default().to_string_lossy(),
        board.name
    );
    for p in &profiles {
        report(p, &log);
    }
    if let Some(path) = by_address {
        let mut out = String::from(
            "# address function instructions M4-cycles M7-cycles (reference profile, full steps)\n",
        );
        for (addr, v) in &by_addr {
            let name = function_of(&fns, *addr)
                .and_then(|i| fns.get(i))
                .map_or("(no symbol)", |f| f.2.as_str());
            out.push_str(&format!("{addr:08x} {name:?} {} {} {}\n", v[0], v[1], v[2]));
        }
        std::fs::write(&path, out).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!(
            "cgpi-cycles: wrote {} addresses to {}",
            by_addr.len(),
            path.display()
        );
    }
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("cgpi-cycles: {e}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::function_of;

    #[test]
    fn an_address_belongs_to_the_function_whose_range_holds_it() {
        // Two functions with a gap between them (alignment padding), as
        // `functions` keeps them (size-0 symbols dropped).
        let fns = vec![
            (0x100, 0x120, "a".to_string()),
            (0x130, 0x150, "b".to_string()),
        ];
        assert_eq!(function_of(&fns, 0xfe), None); // before the first
        assert_eq!(function_of(&fns, 0x100), Some(0)); // first byte
        assert_eq!(function_of(&fns, 0x11e), Some(0)); // last instruction
        assert_eq!(function_of(&fns, 0x120), None); // end is exclusive: the gap
        assert_eq!(function_of(&fns, 0x12e), None); // in the gap
        assert_eq!(function_of(&fns, 0x130), Some(1));
        assert_eq!(function_of(&fns, 0x14e), Some(1));
        assert_eq!(function_of(&fns, 0x150), None); // after the last
    }
}
