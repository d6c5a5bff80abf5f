//! Nothing lost when the device reboots or the bridge restarts (issue 9
//! item 2): a 2 000-step bridge session over a line that flips, drops and
//! inserts bytes, with the device warm-reset and power-cut at seeded random
//! points, and the bridge itself killed and resumed from its step log once.
//! Every answer the client gets, and the final digest, must equal those of
//! an uninterrupted session without faults: no step applied twice or
//! skipped, no answer different.
//!
//! In process (the firmware's device service, rebooted by replacing it) and
//! on the firmware under QEMU: the default image on `mps2-an386` and the
//! Nucleo-F446RE image on `netduinoplus2`, reset with `system_reset` on the
//! QEMU monitor and power-cut by killing QEMU and starting it again.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use cgpi_host::bridge::{self, Session};
use cgpi_host::engine::Recorder;
use cgpi_host::link::{Link, LinkOptions, Transport};
use cgpi_log::StepLog;
use cgpi_tests::board::Device;
use cgpi_tests::client::Client;
use cgpi_tests::faults::{Event, Faulty, Resettable, Rng, VirtualDevice};
use cgpi_tests::stream::lively_config;
use cgpi_tests::Board;

const STEPS: usize = 2000;
/// Checkpoint interval of the faulty sessions (the default is 100).
const K: u32 = 64;

/// Drives `session` until the client has made `until` steps; returns the answers.
fn drive<E: cgpi_host::engine::Engine<8, 8>, W: std::io::Write>(
    session: &mut Session<E, W, 8, 8>,
    client: &mut Client,
    until: usize,
) -> Vec<String> {
    let mut answers = Vec::new();
    while client.step < until {
        let line = session.handle_line(&client.request());
        assert!(line.fatal.is_none(), "fatal: {}", line.line);
        client.answer(&line.line);
        answers.push(line.line);
    }
    answers
}

/// The uninterrupted, fault-free session on the in-process device
/// (computed once for all tests).
fn reference() -> &'static (Vec<String>, String) {
    static REFERENCE: std::sync::OnceLock<(Vec<String>, String)> = std::sync::OnceLock::new();
    REFERENCE.get_or_init(compute_reference)
}

