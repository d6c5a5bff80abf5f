//! `cgpi export LOG --mcap OUT.mcap`, read back with the `mcap` crate's
//! reader and compared, value by value, with the JSON lines `cgpi export`
//! writes for the same log (the channels, times and counts are those of
//! `cgpi_cli::mcap_export`'s documentation, recomputed here from the JSON
//! lines). The Python side (`cgpi-py/tests/test_mcap_export.py`) does the
//! same with the independent Python reader.

use cgpi_host::engine::Engine as _;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::Command;

use cgpi_core::{Adapter, Candidate, Config, Outcome};
use cgpi_host::engine::Recorder;
use serde_json::{json, Map, Value};

fn cgpi(args: &[&str]) -> std::process::Output {
    let o = Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "cgpi {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn tmp(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-mcap-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Without the `null` entries of objects, at any depth (MCAP leaves them out).
fn no_nulls(v: &Value) -> Value {
    match v {
        Value::Object(m) => Value::Object(
            m.iter()
                .filter(|(_, v)| !v.is_null())
                .map(|(k, v)| (k.clone(), no_nulls(v)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(no_nulls).collect()),
        other => other.clone(),
    }
}

/// `{step, episode}` and the non-null `keys` of `line`.
fn part(line: &Value, step: usize, episode: u64, keys: &[&str]) -> Value {
    let mut m = Map::new();
    m.insert("step".into(), json!(step));
    m.insert("episode".into(), json!(episode));
    for k in keys {
        if let Some(v) = line.get(*k).filter(|v| !v.is_null()) {
            m.insert((*k).into(), no_nulls(v));
        }
    }
    Value::Object(m)
}

/// The messages the documentation promises for the JSON lines of a log:
/// (topic, log time, sequence, body), in file order.
fn expected(lines: &[Value]) -> Vec<(String, u64, u32, Value)> {
    let header = &lines[0];
    let mut out = Vec::new();
    let mut episodes = 0u64;
    let mut counts = BTreeMap::<&str, u64>::new();
    let mut skipped: BTreeMap<String, u64> = ["disabled", "weak_credit", "drifted"]
        .map(|k| (k.to_string(), 0))
        .into();
    let mut rolled: BTreeMap<String, u64> =
        ["non_finite", "warmup", "verification", "candidate_kl"]
            .map(|k| (k.to_string(), 0))
            .into();
    for (i, line) in lines[1..].iter().enumerate() {
        assert_eq!(line["step"], json!(i));
        let t = i as u64 * 100_000_000;
        let seq = i as u32;
        if line["begin_episode"] == json!(true) {
            episodes += 1;
            out.push((
                "/cgpi/episode".into(),
                t,
                seq,
                json!({"step": i, "episode": episodes}),
            ));
        }
        out.push((
            "/cgpi/decision".into(),
            t,
            seq,
            part(
                line,
                i,
                episodes,
                &["begin_episode", "candidates", "scores"],
            ),
        ));
        out.push((
            "/cgpi/update".into(),
            t + 50_000_000,
            seq,
            part(line, i, episodes, &["action", "grounded", "report"]),
        ));
        if !line["oracle"].is_null() {
            out.push((
                "/cgpi/oracle".into(),
                t + 50_000_000,
                seq,
                part(
                    &line["oracle"],
                    i,
                    episodes,
                    &["progress", "distance_to_goal"],
                ),
            ));
        }
        *counts.entry("decisions").or_default() += 1;
        let r = &line["report"];
        if !r.is_null() {
            *counts.entry("observations").or_default() += 1;
            let reason = r["reason"].as_str().unwrap_or("").to_string();
            match r["outcome"].as_str().unwrap() {
                "retained" => {
                    *counts.entry("proposals").or_default() += 1;
                    *counts.entry("retained").or_default() += 1;
                }
                "rolled_back" => {
                    *counts.entry("proposals").or_default() += 1;
                    *rolled.get_mut(&reason).unwrap() += 1;
                }
                "skipped" => *skipped.get_mut(&reason).unwrap() += 1,
                other => panic!("outcome {other}"),
            }
            if r["inserted"] == json!(true) {
                *counts.entry("inserted").or_default() += 1;
            }
            // Health: every candidate saturated; a retain that moved nothing.
            if r["saturated"] == json!(line["candidates"].as_array().unwrap().len()) {
                *counts.entry("saturated_steps").or_default() += 1;
            }
            if r["no_op"] == json!(true) {
                *counts.entry("no_op_retains").or_default() += 1;
            }
        }
        let c = |k: &str| counts.get(k).copied().unwrap_or(0);
        out.push((
            "/cgpi/counters".into(),
            t + 50_000_000,
            seq,
            json!({
                "step": i, "episode": episodes, "episodes_begun": episodes,
                "decisions": c("decisions"), "observations": c("observations"),
                "proposals": c("proposals"), "retained": c("retained"), "inserted": c("inserted"),
                "saturated_steps": c("saturated_steps"), "no_op_retains": c("no_op_retains"),
                "skipped": skipped, "rolled_back": rolled,
            }),
        ));
    }
    if header["episode_begun_after_last_step"] == json!(true) {
        let n = lines.len() - 1;
        out.push((
            "/cgpi/episode".into(),
            n as u64 * 100_000_000,
            n as u32,
            json!({"step": n, "episode": episodes + 1}),
        ));
    }
    out
}

/// Exports `log` both ways and compares every message and the header.
fn round_trip(log: &Path, dir: &Path) -> Vec<(String, u64, u32, Value)> {
    let jsonl = dir.join("log.jsonl");
    let mcap_path = dir.join("log.mcap");
    cgpi(&["export", s(log), "-o", s(&jsonl)]);
    let o = cgpi(&["export", s(log), "--mcap", s(&mcap_path)]);
    assert!(o.stdout.is_empty(), "--mcap prints nothing on stdout");
    let lines: Vec<Value> = std::fs::read_to_string(&jsonl)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let bytes = std::fs::read(&mcap_path).unwrap();

    let mut got = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let body: Value = serde_json::from_slice(&m.data).unwrap();
        assert_eq!(m.publish_time, m.log_time);
        got.push((m.channel.topic.clone(), m.log_time, m.sequence, body));
    }
    let want = expected(&lines);
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(g, w);
    }

    // Schemas: a JSON Schema object per channel, named after its topic,
    // whose required properties every message has and which names every
    // property a message has.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let mut topics: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            "/cgpi/counters",
            "/cgpi/decision",
            "/cgpi/episode",
            "/cgpi/oracle",
            "/cgpi/update"
        ]
    );
    for c in summary.channels.values() {
        let schema = c.schema.as_ref().unwrap();
        let doc: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(
            doc["$schema"],
            json!("https://json-schema.org/draft/2020-12/schema")
        );
        assert_eq!(doc["type"], json!("object"));
        assert_eq!(doc["title"], json!(schema.name));
        for (_, _, _, body) in got.iter().filter(|m| m.0 == c.topic) {
            for k in doc["required"].as_array().unwrap() {
                assert!(body.get(k.as_str().unwrap()).is_some(), "{k} in {body}");
            }
            for k in body.as_object().unwrap().keys() {
                assert!(
                    doc["properties"].get(k).is_some(),
                    "{}: {k} not in the schema",
                    c.topic
                );
            }
        }
    }
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, want.len() as u64);

    // The header: one metadata record, each value the JSON of a field.
    assert_eq!(summary.metadata_indexes.len(), 1);
    let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(meta.name, "cgpi-step-log");
    let header: Map<String, Value> = meta
        .metadata
        .iter()
        .map(|(k, v)| (k.clone(), serde_json::from_str(v).unwrap()))
        .collect();
    assert_eq!(Value::Object(header), lines[0]);

    // Deterministic: the same log gives the same bytes.
    let again = dir.join("again.mcap");
    cgpi(&["export", s(log), "--mcap", s(&again)]);
    assert_eq!(std::fs::read(&again).unwrap(), bytes);
    got
}

