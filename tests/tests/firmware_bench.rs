//! The on-device benchmark under QEMU (`-icount shift=0`): the Cortex-M4F
//! must end the synthetic stream in exactly the state the host reaches, for
//! the firmware and the reference profiles, having exercised every
//! rollback reason.

use std::time::Duration;

use cgpi_core::{Adapter, Candidate};
use cgpi_tests::stream::{lively_config, Stream};

/// Budgets (issue 8), in deterministic units: instructions under QEMU
/// `-icount shift=0` and bytes from `size` plus the painted stack. A change
/// that exceeds one fails here; host times stay in criterion benchmarks.
/// Where the target is not met yet, the budget is today's figure (the
/// target in the comment), so a regression still fails.
mod budget {
    /// Firmware profile, full step (proposal + verification over |V| = M). Target 150 000.
    pub const FIRMWARE_FULL_STEP: u64 = 150_000;
    /// Firmware profile, mean step over the 400-step stream. Target 40 000.
    pub const FIRMWARE_MEAN_STEP: u64 = 40_000; // measured 39 209
    /// Reference dims, full step. Target 1 000 000.
    pub const REFERENCE_FULL_STEP: u64 = 1_750_000; // measured 1 748 552
    /// Firmware RAM: static (.data + .bss of cgpi-fw) + stack high-water
    /// (boot and serving: steps, GetState, PutState). Target 32 768.
    pub const FIRMWARE_RAM: u64 = 33_100; // measured 23 252 + 9 812
}

/// Same constants as `cgpi-fw/src/bin/bench.rs`.
const STREAM_STEPS: u32 = 400;
const STREAM_SEED: u64 = 0xC6_0001;

fn host_run<const N: usize, const F: usize, const H: usize, const M: usize>() -> (u64, [u32; 4]) {
    let mut adapter = Adapter::<N, F, H, M>::new(lively_config()).unwrap();
    let mut stream = Stream::new(STREAM_SEED);
    let mut buf = [Candidate::movement(0.0, [0.0; F], [0.0; 4]); N];
    for i in 0..STREAM_STEPS {
        if i % 12 == 0 {
            adapter.begin_episode();
        }
        let n = stream.step(&mut buf);
        let scores = adapter.decide(&buf[..n]).unwrap();
        let outcome = stream.outcome(&buf[..n], &scores.probs);
        adapter.observe(&outcome).unwrap();
    }
    (adapter.digest(), adapter.counters().rolled_back)
}

fn device_digest(log: &str, profile: &str) -> u64 {
    let line = log
        .lines()
        .find(|l| l.starts_with(&format!("bench {profile} counters:")))
        .unwrap_or_else(|| panic!("no counters line for {profile} in:\n{log}"));
    let hex = line.rsplit("digest ").next().unwrap().trim();
    u64::from_str_radix(hex, 16).unwrap()
}

/// The number after `key` in the first line starting with `prefix`.
fn figure(log: &str, prefix: &str, key: &str) -> u64 {
    let line = log
        .lines()
        .find(|l| l.starts_with(prefix) && l.contains(key))
        .unwrap_or_else(|| panic!("no line {prefix:?} in:\n{log}"));
    let rest = &line[line
        .find(key)
        .unwrap_or_else(|| panic!("no {key:?} in {line}"))
        + key.len()..];
    rest.trim_start()
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|d| d.parse().ok())
        .unwrap_or_else(|| panic!("no number after {key:?} in {line}"))
}

/// `.data + .bss` of an ELF, from `size -A` (binutils, installed by `.ci/setup.sh`).
fn static_ram(elf: &std::path::Path) -> u64 {
    let out = std::process::Command::new("size")
        .arg("-A")
        .arg(elf)
        .output()
        .expect("`size` (binutils) is needed for the RAM budget: run .ci/setup.sh");
    assert!(out.status.success(), "size -A failed");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            match (w.next(), w.next()) {
                (Some(".data" | ".bss" | ".uninit"), Some(n)) => n.parse::<u64>().ok(),
                _ => None,
            }
        })
        .sum()
}

fn check_budgets(log: &str) {
    let fw_full = figure(
        log,
        "bench firmware N=",
        "full step (proposal + verification over |V| = M) mean",
    );
    let fw_mean = figure(log, "bench firmware N=", "mean instructions/step");
    let ref_full = figure(
        log,
        "bench reference N=",
        "full step (proposal + verification over |V| = M) mean",
    );
    // "stack high-water B bytes at boot, S bytes serving"
    let boot = figure(log, "bench serve firmware: ", "stack high-water");
    let serving = figure(log, "bench serve firmware: ", "bytes at boot,");
    let stack = boot.max(serving);
    let statics = static_ram(&cgpi_tests::firmware("cgpi-fw"));
    let ram = statics + stack;
    println!(
        "budgets: firmware full step {fw_full} (<= {}), mean step {fw_mean} (<= {}), reference full step {ref_full} (<= {}), firmware RAM {statics} + {stack} = {ram} (<= {})",
        budget::FIRMWARE_FULL_STEP, budget::FIRMWARE_MEAN_STEP, budget::REFERENCE_FULL_STEP, budget::FIRMWARE_RAM
    );
    assert!(
        fw_full <= budget::FIRMWARE_FULL_STEP,
        "firmware full step {fw_full} instructions"
    );
    assert!(
        fw_mean <= budget::FIRMWARE_MEAN_STEP,
        "firmware mean step {fw_mean} instructions"
    );
    assert!(
        ref_full <= budget::REFERENCE_FULL_STEP,
        "reference full step {ref_full} instructions"
    );
    assert!(
        ram <= budget::FIRMWARE_RAM,
        "firmware RAM {statics} static + {stack} stack = {ram} bytes"
    );
}

#[test]
fn device_and_host_end_in_the_same_state() {
    let elf = cgpi_tests::firmware("cgpi-fw-bench");
    let (code, log) = cgpi_tests::run_to_exit(&elf, Duration::from_secs(240));
    assert_eq!(code, 0, "bench exited with {code}:\n{log}");
    assert!(log.contains("bench done"), "{log}");
    check_budgets(&log);

    let (fw_digest, fw_rollbacks) = host_run::<8, 8, 8, 32>();
    assert_eq!(
        device_digest(&log, "firmware"),
        fw_digest,
        "firmware profile diverged:\n{log}"
    );
    let (ref_digest, ref_rollbacks) = host_run::<16, 16, 16, 64>();
    assert_eq!(
        device_digest(&log, "reference"),
        ref_digest,
        "reference profile diverged:\n{log}"
    );
    // The serving path (frames through the device service) ends in the same state.
    let serve = log
        .lines()
        .find(|l| l.starts_with("bench serve firmware: ") && l.contains("whole stream"))
        .unwrap();
    assert!(serve.ends_with(&format!("{fw_digest:016x}")), "{serve}");
    // Every rollback reason happened on both profiles.
    for (name, r) in [("firmware", fw_rollbacks), ("reference", ref_rollbacks)] {
        assert!(
            r.iter().all(|&c| c > 0),
            "{name}: rollbacks by reason {r:?}"
        );
    }
}