fn compute_reference() -> (Vec<String>, String) {
    let link = bridge::virtual_link(Some(lively_config())).unwrap();
    let mut s = Session::<_, Vec<u8>, 8, 8>::new(link, None, "reference").unwrap();
    let mut client = Client::new();
    let answers = drive(&mut s, &mut client, STEPS);
    let digest = s.handle_line(r#"{"op":"digest"}"#).line;
    (answers, digest)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-reset-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Seeded events over about `sends` request frames.
fn schedule(seed: u64, sends: u64, resets: usize, power_cuts: usize) -> Vec<(u64, Event)> {
    let mut rng = Rng(seed);
    let mut ev = Vec::new();
    for i in 0..resets + power_cuts {
        let at = 50 + rng.below(sends - 100);
        let after = rng.below(2) == 0;
        let e = match (i < resets, after) {
            (true, false) => Event::ResetBefore,
            (true, true) => Event::ResetAfter,
            (false, false) => Event::PowerCutBefore,
            (false, true) => Event::PowerCutAfter,
        };
        ev.push((at, e));
    }
    ev
}

struct Run {
    answers: Vec<String>,
    digest: String,
    recoveries: u64,
    faults: u64,
    applied: Vec<(u64, Event)>,
    log: StepLog,
    /// Attempts re-sent after the link's timeout of silence, and damaged or
    /// unverifiable answers (each a re-send).
    timeouts: u64,
    early_resends: u64,
}

/// The faulty session: `device` behind a damaged line with reboots, the
/// bridge killed at step `crash_at` (with a decision pending, and at an
/// episode's first step its answered begin_episode before it) and resumed
/// from its log.
fn faulty_session<T: Transport + Resettable>(
    device: T,
    seed: u64,
    p_byte: f64,
    events: Vec<(u64, Event)>,
    options: LinkOptions,
    crash_at: usize,
    log_path: &std::path::Path,
) -> Run {
    // Delimiters are damaged too: no answer to an unverified (merged) frame
    // names a `seq` (PROTOCOL_VERSION 2, PROTOCOL.md), so the host re-sends.
    let line = Faulty::new(device, seed, p_byte, true, events);
    let mut link = Link::<_, 8, 8>::connect(line, options).expect("handshake");
    link.configure(lively_config()).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(log_path).unwrap());
    let mut s = Session::<_, _, 8, 8>::new(link, Some(file), "faulty").unwrap();
    s.recorder_mut().set_checkpoint_every(K);
    let mut client = Client::new();
    let mut answers = drive(&mut s, &mut client, crash_at);
    // A decision is pending when the perception computer's bridge dies. At
    // an episode's first step, its begin_episode was answered before that
    // decide (issue 18 §2 item 1): the client does not send it again.
    let mut before_crash = client.clone();
    let line = s.handle_line(&client.request());
    client.answer(&line.line);
    answers.push(line.line);
    if !client.observe_next {
        before_crash = client.clone();
        let line = s.handle_line(&client.request());
        client.answer(&line.line);
        answers.push(line.line);
    }
    assert!(client.observe_next, "a decision is pending at the crash");
    let mut recoveries = s.recorder_mut().recoveries;
    let link = s.into_engine();
    let mut waits = link.link_stats();
    let transport = link.into_transport();

    // The bridge starts again with --resume: the device is brought to the
    // log's last state (an answered begin_episode included); the client
    // repeats only the decide it got no observe for (BRIDGE.md, "After a
    // crash").
    let log = StepLog::read(log_path).unwrap();
    assert_eq!(log.steps.len(), crash_at);
    let link = Link::<_, 8, 8>::connect(transport, options).expect("handshake after restart");
    let out = std::fs::OpenOptions::new()
        .append(true)
        .open(log_path)
        .unwrap();
    let (rec, _) = Recorder::resume(link, &log, std::io::BufWriter::new(out)).unwrap();
    let mut s = Session::with_recorder(rec, "faulty, resumed");
    s.recorder_mut().set_checkpoint_every(K);
    // The repeated decide replaces the answer the client already had.
    answers.pop();
    let mut client = before_crash;
    answers.extend(drive(&mut s, &mut client, STEPS));
    let digest = s.handle_line(r#"{"op":"digest"}"#).line;
    recoveries += s.recorder_mut().recoveries;
    let link = s.into_engine();
    let more = link.link_stats();
    waits.silent += more.silent;
    waits.damaged += more.damaged + more.unverified;
    let line = link.into_transport();
    Run {
        answers,
        digest,
        recoveries,
        faults: line.faults(),
        applied: line.applied,
        log: StepLog::read(log_path).unwrap(),
        timeouts: waits.silent,
        early_resends: waits.damaged + waits.unverified,
    }
}

fn check(run: &Run, reference: &(Vec<String>, String), what: &str) {
    assert_eq!(run.answers.len(), reference.0.len(), "{what}: answer count");
    for (i, (a, b)) in run.answers.iter().zip(&reference.0).enumerate() {
        assert_eq!(a, b, "{what}: answer {i} differs");
    }
    assert_eq!(run.digest, reference.1, "{what}: final digest");
    assert_eq!(run.log.steps.len(), STEPS, "{what}: logged steps");
    assert!(run.log.checkpoints.len() >= STEPS / K as usize - 1);
    eprintln!(
        "{what}: {} answers equal, {} bytes damaged, events {:?}, {} recoveries, {} checkpoints, {} full timeouts, {} early re-sends",
        run.answers.len(),
        run.faults,
        run.applied,
        run.recoveries,
        run.log.checkpoints.len(),
        run.timeouts,
        run.early_resends
    );
}

#[test]
fn in_process_reboots_faults_and_a_bridge_restart_change_no_answer() {
    let reference = reference();
    let events = schedule(7, 4000, 8, 4);
    let options = LinkOptions {
        timeout: Duration::from_millis(20),
        deadline: Duration::from_secs(5),
    };
    let run = faulty_session(
        VirtualDevice::new(),
        0xFA17,
        2e-4,
        events,
        options,
        1234,
        &tmp("in-process.log"),
    );
    check(&run, reference, "in process");
    assert_eq!(run.applied.len(), 12, "every scheduled reboot happened");
    // Two reboots close together (the second during the first's recovery)
    // are one recovery.
    assert!(run.recoveries >= 8, "the reboots were noticed");
    assert!(run.faults > 50);
}

fn on_qemu(board: Board, seed: u64) {
    let start = Instant::now();
    let reference = reference();
    let name = board.name;
    let device = Device::boot(board).unwrap_or_else(|e| panic!("{name}: {e}"));
    let events = schedule(seed, 4000, 3, 2);
    let options = LinkOptions::default();
    let run = faulty_session(
        device,
        seed,
        3e-5,
        events,
        options,
        1100,
        &tmp(&format!("{name}.log")),
    );
    check(&run, reference, name);
    assert_eq!(
        run.applied.len(),
        5,
        "{name}: every scheduled reboot happened"
    );
    assert!(run.recoveries >= 3, "{name}: the reboots were noticed");
    eprintln!("{name}: {:.1} s", start.elapsed().as_secs_f64());
}

#[test]
fn mps2_an386_firmware_survives_resets_power_cuts_and_faults() {
    on_qemu(cgpi_tests::mps2_an386(), 0xA386);
}

#[test]
fn nucleo_firmware_on_netduinoplus2_survives_resets_power_cuts_and_faults() {
    on_qemu(cgpi_tests::netduinoplus2(), 0xF446);
}
