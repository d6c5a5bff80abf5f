//! `cgpi evidence-stats` (issue 21, `docs/METHOD.md` §11.5) against a hand
//! computation: the library on step records, the command on JSON lines and on
//! the step log `cgpi import` builds from them, and the snippet read back by
//! the configuration-file parser.

use std::path::PathBuf;
use std::process::{Command, Output};

use cgpi_cli::evidence_stats::{evidence_stats, Samples};
use cgpi_core::profile::FirmwareAdapter;
use cgpi_core::{CandidateKind, Config, Outcome};
use cgpi_host::config_file::FileConfig;
use cgpi_log::json::Numbered;
use cgpi_log::{LogCandidate, LogHeader, StepRecord, LOG_VERSION};

fn candidate(kind: CandidateKind, evidence: [f32; 4]) -> LogCandidate {
    LogCandidate {
        kind,
        base_logit: 0.0,
        features: vec![0.0; 8],
        evidence,
    }
}

fn step(candidates: Vec<LogCandidate>, outcome: Outcome) -> StepRecord {
    StepRecord {
        begin_episode: false,
        candidates,
        outcome,
        scores: None,
        report: None,
        oracle: None,
    }
}

/// Three steps: two executed moves, then STOP.
fn steps() -> Vec<StepRecord> {
    use CandidateKind::{Move, Stop};
    let mut s = vec![
        step(
            vec![
                candidate(Move, [1.0, 2.0, 3.0, 4.0]),
                candidate(Move, [0.0, 0.0, 0.0, 0.0]),
                candidate(Stop, [5.0, 5.0, 5.0, 5.0]),
            ],
            Outcome::moved(0, [1.0, 0.0, 2.0, -1.0]),
        ),
        step(
            vec![
                candidate(Move, [2.0, 2.0, 2.0, 2.0]),
                candidate(Stop, [1.0, 1.0, 1.0, 1.0]),
            ],
            Outcome::moved(0, [3.0, 2.0, 0.0, -3.0]),
        ),
        step(
            vec![
                candidate(Move, [0.0, 0.0, 0.0, 0.0]),
                candidate(Stop, [3.0, 3.0, 3.0, 3.0]),
            ],
            Outcome::stopped(1),
        ),
    ];
    s[0].begin_episode = true;
    s
}

/// By hand. Grounded: the two moves' `e`, (1, 0, 2, -1) and (3, 2, 0, -3):
/// mean (2, 1, 1, -2), every deviation ±1, so sigma (1, 1, 1, 1).
const GROUNDED_MU: [f32; 4] = [2.0, 1.0, 1.0, -2.0];
const GROUNDED_SIGMA: [f32; 4] = [1.0; 4];

/// By hand. All: the seven offered candidates and the two `e`, nine samples.
/// View 0: 1 0 5 2 1 0 3 1 3, sum 16, squares 50: mu 16/9,
/// sigma^2 = 50/9 - (16/9)^2 = 194/81. View 1: 2 0 5 2 1 0 3 0 2, sum 15,
/// squares 47: 22/9. View 2: 3 0 5 2 1 0 3 2 0, sum 16, squares 52: 212/81.
/// View 3: 4 0 5 2 1 0 3 -1 -3, sum 11, squares 65: 464/81.
fn all_by_hand() -> ([f32; 4], [f32; 4]) {
    let mu = [16.0 / 9.0, 15.0 / 9.0, 16.0 / 9.0, 11.0 / 9.0];
    let var = [194.0 / 81.0, 22.0 / 9.0, 212.0 / 81.0, 464.0 / 81.0];
    (mu.map(|x: f64| x as f32), var.map(|v: f64| v.sqrt() as f32))
}

fn close(a: [f32; 4], b: [f32; 4]) -> bool {
    a.iter()
        .zip(&b)
        .all(|(x, y)| (x - y).abs() <= 2.0 * f32::EPSILON * y.abs().max(1.0))
}

#[test]
fn statistics_by_hand() {
    let g = evidence_stats(&steps(), Samples::Grounded).unwrap();
    assert_eq!((g.samples, g.moves, g.stops), (2, 2, 1));
    assert_eq!(g.mu, GROUNDED_MU);
    assert_eq!(g.sigma, GROUNDED_SIGMA);

    let a = evidence_stats(&steps(), Samples::All).unwrap();
    assert_eq!((a.samples, a.moves, a.stops), (9, 2, 1));
    let (mu, sigma) = all_by_hand();
    assert!(close(a.mu, mu), "{:?} against {mu:?}", a.mu);
    assert!(close(a.sigma, sigma), "{:?} against {sigma:?}", a.sigma);
}