#[test]
fn a_demo_log_round_trips_through_mcap() {
    let dir = tmp("demo");
    cgpi(&["demo", "--episodes", "4", "--out", s(&dir.join("demo"))]);
    let got = round_trip(&dir.join("demo").join("cgpi.steplog"), &dir);
    let count = |t: &str| got.iter().filter(|m| m.0 == t).count();
    assert_eq!(count("/cgpi/episode"), 4);
    assert!(count("/cgpi/oracle") > 0);
}

/// A log without oracle fields whose last episode is begun after its last
/// step, with a STOP (no grounded evidence) in it.
#[test]
fn a_trailing_episode_and_absent_fields_round_trip() {
    let dir = tmp("trailing");
    let path = dir.join("small.cgpilog");
    small_log(&path);
    let got = round_trip(&path, &dir);
    let episodes: Vec<&Value> = got
        .iter()
        .filter(|m| m.0 == "/cgpi/episode")
        .map(|m| &m.3)
        .collect();
    assert_eq!(
        episodes,
        [
            &json!({"step": 0, "episode": 1}),
            &json!({"step": 7, "episode": 2})
        ]
    );
    let last_update = got.iter().rfind(|m| m.0 == "/cgpi/update").unwrap();
    assert!(last_update.3.get("grounded").is_none(), "STOP: no grounded");
    assert!(!got.iter().any(|m| m.0 == "/cgpi/oracle"));
}

