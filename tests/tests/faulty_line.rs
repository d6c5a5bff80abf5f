//! A link that holds on a faulty line (issue 16): the `cgpi` binary's bridge
//! on a real pty, a relay (`cgpi_tests::relay`) between it and the firmware
//! under QEMU that flips, drops, inserts and duplicates bytes in both
//! directions (delimiters included) at 1e-3 and 3e-3 per byte, three warm
//! resets of the device at seeded points, and the bridge killed with a
//! decision pending and started again with `--resume`. Default link
//! options throughout. Every answer the client gets, and the final digest,
//! must equal those of an uninterrupted session without faults.
//!
//! Also: `cgpi replay --device` over the same line replays the golden log
//! bit for bit, and a device that is really gone (QEMU killed) ends the
//! bridge with a fatal `link` answer within the link's deadline, never a
//! hang.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use cgpi_host::bridge::{self, Session};
use cgpi_host::link::{LinkOptions, LinkStats};
use cgpi_tests::bridge_process::BridgeProcess;
use cgpi_tests::client::Client;
use cgpi_tests::faults::Rng;
use cgpi_tests::relay::Relay;
use cgpi_tests::stream::lively_config;
use cgpi_tests::Qemu;
use serde_json::{json, Value};

const STEPS: usize = 1400;
/// The bridge dies with the decision of this step pending (not an episode's
/// first step: the client's pending request is then a `decide`).
const KILL_AT: usize = 710;
/// Far beyond what a request needs (the link's deadline is 10 s per
/// request; a reboot's recovery makes a few hundred): only a hang gets here.
const ANSWER: Duration = Duration::from_secs(300);

/// The uninterrupted, fault-free session on the in-process device.
fn reference() -> &'static (Vec<String>, String) {
    static REFERENCE: std::sync::OnceLock<(Vec<String>, String)> = std::sync::OnceLock::new();
    REFERENCE.get_or_init(|| {
        let link = bridge::virtual_link(Some(lively_config())).unwrap();
        let mut s = Session::<_, Vec<u8>, 8, 8>::new(link, None, "reference").unwrap();
        let mut client = Client::new();
        let mut answers = Vec::new();
        while client.step < STEPS {
            let line = s.handle_line(&client.request());
            assert!(line.fatal.is_none(), "{}", line.line);
            client.answer(&line.line);
            answers.push(line.line);
        }
        let digest = s.handle_line(r#"{"op":"digest"}"#).line;
        (answers, digest)
    })
}

