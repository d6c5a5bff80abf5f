//! `cgpi bridge`: JSON lines in, JSON lines out, a replayable step log.
//!
//! In process, a [`Session`] on the virtual device (the firmware's device
//! service behind a link) and on a bare adapter is driven with the synthetic
//! stream and compared bit for bit with a local `Adapter`; every kind of bad
//! line gets its error and changes nothing. Then the real binary: on the
//! firmware under QEMU over a pty (`--device`, on both boards), and driven
//! by the Python example client (`--virtual`). Every recorded log is
//! replayed here and must reproduce the bridge's answers and final digest.

use cgpi_tests::stream;

use std::cell::RefCell;
use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::rc::Rc;
use std::time::Duration;

use cgpi_core::{Adapter, Candidate, CandidateKind, Config, Outcome, Scores, UpdateReport};
use cgpi_host::bridge::{self, digest_hex, Session, VirtualLink, VirtualTransport};
use cgpi_host::link::{Link, LinkOptions, Transport};
use cgpi_log::{LogCandidate, LogScores, Oracle, StepLog};
use cgpi_tests::bridge_process::BridgeProcess;
use serde_json::{json, Value};
use stream::{lively_config, Stream};

type Local = Adapter<8, 8, 8, 32>;

// ---------------------------------------------------------------- helpers

/// A log writer whose bytes the test can read while the session holds it.
#[derive(Clone, Default)]
struct SharedLog(Rc<RefCell<Vec<u8>>>);

impl Write for SharedLog {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Something that answers one request line with one response line.
trait Channel {
    fn call_line(&mut self, line: &str) -> String;

    fn call(&mut self, request: &Value) -> Value {
        let text = self.call_line(&request.to_string());
        let v: Value = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("response {text:?} is not JSON: {e}"));
        assert!(v.is_object(), "{text}");
        if let Some(id) = request.get("id") {
            assert_eq!(v.get("id"), Some(id), "id not echoed: {text}");
        }
        v
    }

    /// A request that must succeed.
    fn ok(&mut self, request: &Value) -> Value {
        let v = self.call(request);
        assert_eq!(v["ok"], json!(true), "{request} -> {v}");
        v
    }

    /// A request that must fail with `kind`.
    fn refused(&mut self, request: &Value, kind: &str) -> Value {
        let v = self.call(request);
        assert_eq!(v["ok"], json!(false), "{request} -> {v}");
        assert_eq!(v["kind"], json!(kind), "{request} -> {v}");
        assert!(v["error"].as_str().is_some_and(|e| !e.is_empty()), "{v}");
        assert!(bridge::ERROR_KINDS.contains(&kind));
        v
    }
}

impl<E: cgpi_host::engine::Engine<8, 8>, W: Write> Channel for Session<E, W, 8, 8> {
    fn call_line(&mut self, line: &str) -> String {
        let reply = self.handle_line(line);
        assert!(reply.fatal.is_none(), "{reply:?}");
        assert!(!reply.line.contains('\n'), "{:?}", reply.line);
        reply.line
    }
}

/// The `cgpi` binary (`cgpi_tests::bridge_process`): an answer within 60 s.
impl Channel for BridgeProcess {
    fn call_line(&mut self, line: &str) -> String {
        self.call_within(line, Duration::from_secs(60))
    }
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-bridge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn canon(x: f32) -> f32 {
    // JSON carries NaN as "NaN": its sign and payload are not kept.
    if x.is_nan() {
        f32::NAN
    } else {
        x
    }
}

fn same_f32s(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| canon(*x).to_bits() == canon(*y).to_bits())
}

fn canon_report(r: &UpdateReport) -> Vec<u8> {
    let r = UpdateReport {
        credit: canon(r.credit),
        clipped_credit: canon(r.clipped_credit),
        drift: canon(r.drift),
        delta: r.delta.map(canon),
        candidate_drift: r.candidate_drift.map(canon),
        ..*r
    };
    postcard::to_allocvec(&r).unwrap()
}

fn assert_scores(answer: &Value, local: &Scores<8>, what: &str) {
    let got: LogScores = serde_json::from_value(answer["scores"].clone())
        .unwrap_or_else(|e| panic!("{what}: {e}: {answer}"));
    let want = LogScores::from_core(local);
    assert!(
        same_f32s(&got.logits, &want.logits)
            && same_f32s(&got.probs, &want.probs)
            && same_f32s(&[got.drift], &[want.drift]),
        "{what}: scores differ: bridge {got:?}, local {want:?}"
    );
}

