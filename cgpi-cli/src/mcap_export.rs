//! `cgpi export LOG --mcap OUT.mcap`: a step log as an MCAP file that the
//! robotics tools open (Foxglove: File > Open local file), with one channel
//! per kind of message, JSON messages and a JSON Schema per channel.
//!
//! Owns: the channels, their schemas and the log times. Must not touch: the
//! values. Every message is cut out of the step's JSON export
//! ([`Numbered`], the objects `cgpi export` writes as JSON
//! lines), so MCAP and JSON cannot disagree: the same keys, the same exact
//! numbers (an `f32` as the shortest decimal of its `f64`, non-finite values
//! as the strings `"NaN"`, `"inf"`, `"-inf"`), except that a JSON `null`
//! (an absent output, reason or oracle field) is left out of the message.
//!
//! # Channels
//!
//! Message encoding `json`, schema encoding `jsonschema` (draft 2020-12;
//! every property has one `type`, which is what Foxglove's reader takes). A
//! float property is `"type": "number"`: a non-finite value (a string, as in
//! the JSON export) is outside the schema, and said so in its description.
//! Every message carries `step` (the index in the log) and `episode` (the
//! episodes begun at or before this step: 0 while a log that starts inside
//! an episode is still in it).
//!
//! | topic | schema | when | fields besides `step`, `episode` |
//! |---|---|---|---|
//! | `/cgpi/episode` | `cgpi.Episode` | a step that begins an episode; once more after the last step if an episode was begun there | — |
//! | `/cgpi/decision` | `cgpi.Decision` | every step | `begin_episode`, `candidates`, `scores` (absent without outputs) |
//! | `/cgpi/update` | `cgpi.Update` | every step | `action`, `grounded` (absent after STOP), `report` (absent without outputs) |
//! | `/cgpi/oracle` | `cgpi.Oracle` | steps with oracle fields | `progress`, `distance_to_goal` |
//! | `/cgpi/counters` | `cgpi.Counters` | every step | running counts from the log's first step: `episodes_begun`, `decisions`, `observations` (steps with a report), `proposals`, `retained`, `inserted`, `skipped` and `rolled_back` by reason (snake-case keys, as the JSON reasons), and the health counts `saturated_steps` (reports whose `saturated` equals the step's candidates) and `no_op_retains` (reports with `no_op`), as the core's `Counters` |
//!
//! The log's header is the file's metadata record `cgpi-step-log`: one key
//! per field of the JSON header line (`format`, `version`, `dims`, `config`,
//! `initial_state`, `writer`, and `episode_begun_after_last_step` when set),
//! each value that field's JSON text.
//!
//! # Time
//!
//! A log has no clock, so its times are made from the step index `i`
//! ([`STEP_NS`] apart, from 0 = 1970-01-01 in the tools): log time and
//! publish time are `i * STEP_NS` for the step's episode and decision
//! messages, and `i * STEP_NS + OBSERVE_NS` for its update, oracle and
//! counters (the observation follows the decision); the episode begun after
//! the last step is at `len * STEP_NS`. The sequence number is `i` (modulo
//! 2^32). The file is written without compression, so that any reader opens
//! it; the same log gives the same bytes.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use cgpi_core::{RollbackReason, SkipReason};
use serde_json::{json, Map, Value};

use cgpi_log::json::{snake_name, HeaderLine, Numbered};
use cgpi_log::summary::Summary;
use cgpi_log::{StepLog, StepRecord};

/// Nanoseconds between the log times of two steps (0.1 s: 10 steps a second).
pub const STEP_NS: u64 = 100_000_000;
/// Offset of a step's update, oracle and counters messages after its decision.
pub const OBSERVE_NS: u64 = 50_000_000;

/// Episode starts.
pub const EPISODE: &str = "/cgpi/episode";
/// Candidates and adapted scores.
pub const DECISION: &str = "/cgpi/decision";
/// Executed action, grounded evidence and the update report.
pub const UPDATE: &str = "/cgpi/update";
/// Oracle fields.
pub const ORACLE: &str = "/cgpi/oracle";
/// Running counts.
pub const COUNTERS: &str = "/cgpi/counters";

/// The topics in the order their channels are written.
pub const TOPICS: [&str; 5] = [EPISODE, DECISION, UPDATE, ORACLE, COUNTERS];

/// Name of the metadata record that holds the log's header.
pub const HEADER_METADATA: &str = "cgpi-step-log";

/// One message: its topic, log time, sequence number and JSON body.
#[derive(Clone, Debug, PartialEq)]
pub struct McapMessage {
    pub topic: &'static str,
    pub log_time: u64,
    pub sequence: u32,
    pub body: Value,
}

