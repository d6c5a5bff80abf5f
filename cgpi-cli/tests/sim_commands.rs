//! The simulator's commands (`cgpi demo`, `cgpi eval`) produce what they
//! promise: tables, JSON, plots and a replayable step log.

use std::process::Command;

fn cgpi(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn demo_writes_a_replayable_log_a_summary_and_plots() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-demo-test-{}", std::process::id()));
    let o = cgpi(&[
        "demo",
        "--episodes",
        "30",
        "--seed",
        "3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("| frozen |") && out.contains("| cgpi |"),
        "{out}"
    );
    // The paper's CPC and WUR of CGPI's signal beside the measured ones.
    assert!(
        out.contains("CPC paper") && out.contains("| 0.572 |") && out.contains("| 15.4 |"),
        "{out}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["rows"].as_array().unwrap().len(), 2);
    for svg in ["running_success.svg", "credit_vs_progress.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(
            text.starts_with("<svg") && text.trim_end().ends_with("</svg>"),
            "{svg}"
        );
    }
    let log = dir.join("cgpi.steplog");
    let r = cgpi(&["replay", log.to_str().unwrap(), "--check"]);
    assert!(
        r.status.success(),
        "{}{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(String::from_utf8_lossy(&r.stdout).contains("identical"));
    // The log carries oracle progress, so the replay can report CPC.
    assert!(String::from_utf8_lossy(&r.stdout).contains("CPC "));
}

#[test]
fn eval_runs_on_matterport_format_files_and_reports_json() {
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../cgpi-sim/tests/data/world");
    let episodes = format!("{data}/tiny_r2r.json");
    let o = cgpi(&[
        "eval",
        "--connectivity",
        data,
        "--episodes",
        &episodes,
        "--seeds",
        "1,2",
        "--methods",
        "frozen,cgpi",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(
        rows.iter()
            .map(|r| r["method"].as_str().unwrap())
            .collect::<Vec<_>>(),
        ["frozen", "cgpi"]
    );
    assert_eq!(rows[0]["seeds"].as_array().unwrap().len(), 2);
    let bad = cgpi(&["eval", "--methods", "cgpi,nonsense"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("nonsense"));
}

#[test]
fn a_zero_episode_count_is_an_error_not_a_panic() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-demo-empty-{}", std::process::id()));
    for args in [
        vec!["demo", "--episodes", "0", "--out", dir.to_str().unwrap()],
        vec!["eval", "--count", "0"],
        vec!["sweep", "--episodes", "0"],
        vec!["tune", "--episodes", "0"],
    ] {
        let o = cgpi(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        // The command line refuses a zero count before any suite is built
        // (`cgpi_sim`'s `EmptySuite` error is the library's own guard).
        assert!(err.contains("must be at least 1"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn calibrate_reports_targets_measurements_and_parameters() {
    let o = cgpi(&[
        "calibrate",
        "--episodes",
        "12",
        "--seeds",
        "101,102",
        "--report-seeds",
        "1,2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["params"]["premises"], "oriented");
    // "before": the start of the fit, written down before it.
    assert_eq!(v["start"]["premises"], "oriented");
    assert_eq!(v["start"]["unseen_level"], 0.0);
    let targets: Vec<&str> = v["targets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["key"].as_str().unwrap())
        .collect();
    assert!(targets.contains(&"frozen_seen_sr") && targets.contains(&"cpc_grounded_evidence"));
    assert!(
        targets.contains(&"wur_absolute_hypothesis") && targets.contains(&"wur_grounded_evidence")
    );
    let sections = v["sections"].as_array().unwrap();
    // Tuning on generated houses, report on generated houses (no --mp3d).
    assert_eq!(sections.len(), 2);
    assert_eq!(sections[0]["role"], "tuning");
    assert_eq!(sections[0]["seeds"], serde_json::json!([101, 102]));
    for s in sections {
        for which in ["measured_before", "measured"] {
            let keys: Vec<&str> = s[which]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m["key"].as_str().unwrap())
                .collect();
            for k in targets.iter().chain(&["cpc_cgpi", "cgpi_unseen_sr"]) {
                assert!(keys.contains(k), "{k} missing from {which} {keys:?}");
            }
        }
    }
    // The previous default is reported by name; original has no calibration.
    let c = cgpi(&[
        "calibrate",
        "--world",
        "calibrated",
        "--episodes",
        "6",
        "--seeds",
        "101",
        "--report-seeds",
        "1",
        "--json",
    ]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let v: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap();
    assert_eq!(v["params"]["premises"], "calibrated");
    let o = cgpi(&["calibrate", "--premises", "original", "--episodes", "6"]);
    assert_eq!(o.status.code(), Some(2));
    // The earlier premises stay runnable by name.
    let e = cgpi(&[
        "eval",
        "--world",
        "original",
        "--count",
        "6",
        "--seeds",
        "1",
        "--methods",
        "frozen",
    ]);
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    assert!(String::from_utf8_lossy(&e.stdout).contains("world original"));
    let bad = cgpi(&["eval", "--world", "nonsense"]);
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn map_writes_a_figure_and_every_cell() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-map-test-{}", std::process::id()));
    let o = cgpi(&[
        "map",
        "--premises",
        "oriented",
        "--episodes",
        "8",
        "--seeds",
        "1,2",
        "--shares",
        "0,1",
        "--levels",
        "0,0.5,1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for want in [
        "CPC of CGPI's signal",
        "SR(CGPI) - SR(frozen)",
        "C: CGPI (paper CPC 0.572",
    ] {
        assert!(out.contains(want), "{want:?} missing from {out}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("map.json")).unwrap()).unwrap();
    let cells = v["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 6);
    assert_eq!(cells[5]["hypothesis_share"], 1.0);
    assert_eq!(cells[5]["nuisance"], 1.0);
    assert_eq!(v["paper"]["cgpi"]["cpc"], 0.572);
    let svg = std::fs::read_to_string(dir.join("map.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    let bad = cgpi(&["map", "--episodes", "0"]);
    assert_eq!(bad.status.code(), Some(2));
}