fn assert_report(answer: &Value, local: &UpdateReport, what: &str) {
    let got: UpdateReport = serde_json::from_value(answer["report"].clone())
        .unwrap_or_else(|e| panic!("{what}: {e}: {answer}"));
    assert_eq!(
        canon_report(&got),
        canon_report(local),
        "{what}: reports differ: bridge {got:?}, local {local:?}"
    );
}

fn candidates_json(cands: &[Candidate<8>]) -> Value {
    let v: Vec<LogCandidate> = cands.iter().map(LogCandidate::from_core).collect();
    serde_json::to_value(v).unwrap()
}

fn outcome_json(o: &Outcome, id: u64, oracle: Option<Oracle>) -> Value {
    let mut v = json!({"id": id, "op": "observe", "action": o.action});
    if let Some(g) = o.grounded {
        v["grounded"] = json!(g.map(f64::from));
    } else if id.is_multiple_of(2) {
        // After STOP, `grounded` may be omitted or null.
        v["grounded"] = Value::Null;
    }
    if let Some(o) = oracle {
        v["oracle"] = json!({"progress": f64::from(o.progress), "distance_to_goal": f64::from(o.distance_to_goal)});
    }
    v
}

/// What a scripted session did, for checking its log.
#[derive(Debug, Default)]
struct Driven {
    /// Per recorded step: began an episode, its oracle.
    steps: Vec<(bool, Option<Oracle>)>,
    stops: usize,
    episodes: usize,
    refused: usize,
}

/// Runs `steps` steps of the synthetic stream, in episodes that end at a
/// STOP or after `max_steps`, through `chan` and `local` side by side, bit
/// for bit. With `mischief`, sends bad lines in the middle (each must be
/// refused and change nothing).
fn drive(
    chan: &mut dyn Channel,
    local: &mut Local,
    seed: u64,
    steps: usize,
    max_steps: usize,
    mischief: bool,
) -> Driven {
    let mut stream = Stream::new(seed);
    let mut buf = [Candidate::movement(0.0, [0.0; 8], [0.0; 4]); 8];
    let mut d = Driven::default();
    let mut id = 100u64;
    for ep in 0.. {
        if d.steps.len() >= steps {
            break;
        }
        chan.ok(&json!({"op": "begin_episode", "id": id}));
        local.begin_episode();
        d.episodes += 1;
        let mut begin = true;
        for t in 0..max_steps {
            if d.steps.len() >= steps {
                break;
            }
            id += 1;
            let n = stream.step(&mut buf);
            let step = &buf[..n];
            let what = format!("episode {ep} step {t}");
            let answer =
                chan.ok(&json!({"id": id, "op": "decide", "candidates": candidates_json(step)}));
            let scores = local.decide(step).unwrap();
            assert_scores(&answer, &scores, &what);
            let outcome = stream.outcome(step, &scores.probs);
            if mischief && d.steps.len() == steps / 2 {
                chan.refused(
                    &json!({"id": "again", "op": "decide", "candidates": candidates_json(step)}),
                    "sequence",
                );
                chan.refused(&json!({"op": "begin_episode"}), "sequence");
                for line in [
                    "{\"id\": 5, \"op\": \"observe\", \"action\": 0",
                    "this is not JSON",
                ] {
                    let v: Value = serde_json::from_str(&chan.call_line(line)).unwrap();
                    assert_eq!(
                        (v["ok"].clone(), v["kind"].clone(), v.get("id")),
                        (json!(false), json!("parse"), None),
                        "{line} -> {v}"
                    );
                }
                chan.refused(
                    &json!({"id": id, "op": "observe", "action": 200, "grounded": [0, 0, 0, 0]}),
                    "observe",
                );
                d.refused += 5;
            }
            let oracle = (t % 3 != 1).then(|| Oracle {
                progress: 0.25 * t as f32 - 1.0,
                distance_to_goal: (max_steps - t) as f32 * 0.5,
            });
            id += 1;
            let answer = chan.ok(&outcome_json(&outcome, id, oracle));
            let report = local.observe(&outcome).unwrap();
            assert_report(&answer, &report, &what);
            assert_eq!(answer["step"], json!(d.steps.len()), "{answer}");
            d.steps.push((begin, oracle));
            begin = false;
            if step[usize::from(outcome.action)].kind == CandidateKind::Stop {
                d.stops += 1;
                break;
            }
        }
    }
    let digest = chan.ok(&json!({"op": "digest"}));
    assert_eq!(
        digest["digest"],
        json!(digest_hex(local.digest())),
        "final digests differ"
    );
    d
}