/// The schema name of a topic (`cgpi.Decision` for `/cgpi/decision`).
pub fn schema_name(topic: &str) -> String {
    let base = topic.trim_start_matches("/cgpi/");
    let mut name = String::from("cgpi.");
    let mut chars = base.chars();
    if let Some(c) = chars.next() {
        name.extend(c.to_uppercase());
    }
    name.extend(chars);
    name
}

/// `x` without the entries of its objects (at any depth) whose value is
/// `null`.
fn without_nulls(x: Value) -> Value {
    match x {
        Value::Object(m) => Value::Object(
            m.into_iter()
                .filter(|(_, v)| !v.is_null())
                .map(|(k, v)| (k, without_nulls(v)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.into_iter().map(without_nulls).collect()),
        other => other,
    }
}

/// The snake-case reason names, in the order of the core's counters.
fn rollback_names() -> Vec<String> {
    RollbackReason::ALL.iter().map(snake_name).collect()
}

const SKIPS: [SkipReason; 3] = [
    SkipReason::Disabled,
    SkipReason::WeakCredit,
    SkipReason::Drifted,
];

fn skip_names() -> Vec<String> {
    SKIPS.iter().map(snake_name).collect()
}

/// Running counts: the outcomes and the health counts are
/// [`Summary`](cgpi_log::summary::Summary)'s (the rules of `cgpi inspect`
/// and of the core's `Counters`); the rest are the log's own.
#[derive(Default)]
struct Counts {
    episodes: u64,
    decisions: u64,
    inserted: u64,
    summary: Summary,
}

impl Counts {
    /// Counts one step.
    fn add(&mut self, record: &StepRecord) {
        self.decisions += 1;
        if let Some(r) = &record.report {
            self.summary.add(r, None, record.candidates.len());
            self.inserted += u64::from(r.inserted);
        }
    }

    fn body(&self, step: usize, episode: u64) -> Value {
        let s = &self.summary;
        let skipped: BTreeMap<String, u64> = SKIPS
            .iter()
            .map(|r| (snake_name(r), s.skipped[r.index()]))
            .collect();
        let rolled_back: BTreeMap<String, u64> = RollbackReason::ALL
            .iter()
            .map(|r| (snake_name(r), s.rolled_back[r.index()]))
            .collect();
        json!({
            "step": step,
            "episode": episode,
            "episodes_begun": self.episodes,
            "decisions": self.decisions,
            "observations": s.steps,
            "proposals": s.proposals,
            "retained": s.retained,
            "inserted": self.inserted,
            "saturated_steps": s.saturated_steps,
            "no_op_retains": s.no_op_retains,
            "skipped": skipped,
            "rolled_back": rolled_back,
        })
    }
}

/// Moves `keys` of `from` (those present and not null) into a new object
/// that starts with `step` and `episode`.
fn pick(from: &mut Map<String, Value>, step: usize, episode: u64, keys: &[&str]) -> Value {
    let mut m = Map::new();
    m.insert("step".into(), json!(step));
    m.insert("episode".into(), json!(episode));
    for k in keys {
        if let Some(v) = from.remove(*k) {
            if !v.is_null() {
                m.insert((*k).into(), without_nulls(v));
            }
        }
    }
    Value::Object(m)
}

/// `x` as `cgpi export` writes it, read back: the JSON text, so that every
/// number is the export's decimal (an `f32` the JSON forms do not write
/// through [`cgpi_core::text::exact_f32`], like the configuration's, is its shortest
/// `f32` decimal there, not its `f64`).
fn as_exported<T: serde::Serialize>(x: &T) -> Result<Value, String> {
    let text = serde_json::to_string(x).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| e.to_string())
}

/// Every message of the log, in the order they are written.
pub fn messages(log: &StepLog) -> Result<Vec<McapMessage>, String> {
    let mut out = Vec::new();
    let mut counts = Counts::default();
    for (i, record) in log.steps.iter().enumerate() {
        let at = (i as u64).wrapping_mul(STEP_NS);
        let seq = i as u32;
        let msg = |topic, log_time, body| McapMessage {
            topic,
            log_time,
            sequence: seq,
            body,
        };
        let Value::Object(mut step) = as_exported(&Numbered { step: i, record })? else {
            return Err(format!("step {i}: the JSON export is not an object"));
        };
        let begins = step.get("begin_episode").and_then(Value::as_bool) == Some(true);
        counts.episodes += u64::from(begins);
        let episode = counts.episodes;
        if begins {
            out.push(msg(EPISODE, at, json!({"step": i, "episode": episode})));
        }
        counts.add(record);
        let oracle = step.remove("oracle").filter(|o| !o.is_null());
        let decision = pick(
            &mut step,
            i,
            episode,
            &["begin_episode", "candidates", "scores"],
        );
        out.push(msg(DECISION, at, decision));
        let update = pick(&mut step, i, episode, &["action", "grounded", "report"]);
        out.push(msg(UPDATE, at + OBSERVE_NS, update));
        if let Some(Value::Object(mut o)) = oracle {
            let body = pick(&mut o, i, episode, &["progress", "distance_to_goal"]);
            out.push(msg(ORACLE, at + OBSERVE_NS, body));
        }
        out.push(msg(COUNTERS, at + OBSERVE_NS, counts.body(i, episode)));
    }
    if log.episode_begun {
        let i = log.steps.len();
        out.push(McapMessage {
            topic: EPISODE,
            log_time: (i as u64).wrapping_mul(STEP_NS),
            sequence: i as u32,
            body: json!({"step": i, "episode": counts.episodes + 1}),
        });
    }
    Ok(out)
}

/// The header's JSON form (the first line of `cgpi export`) as metadata:
/// one key per field, each value its JSON text.
pub fn header_metadata(log: &StepLog) -> Result<BTreeMap<String, String>, String> {
    let header = as_exported(&HeaderLine::of_log(log))?;
    let Value::Object(fields) = header else {
        return Err("the JSON header is not an object".into());
    };
    Ok(fields
        .into_iter()
        .map(|(k, v)| (k, v.to_string()))
        .collect())
}

// ---------------------------------------------------------------- schemas

const F32: &str = "an f32, exactly (the shortest decimal of its f64); a non-finite value is \
                   the string \"NaN\", \"inf\" or \"-inf\" as in the JSON export, outside this schema";

fn number(description: &str) -> Value {
    json!({"type": "number", "description": format!("{description}: {F32}")})
}

fn integer(description: &str) -> Value {
    json!({"type": "integer", "minimum": 0, "description": description})
}

fn numbers(description: &str, len: Option<usize>) -> Value {
    let mut v = json!({"type": "array", "items": {"type": "number"}, "description": format!("{description}: each {F32}")});
    if let Some(n) = len {
        v["minItems"] = json!(n);
        v["maxItems"] = json!(n);
    }
    v
}

/// An object schema; `required` names the properties every message has.
fn object(description: &str, properties: Vec<(&str, Value)>, required: &[&str]) -> Value {
    json!({
        "type": "object",
        "description": description,
        "properties": properties.into_iter().map(|(k, v)| (k.to_string(), v)).collect::<Map<_, _>>(),
        "required": required,
        "additionalProperties": false,
    })
}

fn counts_by(names: Vec<String>, description: &str) -> Value {
    let required: Vec<&str> = names.iter().map(String::as_str).collect();
    object(
        description,
        names
            .iter()
            .map(|n| (n.as_str(), integer(n)))
            .collect::<Vec<_>>(),
        &required,
    )
}

/// The JSON Schema of a topic's messages.
pub fn schema(topic: &str) -> Option<Value> {
    let step = || integer("index of the step in the log");
    let episode = || integer("episodes begun at or before this step");
    let evidence = |what: &str| {
        numbers(
            &format!("{what}: Goal, Progress, Grounding, Risk (docs/METHOD.md §2.1)"),
            Some(4),
        )
    };
    let body = match topic {
        EPISODE => object(
            "An episode begins (before the step's decision).",
            vec![("step", step()), ("episode", episode())],
            &["step", "episode"],
        ),
        DECISION => {
            let candidate = object(
                "One candidate",
                vec![
                    ("kind", json!({"type": "string", "enum": ["move", "stop"]})),
                    ("z0", number("base logit of the frozen backbone")),
                    ("features", numbers("reranker features", None)),
                    (
                        "evidence",
                        evidence("pre-action hypothesis (move) or completion evidence (STOP)"),
                    ),
                ],
                &["kind", "z0", "features", "evidence"],
            );
            let scores = object(
                "Adapted scores (docs/METHOD.md §1.3)",
                vec![
                    ("logits", numbers("adapted logits", None)),
                    ("probs", numbers("adapted probabilities", None)),
                    ("drift", number("drift D of the retained policy")),
                ],
                &["logits", "probs", "drift"],
            );
            object(
                "One decision: the candidates and the adapted scores (absent in a log without outputs).",
                vec![
                    ("step", step()),
                    ("episode", episode()),
                    ("begin_episode", json!({"type": "boolean"})),
                    ("candidates", json!({"type": "array", "items": candidate})),
                    ("scores", scores),
                ],
                &["step", "episode", "begin_episode", "candidates"],
            )
        }
        UPDATE => {
            let mut reasons = rollback_names();
            reasons.extend(skip_names());
            let report = object(
                "The update report (docs/METHOD.md §6)",
                vec![
                    (
                        "credit_kind",
                        json!({"type": "string", "enum": ["movement", "stop"]}),
                    ),
                    ("credit", number("raw credit A")),
                    ("clipped_credit", number("clipped credit Â")),
                    ("drift", number("drift D(phi_t; s_t)")),
                    (
                        "outcome",
                        json!({"type": "string", "enum": ["retained", "rolled_back", "skipped"]}),
                    ),
                    (
                        "reason",
                        json!({"type": "string", "enum": reasons, "description": "why rolled back or skipped; absent when retained"}),
                    ),
                    ("delta", number("Delta = J(phi+) - J(phi_t), when needed")),
                    (
                        "candidate_drift",
                        number("D(phi+; s_t) of a proposed candidate"),
                    ),
                    ("inserted", json!({"type": "boolean"})),
                    ("memory_len", integer("|V| after the insertion")),
                    (
                        "saturated",
                        integer("health: candidates whose residual is saturated"),
                    ),
                    (
                        "no_op",
                        json!({"type": "boolean", "description": "health: a retain that moved no probability"}),
                    ),
                ],
                &[
                    "credit_kind",
                    "credit",
                    "clipped_credit",
                    "drift",
                    "outcome",
                    "inserted",
                    "memory_len",
                    "saturated",
                    "no_op",
                ],
            );
            object(
                "One observation: the executed action, its grounded evidence (absent after STOP) \
                 and the update report (absent in a log without outputs).",
                vec![
                    ("step", step()),
                    ("episode", episode()),
                    ("action", integer("index of the executed candidate")),
                    ("grounded", evidence("grounded evidence after the move")),
                    ("report", report),
                ],
                &["step", "episode", "action"],
            )
        }
        ORACLE => object(
            "Oracle fields of the step (never seen by the adapter).",
            vec![
                ("step", step()),
                ("episode", episode()),
                (
                    "progress",
                    number("one-step geodesic progress d(u, goal) - d(v, goal), metres"),
                ),
                (
                    "distance_to_goal",
                    number("geodesic distance to the goal after the action, metres"),
                ),
            ],
            &["step", "episode", "progress", "distance_to_goal"],
        ),
        COUNTERS => object(
            "Running counts from the log's first step to this one, inclusive.",
            vec![
                ("step", step()),
                ("episode", episode()),
                ("episodes_begun", integer("steps that began an episode")),
                ("decisions", integer("steps")),
                ("observations", integer("steps with an update report")),
                ("proposals", integer("reports retained or rolled back")),
                ("retained", integer("reports retained")),
                (
                    "inserted",
                    integer("reports that entered the verification memory"),
                ),
                (
                    "saturated_steps",
                    integer("health: reports whose every candidate's residual is saturated"),
                ),
                (
                    "no_op_retains",
                    integer("health: retained reports that moved no probability"),
                ),
                ("skipped", counts_by(skip_names(), "skips by reason")),
                (
                    "rolled_back",
                    counts_by(rollback_names(), "rollbacks by reason"),
                ),
            ],
            &[
                "step",
                "episode",
                "episodes_begun",
                "decisions",
                "observations",
                "proposals",
                "retained",
                "inserted",
                "saturated_steps",
                "no_op_retains",
                "skipped",
                "rolled_back",
            ],
        ),
        _ => return None,
    };
    let mut body = body;
    if let Value::Object(m) = &mut body {
        m.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        m.insert("title".into(), json!(schema_name(topic)));
    }
    Some(body)
}

/// Writes the log as MCAP into `w`.
pub fn write_mcap<W: Write + Seek>(log: &StepLog, w: W) -> Result<(), String> {
    let err = |e: mcap::McapError| e.to_string();
    let mut writer = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .create(w)
        .map_err(err)?;
    let mut channels = BTreeMap::new();
    for topic in TOPICS {
        let schema = schema(topic).ok_or_else(|| format!("no schema for {topic}"))?;
        let text = serde_json::to_vec(&schema).map_err(|e| e.to_string())?;
        let schema_id = writer
            .add_schema(&schema_name(topic), "jsonschema", &text)
            .map_err(err)?;
        let id = writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(err)?;
        channels.insert(topic, id);
    }
    writer
        .write_metadata(&mcap::records::Metadata {
            name: HEADER_METADATA.into(),
            metadata: header_metadata(log)?,
        })
        .map_err(err)?;
    for m in messages(log)? {
        let data = serde_json::to_vec(&m.body).map_err(|e| e.to_string())?;
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channels[m.topic],
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.log_time,
                },
                &data,
            )
            .map_err(err)?;
    }
    writer.finish().map_err(err)?;
    Ok(())
}
