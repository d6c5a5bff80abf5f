//! The `cgpi` command line on step logs: recording, replay (in process and
//! on the firmware under QEMU, on both boards), traces, export/import, damaged logs, what-if
//! configurations.

use cgpi_tests::stream;

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cgpi_core::profile::FirmwareAdapter;
use cgpi_core::{Candidate, Config};
use cgpi_host::engine::{Engine, Recorder};
use cgpi_host::link::{Link, LinkOptions, SerialTransport};
use cgpi_log::StepLog;
use stream::{lively_config, Stream};

fn cgpi(args: &[&str]) -> Output {
    Command::new(cgpi_tests::cgpi_bin())
        .args(args)
        .output()
        .expect("run cgpi")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Records `steps` steps of the synthetic stream through `engine` into `path`.
fn record<E: Engine<8, 8>>(engine: E, path: &Path, steps: u32) {
    let out = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut rec = Recorder::new(engine, Some(out), "cli test").unwrap();
    let mut stream = Stream::new(77);
    let mut buf = [Candidate::movement(0.0, [0.0; 8], [0.0; 4]); 8];
    for i in 0..steps {
        if i % 10 == 0 {
            rec.begin_episode().unwrap();
        }
        let n = stream.step(&mut buf);
        let scores = rec.decide(&buf[..n]).unwrap();
        let o = stream.outcome(&buf[..n], &scores.probs);
        rec.observe(&o).unwrap();
    }
}

fn recorded_in_process(name: &str, steps: u32) -> PathBuf {
    let path = tmp(name);
    record(FirmwareAdapter::new(lively_config()).unwrap(), &path, steps);
    path
}

/// `cgpi export LOG -o NAME` (in the test directory), which must succeed.
fn exported(log: &Path, name: &str) -> PathBuf {
    let jsonl = tmp(name);
    let o = cgpi(&[
        "export",
        log.to_str().unwrap(),
        "-o",
        jsonl.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    jsonl
}

#[test]
fn replay_check_passes_on_its_own_log_and_traces_repeat() {
    let log = recorded_in_process("own.log", 120);
    let p = log.to_str().unwrap();
    let o = cgpi(&["replay", p, "--check"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("identical: 120 steps"), "{}", text(&o));
    let (t1, t2) = (tmp("t1.jsonl"), tmp("t2.jsonl"));
    for t in [&t1, &t2] {
        let o = cgpi(&["replay", p, "--trace", t.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let a = std::fs::read(&t1).unwrap();
    assert_eq!(a, std::fs::read(&t2).unwrap());
    assert_eq!(a.iter().filter(|&&b| b == b'\n').count(), 120);
}

#[test]
fn a_changed_output_is_found_with_its_step_and_field() {
    let log = recorded_in_process("tamper.log", 60);
    // Change one logged probability through export/import.
    let jsonl = exported(&log, "tamper.jsonl");
    let mut lines: Vec<serde_json::Value> = std::fs::read_to_string(&jsonl)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let p = lines[31]["scores"]["probs"][1].as_f64().unwrap();
    lines[31]["scores"]["probs"][1] =
        serde_json::json!(f64::from(f32::from_bits((p as f32).to_bits() + 1)));
    let edited = tmp("edited.jsonl");
    std::fs::write(
        &edited,
        lines
            .iter()
            .map(|v| v.to_string() + "\n")
            .collect::<String>(),
    )
    .unwrap();
    let bad = tmp("edited.log");
    let o = cgpi(&[
        "import",
        edited.to_str().unwrap(),
        "-o",
        bad.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = cgpi(&["replay", bad.to_str().unwrap(), "--check"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("step 30: scores.probs[1] differs"),
        "{}",
        text(&o)
    );
}

#[test]
fn export_import_round_trips_and_import_computes_missing_outputs() {
    let log = recorded_in_process("rt.log", 80);
    let jsonl = exported(&log, "rt.jsonl");
    let back = tmp("rt-back.log");
    assert!(cgpi(&[
        "import",
        jsonl.to_str().unwrap(),
        "-o",
        back.to_str().unwrap()
    ])
    .status
    .success());
    assert_eq!(
        std::fs::read(&log).unwrap(),
        std::fs::read(&back).unwrap(),
        "import(export(log)) != log"
    );

    // Inputs only (what another tool would produce): outputs are computed, and match.
    let stripped: String = std::fs::read_to_string(&jsonl)
        .unwrap()
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            if i > 0 {
                let o = v.as_object_mut().unwrap();
                o.remove("scores");
                o.remove("report");
            }
            v.to_string() + "\n"
        })
        .collect();
    let inputs = tmp("inputs.jsonl");
    std::fs::write(&inputs, stripped).unwrap();
    let computed = tmp("computed.log");
    let o = cgpi(&[
        "import",
        inputs.to_str().unwrap(),
        "-o",
        computed.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("80 with computed outputs"),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read(&log).unwrap(),
        std::fs::read(&computed).unwrap()
    );
}

#[test]
fn damaged_logs_name_the_record() {
    let log = recorded_in_process("damaged.log", 40);
    let bytes = std::fs::read(&log).unwrap();
    let parsed = StepLog::parse(&bytes).unwrap();
    assert_eq!(parsed.steps.len(), 40);

    // Cut off inside the last record: 39 records stay readable, the tool says where it stopped.
    let cut = tmp("cut.log");
    std::fs::write(&cut, &bytes[..bytes.len() - 10]).unwrap();
    let o = cgpi(&["replay", cut.to_str().unwrap(), "--check"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("step record 39 is cut off"),
        "{}",
        text(&o)
    );
    assert!(text(&o).contains("identical: 39 steps"), "{}", text(&o));
    let o = cgpi(&["inspect", cut.to_str().unwrap()]);
    assert!(text(&o).contains("TRUNCATED"), "{}", text(&o));

    // One flipped byte in the middle of record 20: a CRC error naming it, exit 2.
    let offsets = record_offsets(&bytes);
    let mut flipped = bytes.clone();
    flipped[offsets[21] + 9] ^= 0x20;
    let f = tmp("flipped.log");
    std::fs::write(&f, &flipped).unwrap();
    let o = cgpi(&["replay", f.to_str().unwrap(), "--check"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("step record 20 at byte"), "{}", text(&o));
    assert!(text(&o).contains("CRC"), "{}", text(&o));

    // Not a log at all.
    let junk = tmp("junk.log");
    std::fs::write(&junk, b"hello").unwrap();
    let o = cgpi(&["inspect", junk.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("not a CGPI step log"), "{}", text(&o));
}

/// Start offsets of the header and the step records (0 = header): the
/// episode records the recorder writes before each episode's first step
/// (body: the byte `EPISODE_KIND`) are skipped.
fn record_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut pos = 8;
    let mut v = Vec::new();
    while pos + 4 <= bytes.len() {
        let len = u32::from_le_bytes(bytes[pos..pos + 4].try_into().unwrap()) as usize;
        if !(len == 1 && bytes[pos + 4] == cgpi_log::EPISODE_KIND) {
            v.push(pos);
        }
        pos += 4 + len + 4;
    }
    v
}

#[test]
fn what_if_replays_use_the_file_and_bad_files_name_the_field() {
    let log = recorded_in_process("whatif.log", 100);
    let p = log.to_str().unwrap();
    let base = cgpi(&["replay", p, "--json"]);
    let direct = tmp("direct.toml");
    std::fs::write(&direct, "[ablation]\nverification = false\n").unwrap();
    let what_if = cgpi(&["replay", p, "--config", direct.to_str().unwrap(), "--json"]);
    assert!(what_if.status.success(), "{}", text(&what_if));
    let a: serde_json::Value = serde_json::from_slice(&base.stdout).unwrap();
    let b: serde_json::Value = serde_json::from_slice(&what_if.stdout).unwrap();
    // DirectCommit retains every proposal but the non-finite ones.
    let (prop, kept, nonfinite) = (
        &b["summary"]["proposals"],
        &b["summary"]["retained"],
        &b["summary"]["rolled_back"][0],
    );
    assert_eq!(
        prop.as_u64().unwrap(),
        kept.as_u64().unwrap() + nonfinite.as_u64().unwrap(),
        "{b}"
    );
    assert_eq!(b["summary"]["rolled_back"][2], 0);
    assert_ne!(a["summary"]["retained"], b["summary"]["retained"]);
    assert_eq!(b["what_if_config"]["ablation"]["verification"], false);

    let bad = tmp("bad.toml");
    std::fs::write(&bad, "[optimizer]\nbeta2 = 1.5\n").unwrap();
    let o = cgpi(&["replay", p, "--config", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("optimizer.beta2"), "{}", text(&o));
    std::fs::write(&bad, "alhpa = 1.0\n").unwrap();
    let o = cgpi(&["replay", p, "--config", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("alhpa"), "{}", text(&o));
    // Usage errors exit 2 as well.
    assert_eq!(
        cgpi(&["replay", p, "--check", "--config", "x.toml"])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn logs_cross_between_the_firmware_and_the_host() {
    // Recorded on the firmware (QEMU, over the pty): replays identically in process.
    let qemu = cgpi_tests::boot(&cgpi_tests::mps2_an386());
    let options = LinkOptions::default();
    let mut link: Link<SerialTransport, 8, 8> =
        Link::connect(SerialTransport::open(&qemu.pty, 115_200).unwrap(), options).unwrap();
    link.configure(lively_config()).unwrap();
    let on_device = tmp("device.log");
    record(link, &on_device, 150);
    // `cgpi info` reads the same device: its Info and Stats.
    let o = cgpi(&["info", "--device", &qemu.pty, "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["dims"], serde_json::json!([8, 8, 8, 4, 32]));
    assert_eq!(info["stats"]["observations"], 150);
    let o = cgpi(&["info", "--device", &qemu.pty]);
    assert!(
        text(&o).contains(&format!(
            "CGPI device, protocol {}",
            cgpi_core::wire::PROTOCOL_VERSION
        )),
        "{}",
        text(&o)
    );
    drop(qemu);
    let o = cgpi(&["replay", on_device.to_str().unwrap(), "--check"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("identical: 150 steps"), "{}", text(&o));

    // Recorded in process: replays identically on the firmware.
    let in_process = recorded_in_process("host.log", 150);
    let o = cgpi(&["replay", in_process.to_str().unwrap(), "--qemu", "--check"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("identical: 150 steps"), "{}", text(&o));
    // And on the Nucleo-F446RE image, booted on netduinoplus2.
    let nucleo = cgpi_tests::netduinoplus2().elf;
    let o = cgpi(&[
        "replay",
        in_process.to_str().unwrap(),
        "--qemu",
        "--board",
        "netduinoplus2",
        "--firmware",
        nucleo.to_str().unwrap(),
        "--check",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("identical: 150 steps"), "{}", text(&o));
    // Both logs hold the same run.
    let (a, b) = (
        StepLog::read(&on_device).unwrap(),
        StepLog::read(&in_process).unwrap(),
    );
    // (Compared as bytes: a NaN delta is a valid output and NaN != NaN.)
    let bytes = |l: &StepLog| postcard::to_allocvec(&l.steps).unwrap();
    assert!(
        bytes(&a) == bytes(&b),
        "the device's and the host's runs differ"
    );
    assert_eq!(a.header.config, Config { ..lively_config() });
}