/// The log holds exactly the driven steps, and replaying it from its
/// header's initial state reproduces every output and `final_digest`.
fn check_log(log: &StepLog, driven: &Driven, config: &Config, final_digest: u64) {
    assert!(log.truncated.is_none(), "{:?}", log.truncated);
    assert_eq!(log.header.dims, [8, 8, 8, 4, 32]);
    assert_eq!(&log.header.config, config);
    let fresh = Local::new(*config).unwrap();
    let mut blob = vec![0u8; fresh.state_len()];
    assert_eq!(
        log.header.initial_state,
        fresh.export_state(&mut blob).unwrap(),
        "initial state"
    );
    assert_eq!(log.steps.len(), driven.steps.len());
    let mut replay = Local::new(*config).unwrap();
    replay.import_state(&log.header.initial_state).unwrap();
    for (i, (rec, (begin, oracle))) in log.steps.iter().zip(&driven.steps).enumerate() {
        assert_eq!(rec.begin_episode, *begin, "step {i}");
        assert_eq!(rec.oracle, *oracle, "step {i}");
        if rec.begin_episode {
            replay.begin_episode();
        }
        let cands: Vec<Candidate<8>> = rec
            .candidates
            .iter()
            .map(|c| c.to_core::<8>().unwrap())
            .collect();
        let scores = LogScores::from_core(&replay.decide(&cands).unwrap());
        let logged = rec.scores.as_ref().unwrap();
        assert!(
            same_f32s(&scores.logits, &logged.logits) && same_f32s(&scores.probs, &logged.probs),
            "step {i}"
        );
        let report = replay.observe(&rec.outcome).unwrap();
        assert_eq!(
            canon_report(&report),
            canon_report(rec.report.as_ref().unwrap()),
            "step {i}"
        );
    }
    assert_eq!(replay.digest(), final_digest, "replayed final state");
}

fn virtual_session(config: Config) -> (Session<VirtualLink, SharedLog, 8, 8>, SharedLog) {
    let log = SharedLog::default();
    let link = bridge::virtual_link(Some(config)).unwrap();
    let session = Session::new(link, Some(log.clone()), "virtual").unwrap();
    (session, log)
}

fn move_json(z0: f32) -> Value {
    json!({"kind": "move", "z0": z0, "features": [0.5, -0.25, 0.0, 1.0, 0.0, 0.0, 0.0, 0.125], "evidence": [0.5, 0.0, -0.5, 0.25]})
}

fn stop_json() -> Value {
    json!({"kind": "stop", "z0": -0.5, "features": vec![0.0; 8], "evidence": [0.75, 0.5, 0.5, 0.0]})
}

// ---------------------------------------------------------------- in process

#[test]
fn virtual_session_matches_the_core_bit_for_bit_and_logs_a_replayable_session() {
    let config = lively_config();
    let (mut session, log) = virtual_session(config);
    let hello = session.ok(&json!({"op": "hello", "id": 1}));
    assert_eq!(hello["device"], json!("virtual"));
    assert_eq!(hello["info"]["dims"], json!([8, 8, 8, 4, 32]));
    assert_eq!(
        hello["info"]["protocol"],
        json!(cgpi_core::wire::PROTOCOL_VERSION)
    );
    assert_eq!(
        hello["info"]["numerics_version"],
        json!(cgpi_core::NUMERICS_VERSION)
    );
    assert_eq!(
        hello["info"]["config_digest"],
        json!(digest_hex(cgpi_core::state::fnv1a(&config)))
    );
    let mut local = Local::new(config).unwrap();
    assert_eq!(
        hello["info"]["state_digest"],
        json!(digest_hex(local.digest()))
    );

    let driven = drive(&mut session, &mut local, 0x5EED_B41D, 200, 15, true);
    assert!(driven.stops > 2, "{driven:?}");
    let stats = session.ok(&json!({"op": "stats"}));
    let c = local.counters();
    assert_eq!(stats["stats"]["decisions"], json!(c.decisions));
    assert_eq!(stats["stats"]["observations"], json!(c.observations));
    assert_eq!(stats["stats"]["retained"], json!(c.retained));
    assert!(c.retained > 0 && c.proposals > c.retained, "{c:?}");
    assert_eq!(stats["session"]["steps"], json!(driven.steps.len()));
    assert_eq!(stats["session"]["episodes"], json!(driven.episodes));
    assert_eq!(stats["session"]["errors"], json!(driven.refused));
    let parsed = StepLog::parse(&log.0.borrow()).unwrap();
    check_log(&parsed, &driven, &config, local.digest());
}