#[test]
fn refusals() {
    // Only STOP: nothing grounded to count.
    let only_stop = &steps()[2..];
    let e = evidence_stats(only_stop, Samples::Grounded).unwrap_err();
    assert!(e.contains("no executed move"), "{e}");
    // A constant view has no sigma.
    let mut s = steps();
    s[1].outcome = Outcome::moved(0, [3.0, 2.0, 0.0, -1.0]);
    let e = evidence_stats(&s, Samples::Grounded).unwrap_err();
    assert!(e.contains("view 3 (Risk) is constant"), "{e}");
    // An outcome that does not match the executed kind.
    let mut s = steps();
    s[2].outcome = Outcome::moved(1, [0.0; 4]);
    assert!(evidence_stats(&s, Samples::Grounded).is_err());
    let mut s = steps();
    s[0].outcome.action = 7;
    assert!(evidence_stats(&s, Samples::Grounded)
        .unwrap_err()
        .contains("out of range"));
}

fn cgpi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(args)
        .output()
        .expect("run cgpi")
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-evidence-stats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The snippet's `mu` and `sigma`, read by the configuration-file parser
/// onto the defaults.
fn parsed(snippet: &str) -> ([f32; 4], [f32; 4]) {
    let c = FileConfig::parse(snippet)
        .unwrap()
        .apply(Config::default(), 32)
        .unwrap();
    (c.evidence.mu, c.evidence.sigma)
}

#[test]
fn command_on_json_lines_and_on_a_step_log() {
    let header = LogHeader {
        version: LOG_VERSION,
        numerics: cgpi_core::NUMERICS_VERSION,
        dims: FirmwareAdapter::DIMS,
        config: Config::default(),
        initial_state: Vec::new(),
        writer: String::new(),
    };
    let mut jsonl = serde_json::to_string(&header).unwrap() + "\n";
    for (i, s) in steps().iter().enumerate() {
        jsonl += &serde_json::to_string(&Numbered { step: i, record: s }).unwrap();
        jsonl += "\n";
    }
    let json_path = tmp("steps.jsonl");
    std::fs::write(&json_path, &jsonl).unwrap();
    let log_path = tmp("steps.cgpilog");
    let o = cgpi(&[
        "import",
        json_path.to_str().unwrap(),
        "-o",
        log_path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    for path in [&json_path, &log_path] {
        let o = cgpi(&["evidence-stats", path.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out = String::from_utf8(o.stdout).unwrap();
        assert!(
            out.contains("[evidence]\nmu = [2.0, 1.0, 1.0, -2.0]\nsigma = [1.0, 1.0, 1.0, 1.0]\n")
        );
        assert!(
            out.contains(
                "# 2 samples: the grounded evidence of 2 executed moves; 1 STOP steps not counted."
            ),
            "{out}"
        );
        assert_eq!(parsed(&out), (GROUNDED_MU, GROUNDED_SIGMA));

        let o = cgpi(&["evidence-stats", "--samples", "all", path.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (mu, sigma) = parsed(&String::from_utf8(o.stdout).unwrap());
        let want = all_by_hand();
        assert!(
            close(mu, want.0) && close(sigma, want.1),
            "{mu:?} {sigma:?}"
        );
    }

    // A header line is optional in JSON lines.
    let bare: String = jsonl.lines().skip(1).map(|l| format!("{l}\n")).collect();
    std::fs::write(&json_path, bare).unwrap();
    let o = cgpi(&["evidence-stats", json_path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        parsed(&String::from_utf8(o.stdout).unwrap()),
        (GROUNDED_MU, GROUNDED_SIGMA)
    );

    // Nothing to count: exit status 2 and a reason.
    let stop_only = serde_json::to_string(&Numbered {
        step: 0,
        record: &steps()[2],
    })
    .unwrap();
    std::fs::write(&json_path, stop_only + "\n").unwrap();
    let o = cgpi(&["evidence-stats", json_path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no executed move"));
    let _ = std::fs::remove_dir_all(json_path.parent().unwrap());
}