/// Non-finite outputs (put into the JSON lines and imported) are the JSON
/// export's strings in MCAP too.
#[test]
fn non_finite_values_are_the_json_exports_strings() {
    let dir = tmp("nonfinite");
    let path = dir.join("small.cgpilog");
    small_log(&path);
    let o = cgpi(&["export", s(&path)]);
    let mut lines: Vec<Value> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    lines[3]["report"]["delta"] = json!("NaN");
    lines[3]["scores"]["drift"] = json!("-inf");
    lines[4]["report"]["credit"] = json!("inf");
    let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
    std::fs::write(dir.join("edited.jsonl"), text).unwrap();
    let edited = dir.join("edited.cgpilog");
    cgpi(&["import", s(&dir.join("edited.jsonl")), "-o", s(&edited)]);
    let got = round_trip(&edited, &dir);
    let at = |topic: &str, step: u64| {
        &got.iter()
            .find(|m| m.0 == topic && m.3["step"] == json!(step))
            .unwrap()
            .3
    };
    assert_eq!(at("/cgpi/update", 2)["report"]["delta"], json!("NaN"));
    assert_eq!(at("/cgpi/decision", 2)["scores"]["drift"], json!("-inf"));
    assert_eq!(at("/cgpi/update", 3)["report"]["credit"], json!("inf"));
}

/// Seven steps of the firmware profile, the last a STOP, and an episode
/// begun after them; no oracle fields.
fn small_log(path: &Path) {
    let mut rec = Recorder::new(
        Adapter::<8, 8, 8, 32>::new(Config::default()).unwrap(),
        Some(BufWriter::new(std::fs::File::create(path).unwrap())),
        "mcap test",
    )
    .unwrap();
    rec.begin_episode().unwrap();
    for i in 0..7 {
        let c = [
            Candidate::movement(0.3 * i as f32, [0.25; 8], [0.5, 0.0, -0.5, 0.25]),
            Candidate::stop(-0.5, [0.0; 8], [0.75, 0.5, 0.5, 0.0]),
        ];
        rec.decide(&c).unwrap();
        let outcome = if i == 6 {
            Outcome::stopped(1)
        } else {
            Outcome::moved(0, [0.5 + 0.1 * i as f32, 0.0, -0.5, 0.25])
        };
        rec.observe(&outcome).unwrap();
    }
    rec.begin_episode().unwrap();
}