#[test]
fn a_bare_adapter_serves_the_same_answers() {
    let config = lively_config();
    let mut session =
        Session::<Local, SharedLog, 8, 8>::new(Local::new(config).unwrap(), None, "adapter")
            .unwrap();
    let mut local = Local::new(config).unwrap();
    let driven = drive(&mut session, &mut local, 42, 60, 12, true);
    assert_eq!(driven.steps.len(), 60);
    let hello = session.ok(&json!({"op": "hello"}));
    assert_eq!(
        hello["info"]["state_digest"],
        json!(digest_hex(local.digest()))
    );
}

#[test]
fn bad_requests_are_refused_and_change_nothing() {
    let config = Config::default();
    let (mut s, log) = virtual_session(config);
    let mut local = Local::new(config).unwrap();
    let digest = |s: &mut Session<VirtualLink, SharedLog, 8, 8>| {
        s.ok(&json!({"op": "digest"}))["digest"].clone()
    };
    let d0 = digest(&mut s);
    assert_eq!(d0, json!(digest_hex(local.digest())));

    // Lines that are no request at all.
    for line in [
        "",
        "   ",
        "nope",
        "[1, 2]",
        "42",
        "{\"op\": \"decide\"",
        "{\"op\":\"decide\",\"candidates\":[{\"kind\":\"move\",\"z0\":NaN}]}",
    ] {
        let v: Value = serde_json::from_str(&s.call_line(line)).unwrap();
        assert_eq!(
            (v["ok"].clone(), v["kind"].clone()),
            (json!(false), json!("parse")),
            "{line:?} -> {v}"
        );
        assert!(v.get("id").is_none());
    }
    // Requests with a bad op or bad fields; the id is echoed.
    s.refused(&json!({"id": "a"}), "request");
    s.refused(&json!({"id": 7, "op": 3}), "request");
    s.refused(&json!({"id": [1], "op": "launch"}), "request");
    s.refused(&json!({"op": "hello", "extra": 1}), "request");
    s.refused(&json!({"op": "decide"}), "request");
    s.refused(&json!({"op": "decide", "candidates": [{"kind": "jump", "z0": 0, "features": vec![0; 8], "evidence": vec![0; 4]}]}), "request");
    s.refused(&json!({"op": "decide", "candidates": [{"kind": "move", "z0": 0, "features": vec![0; 8], "evidence": vec![0; 3]}]}), "request");
    s.refused(&json!({"op": "decide", "candidates": [{"kind": "move", "z0": 0, "features": vec![0; 8], "evidence": vec![0; 4], "colour": 1}]}), "request");
    s.refused(&json!({"op": "observe", "action": -1}), "request");
    s.refused(
        &json!({"op": "observe", "action": 0, "grounded": [0, 0]}),
        "request",
    );
    // Out of order.
    s.refused(
        &json!({"op": "observe", "action": 0, "grounded": [0, 0, 0, 0]}),
        "sequence",
    );
    // Candidates the adapter refuses.
    s.refused(&json!({"op": "decide", "candidates": []}), "decide");
    s.refused(
        &json!({"op": "decide", "candidates": vec![move_json(0.0); 9]}),
        "decide",
    );
    s.refused(
        &json!({"op": "decide", "candidates": [stop_json(), stop_json()]}),
        "decide",
    );
    s.refused(&json!({"op": "decide", "candidates": [move_json(0.0), {"kind": "move", "z0": 0, "features": vec![0; 7], "evidence": vec![0; 4]}]}), "decide");
    for bad in ["NaN", "inf", "-inf"] {
        s.refused(&json!({"op": "decide", "candidates": [move_json(0.0), {"kind": "move", "z0": bad, "features": vec![0; 8], "evidence": vec![0; 4]}]}), "decide");
    }
    assert_eq!(digest(&mut s), d0, "refusals changed the device");

    // One good step, with refusals around it.
    let step =
        json!({"op": "decide", "candidates": [move_json(1.5), move_json(-0.5), stop_json()]});
    let answer = s.ok(&step);
    let cands: Vec<Candidate<8>> =
        serde_json::from_value::<Vec<LogCandidate>>(step["candidates"].clone())
            .unwrap()
            .iter()
            .map(|c| c.to_core::<8>().unwrap())
            .collect();
    assert_scores(&answer, &local.decide(&cands).unwrap(), "good step");
    assert!(s.pending());
    s.refused(&step, "sequence");
    s.refused(&json!({"op": "begin_episode"}), "sequence");
    s.refused(&json!({"op": "observe", "action": 3}), "observe");
    s.refused(&json!({"op": "observe", "action": 0}), "observe");
    s.refused(
        &json!({"op": "observe", "action": 0, "grounded": null}),
        "observe",
    );
    s.refused(
        &json!({"op": "observe", "action": 2, "grounded": [0, 0, 0, 0]}),
        "observe",
    );
    s.refused(
        &json!({"op": "observe", "action": 0, "grounded": [0, "NaN", 0, 0]}),
        "observe",
    );
    s.refused(
        &json!({"op": "observe", "action": 0, "grounded": [0, 0, 0, 0], "oracle": {"progress": 1}}),
        "request",
    );
    let oracle = Oracle {
        progress: 0.5,
        distance_to_goal: 2.0,
    };
    // Integers are numbers too.
    let answer = s.ok(&json!({"op": "observe", "action": 0, "grounded": [1, 0.5, 0, -1], "oracle": {"progress": 0.5, "distance_to_goal": 2}}));
    assert_report(
        &answer,
        &local
            .observe(&Outcome::moved(0, [1.0, 0.5, 0.0, -1.0]))
            .unwrap(),
        "good step",
    );
    assert_eq!(answer["step"], json!(0));
    assert!(!s.pending());
    s.refused(
        &json!({"op": "observe", "action": 0, "grounded": [0, 0, 0, 0]}),
        "sequence",
    );

    // A repeated begin_episode is not forwarded.
    assert_eq!(s.ok(&json!({"op": "begin_episode"})).get("repeated"), None);
    local.begin_episode();
    assert_eq!(
        s.ok(&json!({"op": "begin_episode", "id": null}))["repeated"],
        json!(true)
    );
    assert_eq!(digest(&mut s), json!(digest_hex(local.digest())));
    let answer = s.ok(&json!({"op": "decide", "candidates": [stop_json(), move_json(1.5)]}));
    let cands = [cands[2], cands[0]];
    assert_scores(&answer, &local.decide(&cands).unwrap(), "stop step");
    let answer = s.ok(&json!({"op": "observe", "action": 0}));
    assert_report(
        &answer,
        &local.observe(&Outcome::stopped(0)).unwrap(),
        "stop step",
    );
    assert_eq!(digest(&mut s), json!(digest_hex(local.digest())));

    let counts = s.counts();
    assert_eq!((counts.steps, counts.episodes), (2, 1));
    let driven = Driven {
        steps: vec![(false, Some(oracle)), (true, None)],
        ..Driven::default()
    };
    check_log(
        &StepLog::parse(&log.0.borrow()).unwrap(),
        &driven,
        &config,
        local.digest(),
    );
}

