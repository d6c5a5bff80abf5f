//! `cgpi bridge --resume LOG` (issue 9 item 2): a bridge that dies in the
//! middle of a session (a decision pending) and is started again with
//! `--resume` brings the device to the log's last state before it accepts
//! anything, appends to the same log, and the client's answers are those of
//! one uninterrupted session. Here on the virtual device, whose state dies
//! with the bridge process: only the log can bring it back.

use cgpi_host::engine::Engine as _;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

fn bridge(args: &[&str], input: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .arg("bridge")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run cgpi bridge");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The requests of step `i` (the client's choices do not depend on the
/// answers here, so a list of lines is the whole client).
fn step_lines(i: usize) -> Vec<String> {
    let mut v = Vec::new();
    if i.is_multiple_of(20) {
        v.push(r#"{"op":"begin_episode"}"#.to_string());
    }
    let z = (i % 7) as f32 * 0.4 - 1.0;
    let f = (i % 5) as f32 * 0.25 - 0.5;
    v.push(format!(
        r#"{{"id":{i},"op":"decide","candidates":[{{"kind":"move","z0":{z},"features":[{f},0.5,-0.25,0,1,0,0,0.125],"evidence":[0.5,0,-0.5,0.25]}},{{"kind":"move","z0":0.2,"features":[0,{f},0,0,0,0.5,0,0],"evidence":[-0.5,0.25,0,0.5]}},{{"kind":"stop","z0":-0.5,"features":[0,0,0,0,0,0,0,0],"evidence":[0.75,0.5,0.5,0]}}]}}"#
    ));
    let action = i % 3;
    if action == 2 {
        v.push(format!(r#"{{"id":{i},"op":"observe","action":2}}"#));
    } else {
        v.push(format!(
            r#"{{"id":{i},"op":"observe","action":{action},"grounded":[{f},0.25,-0.5,0.75]}}"#
        ));
    }
    v
}

fn lines(from: usize, to: usize) -> Vec<String> {
    (from..to).flat_map(step_lines).collect()
}

#[test]
fn a_resumed_bridge_answers_as_one_uninterrupted_session() {
    const STEPS: usize = 300;
    const CRASH: usize = 170;
    let all = lines(0, STEPS).join("\n") + "\n{\"op\":\"digest\"}\n";
    let one = bridge(
        &["--virtual", "--log", tmp("one.log").to_str().unwrap()],
        &all,
    );
    let expected: Vec<String> = String::from_utf8(one.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();

    // First run: up to step CRASH, then a decide that is never observed.
    let log = tmp("resumed.log");
    let mut first = lines(0, CRASH);
    let pending_decide = step_lines(CRASH)
        .into_iter()
        .find(|l| l.contains("decide"))
        .unwrap();
    first.push(pending_decide);
    let a = bridge(
        &[
            "--virtual",
            "--log",
            log.to_str().unwrap(),
            "--checkpoint-every",
            "32",
        ],
        &(first.join("\n") + "\n"),
    );
    let mut got: Vec<String> = String::from_utf8(a.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    // The client asks its unanswered decision again after the restart.
    got.pop();
    let b = bridge(
        &[
            "--virtual",
            "--resume",
            log.to_str().unwrap(),
            "--checkpoint-every",
            "32",
        ],
        &("{\"op\":\"stats\"}\n".to_string()
            + &lines(CRASH, STEPS).join("\n")
            + "\n{\"op\":\"digest\"}\n"),
    );
    // stderr: one line for the resume (no "device rebooted": none did),
    // the ready line, the summary (issue 18 §2 item 8).
    let err = String::from_utf8_lossy(&b.stderr);
    let err_lines: Vec<&str> = err.lines().collect();
    assert_eq!(err_lines.len(), 3, "{err}");
    // BRIDGE.md's example of that line is this session's (a log named bridge.log).
    let documented = include_str!("../../cgpi-host/BRIDGE.md")
        .split_once("## After a crash")
        .and_then(|(_, rest)| rest.split_once("```text\n"))
        .and_then(|(_, block)| block.lines().next())
        .unwrap();
    assert_eq!(
        err_lines[0],
        documented.replace("bridge.log", &log.display().to_string())
    );
    assert!(
        err_lines[1].starts_with("cgpi bridge: serving virtual, appending to "),
        "{err}"
    );
    assert!(!err.contains("rebooted"), "{err}");
    let mut resumed = String::from_utf8(b.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect::<Vec<_>>();
    // What survived (issue 18 §2 item 6): 170 steps; episodes began at
    // steps 0, 20, ..., 160: 9 of them. Requests and errors are this
    // process's.
    let stats: serde_json::Value = serde_json::from_str(&resumed.remove(0)).unwrap();
    assert_eq!(
        stats["session"],
        serde_json::json!({"requests": 1, "errors": 0, "steps": 170, "episodes": 9, "resumed_steps": 170}),
        "{stats}"
    );
    got.extend(resumed);
    assert_eq!(got.len(), expected.len());
    for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert_eq!(g, e, "answer {i}");
    }

    // One log, with checkpoints, that replays bit for bit.
    let read = cgpi_log::StepLog::read(&log).unwrap();
    assert_eq!(read.steps.len(), STEPS);
    assert_eq!(read.checkpoints.len(), CRASH / 32 + (STEPS - CRASH) / 32);
    let replay = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(["replay", log.to_str().unwrap(), "--check"])
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
}

/// The checkpoint record kind: a step body starts with its `begin_episode`
/// flag (a postcard bool, 0 or 1), a checkpoint body with 2; a reader keeps
/// them apart and refuses a checkpoint that names another step count.
#[test]
fn checkpoint_records_are_told_apart_by_their_first_byte() {
    use cgpi_log::{Checkpoint, LogError, LogHeader, LogWriter, StepRecord, LOG_VERSION};
    let header = LogHeader {
        version: LOG_VERSION,
        numerics: cgpi_core::NUMERICS_VERSION,
        dims: [8, 8, 8, 4, 32],
        config: cgpi_core::Config::default(),
        initial_state: vec![1, 2, 3],
        writer: "test".into(),
    };
    let step = StepRecord {
        begin_episode: true,
        candidates: Vec::new(),
        outcome: cgpi_core::Outcome::stopped(0),
        scores: None,
        report: None,
        oracle: None,
    };
    let write = |claimed: u64| {
        let mut w = LogWriter::new(Vec::new(), &header).unwrap();
        w.step(&step).unwrap();
        w.checkpoint(&Checkpoint {
            steps: claimed,
            digest: 7,
            state: vec![9; 5],
        })
        .unwrap();
        w.step(&step).unwrap();
        w.into_inner()
    };
    let bytes = write(1);
    // magic, header record, then the records: len | body | crc.
    let mut pos = 8;
    let mut firsts = Vec::new();
    while pos < bytes.len() {
        let len = u32::from_le_bytes(bytes[pos..pos + 4].try_into().unwrap()) as usize;
        firsts.push(bytes[pos + 4]);
        pos += 4 + len + 4;
    }
    assert_eq!(&firsts[1..], &[1, 2, 1]);
    let log = cgpi_log::StepLog::parse(&bytes).unwrap();
    assert_eq!(log.steps.len(), 2);
    assert_eq!(log.checkpoints.len(), 1);
    assert_eq!(log.complete_len, bytes.len() as u64);
    let (cp, since) = log.last_checkpoint();
    assert_eq!((cp.steps, cp.state, since.len()), (1, vec![9; 5], 1));
    match cgpi_log::StepLog::parse(&write(5)) {
        Err(LogError::Decode { index: 2, .. }) => {}
        other => panic!("{other:?}"),
    }
}

/// A log that ends with an episode record (an episode begun after its last
/// step, issue 18 §2 item 1): `cgpi replay` begins that episode last, so
/// its final digest is the writer's last state, here an adapter driven by
/// hand through the same calls; `cgpi inspect` counts the episode.
#[test]
fn a_trailing_episode_record_is_replayed_and_inspected() {
    use cgpi_core::{Adapter, Candidate, Config, Outcome};
    let path = tmp("trailing-episode.log");
    let mut local = Adapter::<8, 8, 8, 32>::new(Config::default()).unwrap();
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut rec = cgpi_host::engine::Recorder::new(
            Adapter::<8, 8, 8, 32>::new(Config::default()).unwrap(),
            Some(file),
            "test",
        )
        .unwrap();
        for i in 0..5 {
            if i % 3 == 0 {
                rec.begin_episode().unwrap();
                local.begin_episode();
            }
            let c = [
                Candidate::movement(0.25 * i as f32, [0.5; 8], [0.5, 0.0, -0.5, 0.25]),
                Candidate::stop(-0.5, [0.0; 8], [0.75, 0.5, 0.5, 0.0]),
            ];
            rec.decide(&c).unwrap();
            local.decide(&c).unwrap();
            let o = Outcome::moved(0, [0.5, 0.25, -0.5, 0.25]);
            rec.observe(&o).unwrap();
            local.observe(&o).unwrap();
        }
        rec.begin_episode().unwrap();
    }
    let digest_without = local.digest();
    local.begin_episode();
    assert_ne!(
        local.digest(),
        digest_without,
        "begin_episode moves the state"
    );

    let read = cgpi_log::StepLog::read(&path).unwrap();
    assert_eq!((read.steps.len(), read.episode_begun), (5, true));
    let replay = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(["replay", path.to_str().unwrap(), "--check", "--json"])
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&replay.stdout).unwrap();
    assert_eq!(v["final_digest"], format!("{:016x}", local.digest()), "{v}");
    let inspect = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(["inspect", path.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&inspect.stdout).unwrap();
    assert_eq!(
        (
            v["episodes_begun"].clone(),
            v["episode_begun_after_last_step"].clone()
        ),
        (serde_json::json!(3), serde_json::json!(true)),
        "{v}"
    );
    // `cgpi export` keeps it (a header field) and `cgpi import` writes it
    // back: the round trip gives the same bytes.
    let jsonl = tmp("trailing-episode.jsonl");
    let back = tmp("trailing-episode-back.log");
    for args in [
        vec![
            "export",
            path.to_str().unwrap(),
            "-o",
            jsonl.to_str().unwrap(),
        ],
        vec![
            "import",
            jsonl.to_str().unwrap(),
            "-o",
            back.to_str().unwrap(),
        ],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_cgpi"))
            .args(&args)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let header = std::fs::read_to_string(&jsonl).unwrap();
    assert!(
        header
            .lines()
            .next()
            .unwrap()
            .contains(r#""episode_begun_after_last_step":true"#),
        "{header}"
    );
    assert_eq!(std::fs::read(&back).unwrap(), std::fs::read(&path).unwrap());
}

/// A crash that cut the last record (issue 18 §2 item 6): the resume line
/// says so, and `session.steps` tells the client how many steps survived.
#[test]
fn a_cut_record_is_reported_on_resume_and_session_steps_count_the_survivors() {
    let log = tmp("cut.log");
    bridge(
        &["--virtual", "--log", log.to_str().unwrap()],
        &(lines(0, 25).join("\n") + "\n"),
    );
    let bytes = std::fs::read(&log).unwrap();
    // Cut 7 bytes off the last step record (step 24).
    std::fs::write(&log, &bytes[..bytes.len() - 7]).unwrap();
    let complete = cgpi_log::StepLog::read(&log).unwrap().complete_len;
    let b = bridge(
        &["--virtual", "--resume", log.to_str().unwrap()],
        "{\"op\":\"stats\"}\n",
    );
    let err = String::from_utf8_lossy(&b.stderr);
    assert_eq!(
        err.lines().next().unwrap(),
        format!(
            "cgpi bridge: resumed {}: 24 step(s) logged, a record cut off after byte {complete} dropped; restored the checkpoint after step 0 and re-sent 24 step(s)",
            log.display()
        )
    );
    let stats: serde_json::Value = serde_json::from_slice(&b.stdout).unwrap();
    // Episodes began at steps 0 and 20.
    assert_eq!(
        stats["session"],
        serde_json::json!({"requests": 1, "errors": 0, "steps": 24, "episodes": 2, "resumed_steps": 24}),
        "{stats}"
    );
}

/// Two episode starts with no step between (which the bridge never
/// forwards) still leave a readable log: one episode record.
#[test]
fn a_second_episode_start_before_a_step_writes_no_second_record() {
    use cgpi_core::{Adapter, Config};
    let mut out = Vec::new();
    {
        let mut rec = cgpi_host::engine::Recorder::new(
            Adapter::<8, 8, 8, 32>::new(Config::default()).unwrap(),
            Some(&mut out),
            "test",
        )
        .unwrap();
        rec.begin_episode().unwrap();
        rec.begin_episode().unwrap();
    }
    let header_only = {
        let mut v = Vec::new();
        cgpi_host::engine::Recorder::new(
            Adapter::<8, 8, 8, 32>::new(Config::default()).unwrap(),
            Some(&mut v),
            "test",
        )
        .unwrap();
        v.len()
    };
    // One record of 4 + 1 + 4 bytes after the header.
    assert_eq!(out.len(), header_only + 9);
    let log = cgpi_log::StepLog::parse(&out).unwrap();
    assert!(log.episode_begun && log.steps.is_empty());
}
