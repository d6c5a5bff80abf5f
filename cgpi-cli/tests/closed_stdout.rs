//! A closed standard output (issue 18 §4): `cgpi replay LOG | head` and the
//! like. Every command of `cgpi --help` runs with a stdout whose reader has
//! already gone (a pipe with its read end closed, so the first write fails
//! with EPIPE, deterministically); none may panic (status 101, "failed
//! printing to stdout"). The commands that print end quietly with status 0,
//! as Unix tools end on a closed pipe; the bridge, whose stdout is its
//! protocol, ends with status 2 and its error line (BRIDGE.md); commands
//! that print nothing on stdout end as they would otherwise. The list of
//! commands is read from `cgpi --help`, so a new command without a case
//! here fails the test.

use cgpi_host::engine::Engine as _;
use std::io::BufWriter;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

use cgpi_core::{Adapter, Candidate, Config, Outcome};
use cgpi_host::engine::Recorder;

/// Held by each test for its whole run, so that the two never run at once.
/// A process another test spawns holds every pipe end of this process
/// between its fork and its exec (close-on-exec closes them only at the
/// exec); a write by the bridge in that window finds its reader still
/// there and succeeds, and the bridge ends with status 0 instead of 2 (seen
/// under load when the tests ran in parallel).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-closed-stdout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// `cgpi args` with `stdin` as input and a stdout nobody reads.
fn run_closed(args: &[&str], stdin: &str) -> Output {
    use std::io::Write;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let mut child = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .expect("run cgpi");
    if let Some(mut i) = child.stdin.take() {
        let _ = i.write_all(stdin.as_bytes());
    }
    child.wait_with_output().expect("cgpi output")
}

/// The subcommands `cgpi --help` lists.
fn commands() -> Vec<String> {
    let help = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .arg("--help")
        .output()
        .unwrap();
    let text = String::from_utf8(help.stdout).unwrap();
    let list = text
        .split_once("Commands:")
        .and_then(|(_, rest)| rest.split_once("Options:"))
        .map(|(list, _)| list)
        .expect("a Commands: section in cgpi --help");
    list.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(String::from)
        .collect()
}