#[test]
fn serve_answers_every_line_once_and_flushes() {
    struct Flushes {
        out: Vec<u8>,
        flushes: usize,
    }
    impl Write for Flushes {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.out.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.flushes += 1;
            Ok(())
        }
    }
    let mut input = Vec::new();
    input.extend_from_slice(b"{\"op\":\"hello\",\"id\":1}\r\n\n");
    input.extend_from_slice(b"\xff\xfe not utf-8\n");
    input.extend_from_slice(b"  {\"id\": 2, \"op\": \"begin_episode\"}  \n");
    input.extend_from_slice(b"{\"op\":\"digest\",\"id\":3}"); // no newline at the end
    let mut out = Flushes {
        out: Vec::new(),
        flushes: 0,
    };
    let counts = bridge::serve::<_, SharedLog, _, _, 8, 8>(
        bridge::virtual_link(None).unwrap(),
        None,
        "virtual",
        Cursor::new(input),
        &mut out,
    )
    .unwrap();
    let text = String::from_utf8(out.out).unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 5, "{text}");
    assert_eq!(out.flushes, 5);
    assert!(text.ends_with('\n'));
    assert_eq!(lines[0]["id"], json!(1));
    assert_eq!(lines[1]["kind"], json!("parse"));
    assert_eq!(lines[2]["kind"], json!("parse"));
    assert_eq!(
        (lines[3]["id"].clone(), lines[3]["ok"].clone()),
        (json!(2), json!(true))
    );
    assert_eq!(lines[4]["id"], json!(3));
    assert_eq!(lines[4]["digest"].as_str().map(str::len), Some(16));
    assert_eq!((counts.requests, counts.errors, counts.episodes), (5, 2, 1));
}

