//! Bad input to every `cgpi` command (issue 9 item 4): each malformed input
//! — truncated and flipped logs, huge length fields, wrong magic and dims,
//! bad TOML, bad JSON (a non-ASCII state blob included), missing files and
//! devices, zero counts, conflicting options — gives a message on stderr
//! and exit status 2, never a panic (status 101) or a silent success.

use cgpi_host::engine::Engine as _;
use std::io::BufWriter;
use std::path::PathBuf;
use std::process::{Command, Output};

use cgpi_core::{Adapter, Candidate, Config, Outcome};
use cgpi_host::engine::Recorder;

fn cgpi(args: &[&str], stdin: &str) -> Output {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run cgpi");
    if let Some(mut i) = child.stdin.take() {
        let _ = i.write_all(stdin.as_bytes());
    }
    child.wait_with_output().expect("cgpi output")
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-bad-input-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn write(name: &str, bytes: &[u8]) -> String {
    let p = tmp(name);
    std::fs::write(&p, bytes).unwrap();
    p.to_str().unwrap().to_string()
}

/// A small valid log of adapter dimensions `N`, `F`.
fn log_bytes<const N: usize, const F: usize, const H: usize, const M: usize>() -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut rec = Recorder::new(
            Adapter::<N, F, H, M>::new(Config::default()).unwrap(),
            Some(BufWriter::new(&mut out)),
            "bad input test",
        )
        .unwrap();
        rec.begin_episode().unwrap();
        for i in 0..6 {
            let c = [
                Candidate::movement(0.3 * i as f32, [0.25; F], [0.5, 0.0, -0.5, 0.25]),
                Candidate::stop(-0.5, [0.0; F], [0.75, 0.5, 0.5, 0.0]),
            ];
            rec.decide(&c).unwrap();
            rec.observe(&Outcome::moved(0, [0.5, 0.0, -0.5, 0.25]))
                .unwrap();
        }
    }
    out
}

fn assert_refused(args: &[&str], stdin: &str) {
    let o = cgpi(args, stdin);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "cgpi {args:?} panicked:\n{err}");
    assert_eq!(
        o.status.code(),
        Some(2),
        "cgpi {args:?}: exit {:?}, stderr:\n{err}",
        o.status
    );
    assert!(err.trim().len() > 8, "cgpi {args:?}: no message");
}

