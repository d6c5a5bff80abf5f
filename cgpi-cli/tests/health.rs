//! Health diagnostics end to end (issue 21, `docs/METHOD.md` §6): a step
//! log of an adapter driven into saturation is flagged by `cgpi inspect`
//! (text and JSON), by `cgpi report` (a banner, in headless Chromium's
//! DOM) and in `cgpi export --mcap`'s counters; a healthy demo log is not. The log is recorded in process, so the
//! counters the adapter kept are compared with what the tools read back.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use cgpi_core::profile::FirmwareAdapter;
use cgpi_core::{Ablation, Candidate, Config, Counters, Optimizer, Outcome};
use cgpi_log::{LogCandidate, LogHeader, LogScores, LogWriter, StepRecord, LOG_VERSION};

/// Saturated from the second step on (the first is at `phi0`, `r = 0`).
const STEPS: usize = 56;

fn cgpi(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(args)
        .output()
        .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-health-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A learning rate far too large, every candidate retained (DirectCommit),
/// no drift gate: the residuals run to `±alpha` within a few updates.
fn saturating_config() -> Config {
    Config {
        alpha: 1.0,
        delta_a: 0.0,
        delta_kl: 1.0e9,
        lambda_kl: 0.0,
        optimizer: Optimizer::Sgd { lr: 30.0 },
        warmup: 0,
        ablation: Ablation {
            verification: false,
            candidate_kl: false,
            ..Ablation::FULL
        },
        ..Config::default()
    }
}

/// Two moves with opposite features; the executed one always finds far
/// more support than it promised (strong one-signed credit).
fn step() -> [Candidate<8>; 2] {
    let mut f = [0.0f32; 8];
    f[0] = 1.0;
    let g = f.map(|x| -x);
    [
        Candidate::movement(0.0, f, [0.0; 4]),
        Candidate::movement(0.0, g, [0.0; 4]),
    ]
}

fn blob(a: &FirmwareAdapter) -> Vec<u8> {
    let mut buf = vec![0u8; a.state_len()];
    let n = a.export_state(&mut buf).unwrap().len();
    buf.truncate(n);
    buf
}

/// Records `STEPS` saturating steps into `path`; the adapter's counters.
fn saturated_log(path: &Path) -> Counters {
    let mut a = FirmwareAdapter::new(saturating_config()).unwrap();
    let header = LogHeader {
        version: LOG_VERSION,
        numerics: cgpi_core::NUMERICS_VERSION,
        dims: FirmwareAdapter::DIMS,
        config: saturating_config(),
        initial_state: blob(&a),
        writer: "cgpi-cli health test".into(),
    };
    let mut w = LogWriter::new(Vec::new(), &header).unwrap();
    for i in 0..STEPS {
        if i == 0 {
            a.begin_episode();
        }
        let s = step();
        let scores = a.decide(&s).unwrap();
        let outcome = Outcome::moved(0, [3.0; 4]);
        let report = a.observe(&outcome).unwrap();
        // The UpdateReport: both residuals saturated and the retain a no-op
        // from the second step on; at `phi0` (`r = 0`) neither.
        assert_eq!(
            (report.saturated, report.no_op),
            if i == 0 { (0, false) } else { (2, true) },
            "step {i}"
        );
        w.step(&StepRecord {
            begin_episode: i == 0,
            candidates: s.iter().map(LogCandidate::from_core).collect(),
            outcome,
            scores: Some(LogScores::from_core(&scores)),
            report: Some(report),
            oracle: None,
        })
        .unwrap();
    }
    std::fs::write(path, w.into_inner()).unwrap();
    *a.counters()
}

fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout.clone()).unwrap()
}

#[test]
fn a_saturated_run_is_flagged_by_the_counters_inspect_and_the_report() {
    let base = tmp("saturated");
    let log = base.join("saturated.cgpilog");
    let counters = saturated_log(&log);
    // The counters: every step but the first saturated, its retain a no-op.
    assert_eq!(counters.retained, STEPS as u32, "{counters:?}");
    assert_eq!(counters.saturated_steps, STEPS as u32 - 1, "{counters:?}");
    assert_eq!(counters.no_op_retains, STEPS as u32 - 1, "{counters:?}");

    // `cgpi inspect`, text: the health line and the flag.
    let text = ok(&cgpi(&["inspect", log.to_str().unwrap()]));
    assert!(
        text.contains(&format!(
            "health: saturated steps {}, no-op retains {} of {} retained, last 50 steps 100.0% saturated",
            counters.saturated_steps, counters.no_op_retains, counters.retained
        )),
        "{text}"
    );
    assert!(
        text.contains("SATURATED: at least 50% of the last 50 steps"),
        "{text}"
    );
    // And JSON.
    let json: serde_json::Value =
        serde_json::from_str(&ok(&cgpi(&["inspect", log.to_str().unwrap(), "--json"]))).unwrap();
    let s = &json["summary"];
    assert_eq!(s["saturated_steps"], u64::from(counters.saturated_steps));
    assert_eq!(s["no_op_retains"], u64::from(counters.no_op_retains));
    assert_eq!(s["recent_saturated_share"], 1.0);
    assert_eq!(s["saturated_run"], true);

    // `cgpi report`: the banner, as Chromium renders the page.
    let out = base.join("report");
    ok(&cgpi(&[
        "report",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    let dom = common::chromium_dom(&base, &out.join("index.html"));
    assert!(dom.contains("id=\"saturation-flag\""), "no banner");
    assert!(dom.contains("Saturated run."), "no banner text");
    assert!(
        dom.contains("100% of the last 50 steps were saturated"),
        "{dom}"
    );
    assert!(dom.contains("id=\"metric-sat\"") && dom.contains("id=\"metric-noop\""));

    // `cgpi export --mcap`: the last `/cgpi/counters` message holds the
    // adapter's health counts.
    let mcap = base.join("saturated.mcap");
    ok(&cgpi(&[
        "export",
        log.to_str().unwrap(),
        "--mcap",
        mcap.to_str().unwrap(),
    ]));
    let bytes = std::fs::read(&mcap).unwrap();
    let last = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/cgpi/counters")
        .last()
        .expect("a counters message");
    let last: serde_json::Value = serde_json::from_slice(&last.data).unwrap();
    assert_eq!(last["saturated_steps"], u64::from(counters.saturated_steps));
    assert_eq!(last["no_op_retains"], u64::from(counters.no_op_retains));
    assert_eq!(last["retained"], u64::from(counters.retained));
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn a_healthy_demo_run_is_not_flagged() {
    let base = tmp("healthy");
    let o = cgpi(&[
        "demo",
        "--episodes",
        "4",
        "--out",
        base.join("demo").to_str().unwrap(),
    ]);
    ok(&o);
    let log = base.join("demo").join("cgpi.steplog");
    let text = ok(&cgpi(&["inspect", log.to_str().unwrap()]));
    assert!(text.contains("health: saturated steps 0,"), "{text}");
    assert!(!text.contains("SATURATED"), "{text}");
    let out = base.join("report");
    ok(&cgpi(&[
        "report",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(!page.contains("saturation-flag"));
    assert!(page.contains("id=\"metric-sat\""));
    let _ = std::fs::remove_dir_all(&base);
}