#[test]
fn an_invalid_configuration_is_refused_before_serving() {
    let config = Config {
        alpha: -1.0,
        ..Config::default()
    };
    let e = bridge::virtual_link(Some(config)).err().expect("refused");
    assert!(e.contains("alpha"), "{e}");
}

/// A virtual device that can be unplugged.
struct Unpluggable {
    inner: bridge::VirtualTransport,
    gone: Rc<std::cell::Cell<bool>>,
}

impl Transport for Unpluggable {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        if self.gone.get() {
            return Ok(()); // into the void
        }
        self.inner.send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], wait: Duration) -> std::io::Result<usize> {
        if self.gone.get() {
            return Ok(0);
        }
        self.inner.recv(buf, wait)
    }
}

#[test]
fn a_silent_device_ends_the_session_after_a_fatal_answer() {
    let gone = Rc::new(std::cell::Cell::new(false));
    let service = bridge::VirtualService::new(Local::new(Config::default()).unwrap(), [0, 1, 0]);
    let transport = Unpluggable {
        inner: VirtualTransport::new(service),
        gone: gone.clone(),
    };
    let options = LinkOptions {
        timeout: Duration::from_millis(30),
        deadline: Duration::from_millis(60),
    };
    let link = Link::<_, 8, 8>::connect(transport, options).unwrap();
    let log = SharedLog::default();
    let mut s = Session::new(link, Some(log.clone()), "unpluggable").unwrap();
    s.ok(&json!({"op": "decide", "candidates": [move_json(0.5), stop_json()]}));
    s.ok(&json!({"op": "observe", "action": 1}));
    gone.set(true);
    let input = "{\"id\": 9, \"op\": \"decide\", \"candidates\": [{\"kind\": \"stop\", \"z0\": 0, \"features\": [0,0,0,0,0,0,0,0], \"evidence\": [0,0,0,0]}]}\n{\"op\": \"hello\"}\n";
    let mut out = Vec::new();
    let e = s.serve(Cursor::new(input), &mut out).unwrap_err();
    assert!(e.contains("no answer to request"), "{e}");
    let text = String::from_utf8(out).unwrap();
    assert_eq!(
        text.lines().count(),
        1,
        "nothing is answered after a fatal error: {text}"
    );
    let v: Value = serde_json::from_str(text.trim()).unwrap();
    assert_eq!(
        (
            v["id"].clone(),
            v["ok"].clone(),
            v["kind"].clone(),
            v["fatal"].clone()
        ),
        (json!(9), json!(false), json!("link"), json!(true)),
        "{v}"
    );
    // The step before the failure is in the log.
    assert_eq!(StepLog::parse(&log.0.borrow()).unwrap().steps.len(), 1);
}

// ---------------------------------------------------------------- the binary

fn write_config_file(path: &Path) {
    // lively_config() as a configuration file.
    std::fs::write(
        path,
        "delta_a = 0.05\ndelta_kl = 0.08\nwarmup = 3\n[optimizer]\nkind = \"adam\"\nlr = 0.05\nbeta1 = 0.9\nbeta2 = 0.999\neps = 1e-8\n",
    )
    .unwrap();
}

/// `cgpi replay LOG --check` accepts the log.
fn assert_replays(log: &Path) {
    let replay = Command::new(cgpi_tests::cgpi_bin())
        .arg("replay")
        .arg(log)
        .arg("--check")
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "cgpi replay --check: {}{}",
        String::from_utf8_lossy(&replay.stdout),
        String::from_utf8_lossy(&replay.stderr)
    );
}