/// A small step log of the firmware profile.
fn log_file() -> String {
    let path = tmp("small.cgpilog");
    let file = std::fs::File::create(&path).unwrap();
    let mut rec = Recorder::new(
        Adapter::<8, 8, 8, 32>::new(Config::default()).unwrap(),
        Some(BufWriter::new(file)),
        "closed stdout test",
    )
    .unwrap();
    rec.begin_episode().unwrap();
    for i in 0..6 {
        let c = [
            Candidate::movement(0.3 * i as f32, [0.25; 8], [0.5, 0.0, -0.5, 0.25]),
            Candidate::stop(-0.5, [0.0; 8], [0.75, 0.5, 0.5, 0.0]),
        ];
        rec.decide(&c).unwrap();
        rec.observe(&Outcome::moved(0, [0.5, 0.0, -0.5, 0.25]))
            .unwrap();
    }
    drop(rec);
    path.to_str().unwrap().to_string()
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Expect {
    /// Prints on stdout: ends quietly with status 0.
    Quiet,
    /// The bridge: status 2 with one line that says stdout failed.
    BridgeError,
    /// Prints nothing on stdout (here: status 2, a device that is not there).
    Refused,
}

#[test]
fn no_command_panics_on_a_closed_stdout() {
    let _alone = one_at_a_time();
    let log = log_file();
    let jsonl = tmp("small.jsonl");
    let export = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(["export", &log, "-o", jsonl.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(export.status.success());
    let jsonl = jsonl.to_str().unwrap().to_string();
    let imported = tmp("imported.cgpilog").to_str().unwrap().to_string();
    let out_dir = tmp("out").to_str().unwrap().to_string();
    let map_dir = tmp("map").to_str().unwrap().to_string();
    let mcap_out = tmp("small.mcap").to_str().unwrap().to_string();
    let requests = "{\"op\":\"hello\"}\n{\"op\":\"digest\"}\n";
    // Every command with arguments that make it print (small and fast).
    let cases: Vec<(&str, Vec<&str>, &str, Expect)> = vec![
        (
            "demo",
            vec!["demo", "--episodes", "2", "--out", &out_dir],
            "",
            Expect::Quiet,
        ),
        (
            "eval",
            vec![
                "eval",
                "--count",
                "2",
                "--seeds",
                "1",
                "--methods",
                "frozen",
            ],
            "",
            Expect::Quiet,
        ),
        (
            "eval",
            vec![
                "eval",
                "--count",
                "2",
                "--seeds",
                "1",
                "--methods",
                "frozen,cgpi",
                "--json",
            ],
            "",
            Expect::Quiet,
        ),
        (
            "map",
            vec![
                "map",
                "--episodes",
                "2",
                "--seeds",
                "1",
                "--shares",
                "0.5",
                "--levels",
                "0.5",
                "--out",
                &map_dir,
            ],
            "",
            Expect::Quiet,
        ),
        (
            "sweep",
            vec![
                "sweep",
                "--episodes",
                "2",
                "--seeds",
                "1",
                "--shifts",
                "0",
                "--noises",
                "0.3",
            ],
            "",
            Expect::Quiet,
        ),
        (
            "calibrate",
            vec![
                "calibrate",
                "--episodes",
                "2",
                "--r2r-episodes",
                "2",
                "--seeds",
                "101",
                "--report-seeds",
                "1",
            ],
            "",
            Expect::Quiet,
        ),
        (
            "calibrate",
            vec![
                "calibrate",
                "--episodes",
                "2",
                "--r2r-episodes",
                "2",
                "--seeds",
                "101",
                "--report-seeds",
                "1",
                "--json",
            ],
            "",
            Expect::Quiet,
        ),
        (
            "tune",
            vec!["tune", "--episodes", "1", "--seeds", "101"],
            "",
            Expect::Quiet,
        ),
        ("replay", vec!["replay", &log], "", Expect::Quiet),
        ("replay", vec!["replay", &log, "--check"], "", Expect::Quiet),
        ("replay", vec!["replay", &log, "--json"], "", Expect::Quiet),
        (
            "replay",
            vec!["replay", &log, "--check", "--json"],
            "",
            Expect::Quiet,
        ),
        ("export", vec!["export", &log], "", Expect::Quiet),
        // MCAP goes to its file; nothing on stdout.
        (
            "export",
            vec!["export", &log, "--mcap", &mcap_out],
            "",
            Expect::Quiet,
        ),
        (
            "import",
            vec!["import", &jsonl, "-o", &imported],
            "",
            Expect::Quiet,
        ),
        (
            "report",
            vec!["report", &log, "--out", &out_dir],
            "",
            Expect::Quiet,
        ),
        ("inspect", vec!["inspect", &log], "", Expect::Quiet),
        (
            "evidence-stats",
            vec!["evidence-stats", &log, "--samples", "all"],
            "",
            Expect::Quiet,
        ),
        (
            "inspect",
            vec!["inspect", &log, "--json"],
            "",
            Expect::Quiet,
        ),
        (
            "bridge",
            vec!["bridge", "--virtual"],
            requests,
            Expect::BridgeError,
        ),
        (
            "info",
            vec!["info", "--device", "/nonexistent/cgpi-tty"],
            "",
            Expect::Refused,
        ),
        ("help", vec!["help"], "", Expect::Quiet),
        ("help", vec!["help", "replay"], "", Expect::Quiet),
        ("--help", vec!["--help"], "", Expect::Quiet),
        ("--version", vec!["--version"], "", Expect::Quiet),
    ];
    for command in commands() {
        assert!(
            cases.iter().any(|(c, ..)| *c == command),
            "`cgpi {command}` has no closed-stdout case here: add one"
        );
    }
    for (_, args, stdin, expect) in &cases {
        let o = run_closed(args, stdin);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !err.contains("panicked") && o.status.code() != Some(101),
            "cgpi {args:?} panicked on a closed stdout:\n{err}"
        );
        match expect {
            Expect::Quiet => {
                assert_eq!(
                    o.status.code(),
                    Some(0),
                    "cgpi {args:?}: {:?}\n{err}",
                    o.status
                );
                assert!(
                    !err.contains("Broken pipe") && !err.contains("standard output"),
                    "cgpi {args:?}:\n{err}"
                );
            }
            Expect::BridgeError => {
                assert_eq!(
                    o.status.code(),
                    Some(2),
                    "cgpi {args:?}: {:?}\n{err}",
                    o.status
                );
                let last = err.lines().last().unwrap_or_default();
                assert_eq!(
                    last, "cgpi: writing responses: Broken pipe (os error 32)",
                    "cgpi {args:?}:\n{err}"
                );
            }
            Expect::Refused => {
                assert_eq!(
                    o.status.code(),
                    Some(2),
                    "cgpi {args:?}: {:?}\n{err}",
                    o.status
                );
                assert_eq!(err.lines().count(), 1, "cgpi {args:?}:\n{err}");
            }
        }
    }
}

/// BRIDGE.md, "When the client stops reading" (issue 18 §2 item 12): the
/// client reads two answers and closes its end; the bridge carries out the
/// next request (an `observe`: a step, in the log) and cannot answer it:
/// status 2, its error the last line of stderr, and the step in the log.
#[test]
fn the_bridge_logs_the_step_whose_answer_it_cannot_write() {
    let _alone = one_at_a_time();
    use std::io::{BufRead, BufReader, Write};
    let log = tmp("unread.cgpilog");
    let mut child = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(["bridge", "--virtual", "--log", log.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut answer = String::new();
    for request in [
        r#"{"op":"begin_episode"}"#,
        r#"{"op":"decide","candidates":[{"kind":"move","z0":0.5,"features":[0,0,0,0,0,0,0,0],"evidence":[0.5,0,0,0]}]}"#,
    ] {
        writeln!(stdin, "{request}").unwrap();
        answer.clear();
        stdout.read_line(&mut answer).unwrap();
        assert!(answer.starts_with(r#"{"ok":true"#), "{answer}");
    }
    drop(stdout);
    writeln!(
        stdin,
        r#"{{"op":"observe","action":0,"grounded":[0.5,0,0,0]}}"#
    )
    .unwrap();
    drop(stdin);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(
        err.lines().last(),
        Some(documented_line("## When the client stops reading")),
        "{err}"
    );
    let read = cgpi_log::StepLog::read(&log).unwrap();
    assert_eq!(read.steps.len(), 1);
    assert!(read.steps[0].begin_episode && !read.episode_begun);
    assert_eq!(
        read.steps[0].outcome,
        Outcome::moved(0, [0.5, 0.0, 0.0, 0.0])
    );
}

/// The first line of the first `text` block after `heading` in BRIDGE.md.
fn documented_line(heading: &str) -> &'static str {
    let doc: &'static str = include_str!("../../cgpi-host/BRIDGE.md");
    doc.split_once(heading)
        .and_then(|(_, rest)| rest.split_once("```text\n"))
        .and_then(|(_, block)| block.lines().next())
        .unwrap_or_else(|| panic!("BRIDGE.md has no text block after {heading:?}"))
}