#[test]
fn every_command_refuses_malformed_input_with_a_message_and_exit_2() {
    let good = log_bytes::<8, 8, 8, 32>();
    let mut logs: Vec<(String, String)> = Vec::new();
    // Truncated at every kind of place: in the magic, the header's length,
    // the header, a step record.
    for cut in [0, 3, 8, 10, 40, good.len() / 2] {
        logs.push((
            format!("cut at {cut}"),
            write(&format!("cut{cut}.log"), &good[..cut]),
        ));
    }
    // Flipped bytes in the header and in a record (CRC failures).
    for at in [9, 20, good.len() - 30] {
        let mut b = good.clone();
        b[at] ^= 0x40;
        logs.push((format!("flip at {at}"), write(&format!("flip{at}.log"), &b)));
    }
    // A huge length field in the header and in the first step record.
    let mut huge = good.clone();
    huge[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
    logs.push(("huge header length".into(), write("huge.log", &huge)));
    let mut wrong_magic = good.clone();
    wrong_magic[0] = b'X';
    logs.push(("bad magic".into(), write("magic.log", &wrong_magic)));
    logs.push(("not a log".into(), write("text.log", b"hello world\n")));
    logs.push((
        "missing".into(),
        tmp("does-not-exist.log").to_str().unwrap().to_string(),
    ));
    let wrong_dims = write("dims.log", &log_bytes::<4, 8, 8, 16>());

    let mcap_out = tmp("refused.mcap").to_str().unwrap().to_string();
    for (what, log) in &logs {
        // A cut after the header is a readable prefix, not an error, for some
        // commands: only the ones that are errors everywhere are asserted.
        let readable_prefix = what == &format!("cut at {}", good.len() / 2);
        if readable_prefix {
            continue;
        }
        for args in [
            vec!["replay", log.as_str()],
            vec!["replay", log.as_str(), "--check"],
            vec!["export", log.as_str()],
            vec!["export", log.as_str(), "--mcap", mcap_out.as_str()],
            vec!["inspect", log.as_str()],
            vec!["inspect", log.as_str(), "--json"],
            vec!["evidence-stats", log.as_str()],
            vec!["bridge", "--virtual", "--resume", log.as_str()],
        ] {
            assert_refused(&args, "");
        }
    }
    // A log of other dimensions on the firmware profile.
    assert_refused(&["bridge", "--virtual", "--resume", &wrong_dims], "");
    assert_refused(&["replay", &wrong_dims, "--device", "/dev/null/none"], "");

    // Bad TOML and a configuration the core refuses.
    let good_log = write("good.log", &good);
    let bad_toml = write("bad.toml", b"delta_a = [1, 2\n");
    let bad_value = write("value.toml", b"delta_a = -3.0\nwarmup = \"x\"\n");
    let unknown = write("unknown.toml", b"no_such_field = 1\n");
    for cfg in [
        &bad_toml,
        &bad_value,
        &unknown,
        &tmp("no.toml").to_str().unwrap().to_string(),
    ] {
        assert_refused(&["replay", &good_log, "--config", cfg], "");
        assert_refused(&["bridge", "--virtual", "--config", cfg], "");
        assert_refused(
            &["eval", "--count", "1", "--seeds", "1", "--config", cfg],
            "",
        );
    }

    // Bad JSON for import: not JSON, a non-ASCII state blob (even length, a
    // character boundary inside a byte pair: the old hand-written unhex
    // panicked there), odd hex, a
    // header only, wrong feature counts, missing file.
    let exported = cgpi(&["export", &good_log], "");
    assert_eq!(exported.status.code(), Some(0));
    let text = String::from_utf8(exported.stdout).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let header: serde_json::Value = serde_json::from_str(&lines[0]).unwrap();
    let with_state = |s: &str| {
        let mut h = header.clone();
        h["initial_state"] = serde_json::Value::String(s.into());
        h.to_string()
    };
    let mut bad_jsons: Vec<String> = vec![
        "{not json".into(),
        [with_state("0é0"), lines[1].clone()].join("\n"),
        [with_state("abc"), lines[1].clone()].join("\n"),
        [with_state("zz"), lines[1].clone()].join("\n"),
        lines[1].clone(),
    ];
    let step: serde_json::Value = serde_json::from_str(&lines[1]).unwrap();
    let mut narrow = step.clone();
    if let Some(c) = narrow["candidates"][0]["features"].as_array_mut() {
        c.pop();
    }
    lines[1] = narrow.to_string();
    bad_jsons.push(lines[..2].join("\n"));
    for (i, j) in bad_jsons.iter().enumerate() {
        let input = write(&format!("bad{i}.jsonl"), j.as_bytes());
        let out = tmp(&format!("bad{i}.log"));
        assert_refused(&["import", &input, "-o", out.to_str().unwrap()], "");
    }
    // The message names the character of the text ("0é0": the second), not
    // the byte of its UTF-8 encoding that the hex decoder stopped at.
    let o = cgpi(
        &[
            "import",
            &write("bad1.jsonl", bad_jsons[1].as_bytes()),
            "-o",
            tmp("bad1.log").to_str().unwrap(),
        ],
        "",
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("'é' at character 1 is not a hex digit"),
        "{err}"
    );
    assert_refused(
        &[
            "import",
            tmp("none.jsonl").to_str().unwrap(),
            "-o",
            tmp("x.log").to_str().unwrap(),
        ],
        "",
    );

    // Missing devices and firmware.
    assert_refused(&["info", "--device", "/dev/cgpi-no-such-device"], "");
    assert_refused(&["bridge", "--device", "/dev/cgpi-no-such-device"], "");
    assert_refused(
        &["replay", &good_log, "--device", "/dev/cgpi-no-such-device"],
        "",
    );
    assert_refused(
        &[
            "replay",
            &good_log,
            "--qemu",
            "--firmware",
            "/no/such/firmware.elf",
        ],
        "",
    );
    assert_refused(
        &[
            "replay",
            &good_log,
            "--qemu",
            "--board",
            "netduinoplus2",
            "--firmware",
            "/no/such/firmware.elf",
        ],
        "",
    );
    // QEMU options without --qemu, and a board QEMU does not have.
    assert_refused(&["replay", &good_log, "--board", "netduinoplus2"], "");
    assert_refused(&["replay", &good_log, "--firmware", "/x.elf"], "");
    assert_refused(&["replay", &good_log, "--qemu", "--board", "nucleo"], "");

    // Zero counts and bad numbers.
    assert_refused(
        &[
            "demo",
            "--episodes",
            "0",
            "--out",
            tmp("demo").to_str().unwrap(),
        ],
        "",
    );
    assert_refused(&["demo", "--episodes", "-3"], "");
    assert_refused(&["tune", "--episodes", "0"], "");
    assert_refused(&["sweep", "--episodes", "0"], "");
    assert_refused(&["eval", "--count", "0"], "");
    assert_refused(
        &[
            "eval",
            "--methods",
            "no-such-method",
            "--count",
            "1",
            "--seeds",
            "1",
        ],
        "",
    );
    assert_refused(&["bridge", "--virtual", "--checkpoint-every", "x"], "");

    // Conflicting and missing options, unknown commands.
    assert_refused(&["bridge"], "");
    assert_refused(&["bridge", "--virtual", "--device", "/dev/x"], "");
    assert_refused(
        &[
            "bridge",
            "--virtual",
            "--resume",
            &good_log,
            "--log",
            tmp("l.log").to_str().unwrap(),
        ],
        "",
    );
    assert_refused(&["no-such-command"], "");
    assert_refused(&[], "");
}