fn require_subcommand() {
    let out = Command::new(cgpi_tests::cgpi_bin())
        .args(["bridge", "--help"])
        .output()
        .expect("run cgpi");
    assert!(
        out.status.success(),
        "`cgpi bridge` is not wired into the CLI yet:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_binary_bridges_to_the_firmware_under_qemu() {
    bridges_to(&cgpi_tests::mps2_an386());
}

#[test]
fn the_binary_bridges_to_the_nucleo_firmware_on_netduinoplus2() {
    bridges_to(&cgpi_tests::netduinoplus2());
}

fn bridges_to(board: &cgpi_tests::Board) {
    require_subcommand();
    let qemu = cgpi_tests::boot(board);
    let log_path = tmp(&format!("qemu-{}.log", board.name));
    let config_path = tmp(&format!("lively-{}.toml", board.name));
    write_config_file(&config_path);
    let mut bridge = BridgeProcess::spawn(&[
        "bridge",
        "--device",
        &qemu.pty,
        "--log",
        log_path.to_str().unwrap(),
        "--config",
        config_path.to_str().unwrap(),
    ]);
    let config = lively_config();
    let hello = bridge.ok(&json!({"op": "hello", "id": "hi"}));
    assert_eq!(hello["device"], json!(qemu.pty));
    assert_eq!(hello["info"]["dims"], json!([8, 8, 8, 4, 32]));
    assert_eq!(hello["info"]["firmware"], json!([0, 1, 0]));
    assert_eq!(hello["info"]["max_request_frame"], json!(438));
    assert_eq!(
        hello["info"]["config_digest"],
        json!(digest_hex(cgpi_core::state::fnv1a(&config))),
        "the config file is not lively_config()"
    );
    let mut local = Local::new(config).unwrap();
    assert_eq!(
        hello["info"]["state_digest"],
        json!(digest_hex(local.digest()))
    );

    let driven = drive(&mut bridge, &mut local, 0x5EED_0051, 50, 14, true);
    assert!(
        driven.stops > 0 && driven.episodes >= 2 && driven.steps.len() == 50,
        "{driven:?}"
    );
    let stats = bridge.ok(&json!({"op": "stats"}));
    assert_eq!(
        stats["stats"]["observations"],
        json!(local.counters().observations)
    );
    assert!(
        stats["stats"]["errors"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n != &json!(0)),
        "the device saw the refused observe: {stats}"
    );
    let (status, stderr) = bridge.finish_without_more_output();
    assert!(status.success(), "{status:?}\n{stderr}");

    let log = StepLog::read(&log_path).unwrap();
    assert!(
        log.header.writer.contains("bridge"),
        "{}",
        log.header.writer
    );
    check_log(&log, &driven, &config, local.digest());
    assert_replays(&log_path);
    let _ = std::fs::remove_file(&log_path);
    let _ = std::fs::remove_file(&config_path);
}

#[test]
fn the_python_example_client_runs() {
    require_subcommand();
    let script = cgpi_tests::root().join("cgpi-host/examples/bridge_client.py");
    let log_path = tmp("python.log");
    let out = Command::new("python3")
        .arg(&script)
        .arg(cgpi_tests::cgpi_bin())
        .arg(&log_path)
        .output()
        .expect("python3 (the example needs Python 3)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    let log = StepLog::read(&log_path).unwrap();
    assert!(log.steps.len() >= 10, "{} steps\n{text}", log.steps.len());
    assert!(
        log.steps.iter().any(|s| s.outcome.grounded.is_none()),
        "no STOP in the example session"
    );
    assert!(
        text.contains(&format!("{} steps", log.steps.len())),
        "{text}"
    );
    assert_replays(&log_path);
    let _ = std::fs::remove_file(&log_path);
}

// ---------------------------------------------------------------- a crash after begin_episode

/// The requests of step `i` of a client whose choices do not depend on the
/// answers (so a list of lines is the whole client): an episode begins
/// every 9 steps, and each step is one `decide` and one `observe`.
fn crash_client_step(i: usize) -> Vec<String> {
    let mut v = Vec::new();
    if i.is_multiple_of(9) {
        v.push(format!(r#"{{"id":"b{i}","op":"begin_episode"}}"#));
    }
    let z = (i % 7) as f32 * 0.4 - 1.0;
    let f = (i % 5) as f32 * 0.25 - 0.5;
    v.push(format!(
        r#"{{"id":"d{i}","op":"decide","candidates":[{{"kind":"move","z0":{z},"features":[{f},0.5,-0.25,0,1,0,0,0.125],"evidence":[0.5,0,-0.5,0.25]}},{{"kind":"move","z0":0.2,"features":[0,{f},0,0,0,0.5,0,0],"evidence":[-0.5,0.25,0,0.5]}},{{"kind":"stop","z0":-0.5,"features":[0,0,0,0,0,0,0,0],"evidence":[0.75,0.5,0.5,0]}}]}}"#
    ));
    let action = i % 3;
    if action == 2 {
        v.push(format!(r#"{{"id":"o{i}","op":"observe","action":2}}"#));
    } else {
        v.push(format!(
            r#"{{"id":"o{i}","op":"observe","action":{action},"grounded":[{f},0.25,-0.5,0.75]}}"#
        ));
    }
    v
}

/// Issue 18 §2 item 1: the bridge is killed (SIGKILL) right after it
/// acknowledged a `begin_episode` (and, in the second case, the `decide`
/// after it), then started again with `--resume`. The client follows
/// BRIDGE.md ("Device reboots and bridge restarts"): it re-sends only the
/// request it has no answer for and its pending `decide`, never the
/// acknowledged `begin_episode`. Every answer, the final digest and the
/// log's replay equal the uninterrupted session's, under both episode
/// protocols.
#[test]
fn an_acknowledged_begin_episode_survives_a_crash_and_resume() {
    require_subcommand();
    const STEPS: usize = 40;
    // Step 27 begins the fourth episode; the adapter has adapted by then.
    const CRASH: usize = 27;
    for protocol in ["episode_reset", "continual"] {
        let config_path = tmp(&format!("crash-{protocol}.toml"));
        std::fs::write(
            &config_path,
            format!(
                "delta_a = 0.05\ndelta_kl = 0.08\nwarmup = 3\nprotocol = \"{protocol}\"\n[optimizer]\nkind = \"adam\"\nlr = 0.05\n"
            ),
        )
        .unwrap();
        let config = config_path.to_str().unwrap();
        let script: Vec<String> = (0..STEPS).flat_map(crash_client_step).collect();
        let digest = r#"{"id":"end","op":"digest"}"#;

        let one_log = tmp(&format!("crash-one-{protocol}.log"));
        let mut one = BridgeProcess::spawn(&[
            "bridge",
            "--virtual",
            "--config",
            config,
            "--log",
            one_log.to_str().unwrap(),
        ]);
        let expected: Vec<String> = script
            .iter()
            .chain([&digest.to_string()])
            .map(|l| one.call_line(l))
            .collect();
        let (status, err) = one.finish_without_more_output();
        assert!(status.success(), "{err}");
        assert!(
            expected.iter().all(|a| a.contains(r#""ok":true"#)),
            "{expected:?}"
        );

        // Lines up to and including the begin_episode of step CRASH, and
        // then (second case) also its decide.
        let begin_at = script
            .iter()
            .position(|l| l.contains(&format!(r#""id":"b{CRASH}""#)))
            .unwrap();
        for acknowledged in [begin_at + 1, begin_at + 2] {
            let what = format!(
                "{protocol}, crash after {}",
                &script[acknowledged - 1][..12]
            );
            let log = tmp(&format!("crash-{protocol}-{acknowledged}.log"));
            let log_arg = log.to_str().unwrap();
            let mut first = BridgeProcess::spawn(&[
                "bridge",
                "--virtual",
                "--config",
                config,
                "--log",
                log_arg,
                "--checkpoint-every",
                "5",
            ]);
            let mut got: Vec<String> = script[..acknowledged]
                .iter()
                .map(|l| first.call_line(l))
                .collect();
            // The crash: no chance to write anything more.
            first.child.kill().unwrap();
            first.child.wait().unwrap();
            drop(first);

            let mut second = BridgeProcess::spawn(&[
                "bridge",
                "--virtual",
                "--resume",
                log_arg,
                "--checkpoint-every",
                "5",
            ]);
            // The client's pending decide (if it had one) is sent again:
            // its answer must be the one it had.
            let pending = script[acknowledged - 1].contains(r#""op":"decide""#);
            if pending {
                let again = second.call_line(&script[acknowledged - 1]);
                assert_eq!(&again, got.last().unwrap(), "{what}: the re-sent decide");
            }
            got.extend(
                script[acknowledged..]
                    .iter()
                    .chain([&digest.to_string()])
                    .map(|l| second.call_line(l)),
            );
            let (status, err) = second.finish_without_more_output();
            assert!(status.success(), "{what}: {err}");
            assert_eq!(got.len(), expected.len());
            for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
                assert_eq!(
                    g,
                    e,
                    "{what}: answer {i} to {}",
                    script.get(i).unwrap_or(&digest.to_string())
                );
            }
            let read = StepLog::read(&log).unwrap();
            let uninterrupted = StepLog::read(&one_log).unwrap();
            assert_eq!(read.steps.len(), STEPS, "{what}");
            let flags = |l: &StepLog| l.steps.iter().map(|s| s.begin_episode).collect::<Vec<_>>();
            assert_eq!(flags(&read), flags(&uninterrupted), "{what}: episode flags");
            assert_eq!(
                flags(&read).iter().filter(|&&b| b).count(),
                STEPS.div_ceil(9)
            );
            assert_replays(&log);
            let _ = std::fs::remove_file(&log);
        }
        let _ = std::fs::remove_file(&one_log);
        let _ = std::fs::remove_file(&config_path);
    }
}