fn tmp(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-faulty-line-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `lively_config()` as a configuration file.
fn write_config_file(path: &Path) {
    std::fs::write(
        path,
        "delta_a = 0.05\ndelta_kl = 0.08\nwarmup = 3\n[optimizer]\nkind = \"adam\"\nlr = 0.05\nbeta1 = 0.9\nbeta2 = 0.999\neps = 1e-8\n",
    )
    .unwrap();
}

fn link_stats(stats_line: &str) -> LinkStats {
    let v: Value = serde_json::from_str(stats_line).unwrap();
    serde_json::from_value(v["link"].clone()).unwrap_or_else(|e| panic!("{stats_line}: {e}"))
}

/// What a bridge's stderr says once it serves (after the lines of its
/// start-up, where `--resume` reports its own restore).
fn serving(stderr: &str) -> &str {
    stderr.find("serving").map_or("", |i| &stderr[i..])
}

/// The whole session over the relay at `p_byte`; checks every answer.
fn session_over_a_faulty_pty(p_byte: f64, seed: u64) {
    let start = Instant::now();
    let reference = reference();
    let board = cgpi_tests::mps2_an386();
    let mut qemu = Qemu::boot(&board, true).unwrap_or_else(|e| panic!("{e}"));
    let relay = Relay::start(&qemu.pty, seed, p_byte).unwrap();
    let log = tmp(&format!("bridge-{p_byte}.log"));
    let cfg = tmp(&format!("lively-{p_byte}.toml"));
    write_config_file(&cfg);
    let (log_s, cfg_s) = (log.to_str().unwrap(), cfg.to_str().unwrap());

    // Three warm resets at seeded requests (about 2.04 requests a step),
    // each a few milliseconds after the request was written: the device
    // may be reading it, computing, or answering.
    let mut rng = Rng(seed);
    let mut resets: Vec<usize> = (0..3)
        .map(|i| 100 + i * 900 + rng.below(600) as usize)
        .collect();
    resets.sort_unstable();

    let mut bridge = BridgeProcess::spawn(&[
        "bridge", "--device", &relay.pty, "--log", log_s, "--config", cfg_s,
    ]);
    let mut client = Client::new();
    let mut answers = Vec::new();
    let mut sent = 0usize;
    let mut stats_lines = Vec::new();
    let mut resumed = false;
    let mut stderr_before = String::new();
    while client.step < STEPS {
        if client.step == KILL_AT && !resumed && !client.observe_next {
            // The decide of step KILL_AT is answered, then the bridge dies
            // before its observe; started again with --resume, it gets the
            // same decide again (BRIDGE.md).
            let before = client.clone();
            let line = bridge.call_within(&client.request(), ANSWER);
            client.answer(&line);
            stats_lines.push(bridge.call_within(r#"{"op":"stats"}"#, ANSWER));
            stderr_before = serving(&bridge.stderr()).to_string();
            bridge.kill();
            client = before;
            resumed = true;
            bridge = BridgeProcess::spawn(&["bridge", "--device", &relay.pty, "--resume", log_s]);
            continue;
        }
        let request = client.request();
        let line = if resets.first() == Some(&sent) {
            resets.remove(0);
            bridge.send(&request);
            std::thread::sleep(Duration::from_millis(rng.below(4)));
            qemu.system_reset().unwrap();
            bridge.recv(ANSWER, &request)
        } else {
            bridge.call_within(&request, ANSWER)
        };
        sent += 1;
        client.answer(&line);
        answers.push(line);
    }
    let digest = bridge.call_within(r#"{"op":"digest"}"#, ANSWER);
    stats_lines.push(bridge.call_within(r#"{"op":"stats"}"#, ANSWER));
    let (status, stderr) = bridge.finish();
    assert!(status.success(), "{status:?}\n{stderr}");
    assert!(resets.is_empty(), "resets not applied: {resets:?}");
    let stderr = stderr_before + serving(&stderr);

    let what = format!("p = {p_byte}");
    assert_eq!(answers.len(), reference.0.len(), "{what}: answer count");
    for (i, (a, b)) in answers.iter().zip(&reference.0).enumerate() {
        assert_eq!(a, b, "{what}: answer {i} differs");
    }
    assert_eq!(&digest, &reference.1, "{what}: final digest");
    // Each warm reset was noticed and recovered from (one stderr line each).
    let reboots = stderr.matches("the device rebooted").count();
    assert_eq!(reboots, 3, "{what}: reboots noticed\n{stderr}");

    let (bytes, faults) = (relay.bytes(), relay.faults());
    let link: Vec<LinkStats> = stats_lines.iter().map(|l| link_stats(l)).collect();
    let damaged: u64 = link.iter().map(|l| l.damaged + l.unverified).sum();
    // The line really was faulty, at about the rate asked for, and the link
    // saw it.
    let rate = (faults.0 + faults.1) as f64 / (bytes.0 + bytes.1) as f64;
    assert!(
        (rate - p_byte).abs() < 0.2 * p_byte,
        "{what}: fault rate {rate}"
    );
    assert!(damaged > 0, "{what}: {link:?}");
    eprintln!(
        "{what}: {} answers and the digest equal; bytes {bytes:?}, damaged {faults:?}; {reboots} reboot(s) recovered; link before and after the restart: {link:?}; {:.1} s",
        answers.len(),
        start.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_file(&log);
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn a_bridge_session_holds_at_1e_3_faults_per_byte() {
    session_over_a_faulty_pty(1e-3, 0x16_0001);
}

#[test]
fn a_bridge_session_holds_at_3e_3_faults_per_byte() {
    session_over_a_faulty_pty(3e-3, 0x16_0003);
}

/// `cgpi replay --device` shares the link: the golden log, replayed on the
/// firmware over the faulty pty, is identical.
#[test]
fn replay_on_the_device_over_a_faulty_pty_is_identical() {
    let qemu = cgpi_tests::boot(&cgpi_tests::mps2_an386());
    let relay = Relay::start(&qemu.pty, 0x16_00FF, 3e-3).unwrap();
    let golden = cgpi_tests::root().join("tests/golden/steps.cgpilog");
    let out = Command::new(cgpi_tests::cgpi_bin())
        .arg("replay")
        .arg(&golden)
        .args(["--device", &relay.pty, "--check"])
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    assert!(
        String::from_utf8_lossy(&out.stdout).starts_with("identical: 48 steps"),
        "{text}"
    );
    assert!(relay.faults().0 + relay.faults().1 > 0, "no fault happened");
}

/// Drives `bridge` for `steps` steps.
fn drive(bridge: &mut BridgeProcess, client: &mut Client, steps: usize) {
    while client.step < steps {
        let line = bridge.call_within(&client.request(), ANSWER);
        client.answer(&line);
    }
}

/// A fatal `link` answer within the deadline (plus a margin for the
/// requests the bridge makes around it), then exit status 2.
fn assert_fatal_within_the_deadline(mut bridge: BridgeProcess, client: &mut Client, what: &str) {
    let deadline = LinkOptions::DEFAULT_DEADLINE;
    let t = Instant::now();
    bridge.send(&client.request());
    let line = bridge.recv(deadline * 3, what);
    let took = t.elapsed();
    let v: Value = serde_json::from_str(&line).unwrap();
    assert_eq!(
        (&v["ok"], &v["kind"], &v["fatal"]),
        (&json!(false), &json!("link"), &json!(true)),
        "{what}: {line}"
    );
    assert!(
        took <= deadline + Duration::from_secs(3),
        "{what}: the fatal answer took {took:?}: {line}"
    );
    let (status, stderr) = bridge.finish();
    assert_eq!(status.code(), Some(2), "{what}: {stderr}");
    eprintln!("{what}: {line} after {:.1} s", took.as_secs_f64());
}

#[test]
fn a_device_that_is_gone_ends_the_bridge_within_the_deadline() {
    let board = cgpi_tests::mps2_an386();
    // Behind a line that stays (the relay): the device stops answering.
    let qemu = cgpi_tests::boot(&board);
    let relay = Relay::start(&qemu.pty, 7, 0.0).unwrap();
    let mut bridge = BridgeProcess::spawn(&["bridge", "--device", &relay.pty]);
    let mut client = Client::new();
    drive(&mut bridge, &mut client, 5);
    drop(qemu);
    assert_fatal_within_the_deadline(bridge, &mut client, "silent line");
    drop(relay);

    // On the device's own pty, which vanishes with it.
    let qemu = cgpi_tests::boot(&board);
    let mut bridge = BridgeProcess::spawn(&["bridge", "--device", &qemu.pty]);
    let mut client = Client::new();
    drive(&mut bridge, &mut client, 5);
    drop(qemu);
    assert_fatal_within_the_deadline(bridge, &mut client, "vanished pty");
}
