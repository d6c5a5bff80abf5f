//! The on-device benchmark under QEMU (`-icount shift=0`): the Cortex-M4F
//! must end the synthetic stream in exactly the state the host reaches, for
//! the firmware and the reference profiles, having exercised every
//! rollback reason.

use std::time::Duration;

use cgpi_core::{Adapter, Candidate};
use cgpi_tests::stream::{lively_config, Stream};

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

#[test]
fn device_and_host_end_in_the_same_state() {
    let elf = cgpi_tests::firmware("cgpi-fw-bench");
    let (code, log) = cgpi_tests::run_to_exit(&elf, Duration::from_secs(240));
    assert_eq!(code, 0, "bench exited with {code}:\n{log}");
    assert!(log.contains("bench done"), "{log}");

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
