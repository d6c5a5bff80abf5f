//! The rules of PROTOCOL.md that a client found only by experiment (issue
//! 18, section 1, items 4 to 13): each is checked here against the device
//! service, and the sentence of the document that states it is checked to
//! be there (so the rule and its text cannot part).

mod common;

use cgpi_core::wire::*;
use cgpi_core::{
    Adapter, Candidate, Config, ConfigError, ConfigField, DecideError, Outcome, SkipReason,
    StateError, StatePart, UpdateOutcome,
};
use common::{random_outcome, random_step, seal, Rng};

use cgpi_core::profile::firmware::{Service, F, H, M, N};
type Fw = Adapter<N, F, H, M>;

/// PROTOCOL.md, white space made single spaces.
fn doc() -> String {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/PROTOCOL.md"))
        .expect("PROTOCOL.md");
    doc.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn must_say(text: &str) {
    assert!(doc().contains(text), "PROTOCOL.md must say: {text}");
}

fn decode_response(f: &[u8]) -> Response<N> {
    let mut raw = f[..f.len() - 1].to_vec();
    let n = cobs::decode_in_place(&mut raw).unwrap();
    let body = frame::check_crc(&raw[..n]).unwrap();
    frame::decode(body).unwrap()
}

/// Sends a frame, returns the one response.
fn send_frame(svc: &mut Service, f: &[u8]) -> Response<N> {
    let mut out = Vec::new();
    svc.receive_all(f, |r| out.push(r.to_vec()));
    assert_eq!(out.len(), 1);
    decode_response(&out[0])
}

fn frame_of<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    let mut scratch = vec![0u8; 4096];
    let mut out = vec![0u8; 4096];
    frame::encode(msg, &mut scratch, &mut out).unwrap().to_vec()
}

/// A device with a session, and the next `seq`.
struct Dev {
    svc: Box<Service>,
    seq: u32,
}

impl Dev {
    fn new(adapter: Fw) -> Self {
        let mut d = Dev {
            svc: Box::new(Service::new(adapter, [0, 1, 0])),
            seq: 0,
        };
        assert!(matches!(d.hello(), ResponseBody::Info(_)));
        d
    }
    fn call(&mut self, body: RequestBody<N, F>) -> ResponseBody<N> {
        self.seq += 1;
        let r = send_frame(
            &mut self.svc,
            &frame_of(&Request {
                seq: self.seq,
                body,
            }),
        );
        assert_eq!(r.seq, Some(self.seq));
        r.body
    }
    fn hello(&mut self) -> ResponseBody<N> {
        self.call(RequestBody::Hello {
            protocol: PROTOCOL_VERSION,
        })
    }
    fn info(&mut self) -> Info {
        match self.hello() {
            ResponseBody::Info(i) => i,
            other => panic!("{other:?}"),
        }
    }
    fn chunk(&mut self, offset: usize, total: usize, bytes: &[u8]) -> ResponseBody<N> {
        self.call(RequestBody::PutState {
            offset: offset as u32,
            total: total as u32,
            chunk: heapless::Vec::from_slice(bytes).unwrap(),
        })
    }
    /// One pass over `blob`: every chunk's answer.
    fn pass(&mut self, blob: &[u8]) -> Vec<ResponseBody<N>> {
        blob.chunks(STATE_CHUNK)
            .enumerate()
            .map(|(i, c)| self.chunk(i * STATE_CHUNK, blob.len(), c))
            .collect()
    }
    fn digest(&self) -> u64 {
        self.svc.adapter().digest()
    }
}

fn acks(n: usize) -> Vec<ResponseBody<N>> {
    vec![ResponseBody::Ack; n]
}

fn state_err(e: StateError) -> ResponseBody<N> {
    ResponseBody::Error(WireError::Handler(HandlerError::State(e)))
}

fn transfer_err(e: TransferError) -> ResponseBody<N> {
    ResponseBody::Error(WireError::Handler(HandlerError::Transfer(e)))
}

fn blob_of(a: &Fw) -> Vec<u8> {
    let mut buf = vec![0u8; a.state_len()];
    let n = a.export_state(&mut buf).unwrap().len();
    buf.truncate(n);
    buf
}

fn busy() -> Fw {
    let mut rng = Rng::new(7);
    let mut a = Fw::new(Config {
        delta_a: 0.05,
        warmup: 1,
        ..Config::default()
    })
    .unwrap();
    for _ in 0..60 {
        let step = random_step::<N, F>(&mut rng, 0.2);
        let s = a.decide(&step).unwrap();
        a.observe(&random_outcome(&mut rng, &step, &s.probs))
            .unwrap();
    }
    a
}

fn decide_body(c: &[Candidate<F>]) -> RequestBody<N, F> {
    RequestBody::Decide(heapless::Vec::from_slice(c).unwrap())
}

/// Item 4: a blob whose configuration is invalid is refused with code 11,
/// `State(InvalidConfig)`, not code 10.
#[test]
fn item_4_an_imported_blob_s_invalid_config_is_code_11() {
    let marked = Fw::new(Config {
        alpha: 7.0,
        ..Config::default()
    })
    .unwrap();
    let mut blob = blob_of(&marked);
    let at = blob
        .windows(4)
        .position(|w| w == 7.0f32.to_le_bytes())
        .unwrap();
    blob[at..at + 4].copy_from_slice(&(-1.0f32).to_le_bytes());
    let blob = seal(blob);
    let want = StateError::InvalidConfig(ConfigError {
        field: ConfigField::Alpha,
    });
    assert_eq!(Fw::from_state(&blob), Err(want));
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    let r = d.pass(&blob);
    assert_eq!(*r.last().unwrap(), state_err(want));
    let stats = d.svc.stats();
    assert_eq!((stats.errors[10], stats.errors[11]), (0, 1));
    must_say("an imported blob's is `State(InvalidConfig)`, code 11");
}

/// Item 5: a check pass refuses only at its last chunk, whichever part is
/// bad (here a NaN in `w1`, in `m` and in `v`).
#[test]
fn item_5_a_check_pass_refuses_at_its_last_chunk() {
    let a = busy();
    let blob = blob_of(&a);
    let chunks = blob.len().div_ceil(STATE_CHUNK);
    let w1 = a.retained().params.w1[(0, 0)].to_le_bytes();
    let m = a.retained().optimizer.m.w1[(0, 0)].to_le_bytes();
    let v = a.retained().optimizer.v.w1[(0, 0)].to_le_bytes();
    for (what, bytes) in [("w1", w1), ("m", m), ("v", v)] {
        let at = blob.windows(4).position(|w| w == bytes).unwrap();
        let mut bad = blob.clone();
        bad[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let bad = seal(bad);
        let mut d = Dev::new(Fw::new(Config::default()).unwrap());
        let before = d.digest();
        let r = d.pass(&bad);
        assert_eq!(r[..chunks - 1], acks(chunks - 1)[..], "{what}");
        assert_eq!(
            r[chunks - 1],
            state_err(StateError::Corrupt(StatePart::Retained))
        );
        assert_eq!(d.digest(), before);
    }
    must_say("So a refusal always comes at the last chunk of the check pass.");
}

/// Item 6: a truncated blob (by 1 or 10 bytes, or in the middle of a memory
/// entry) is refused `Checksum`, on the host and on the device.
#[test]
fn item_6_a_truncated_blob_is_refused_by_its_check() {
    let a = busy();
    let blob = blob_of(&a);
    assert!(a.memory().len() > 2);
    for cut in [1, 10, blob.len() / 2] {
        let short = &blob[..blob.len() - cut];
        assert!(
            matches!(Fw::from_state(short), Err(StateError::Checksum { .. })),
            "cut {cut}"
        );
        let mut d = Dev::new(Fw::new(Config::default()).unwrap());
        let r = d.pass(short);
        assert!(matches!(
            r.last(),
            Some(ResponseBody::Error(WireError::Handler(
                HandlerError::State(StateError::Checksum { .. })
            )))
        ));
    }
    must_say("so a truncated or corrupt blob is always `Checksum`");
}

/// Item 7: a CRC-valid payload whose `seq` does not decode is answered
/// `Handler(Decode)` with `seq = None`.
#[test]
fn item_7_an_undecodable_seq_is_answered_decode_with_no_seq() {
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    let mut out = [0u8; 64];
    // Six bytes with the continuation bit: not a u32 varint.
    let f = frame::encode_payload(&[0xFF; 6], &mut out)
        .unwrap()
        .to_vec();
    let r = send_frame(&mut d.svc, &f);
    assert_eq!(r.seq, None);
    assert_eq!(
        r.body,
        ResponseBody::Error(WireError::Handler(HandlerError::Decode))
    );
    must_say("which is answered `Error(Handler(Decode))` with `seq = None`, the only handler error without a `seq`");
    must_say(
        "except `Decode` of a payload whose `seq` does not decode, section 3, with `seq = None`",
    );
}

/// Item 8, the minimal case of the issue: Hello, `Configure(seed 7)`, the
/// check pass of the default blob, its apply pass with byte 436 changed.
/// The refusal leaves the device `Interrupted`, `Info.state_digest` 0, until
/// `Configure`. An apply pass refused at its first chunk does the same.
#[test]
fn item_8_any_refusal_of_an_apply_pass_leaves_the_device_interrupted() {
    let default = Fw::new(Config::default()).unwrap();
    let blob = blob_of(&default);
    let seven = Config {
        seed: 7,
        ..Config::default()
    };
    let interrupted = transfer_err(TransferError::Interrupted);
    let step = [Candidate::movement(0.0, [0.5; F], [0.5; 4])];
    for (changed_at, what) in [(436, "byte 436"), (0, "the magic (CGPX)")] {
        let mut d = Dev::new(default.clone());
        assert_eq!(d.call(RequestBody::Configure(seven)), ResponseBody::Ack);
        let before = d.digest();
        assert_eq!(d.pass(&blob), acks(blob.len().div_ceil(STATE_CHUNK)));
        assert_eq!(d.digest(), before, "a check pass changes nothing");
        let mut changed = blob.clone();
        if changed_at == 0 {
            changed[..4].copy_from_slice(b"CGPX");
        } else {
            changed[changed_at] ^= 0x5A;
        }
        let r = d.pass(&changed);
        let refused = r.iter().position(|r| *r != ResponseBody::Ack).unwrap();
        assert_eq!(r[refused], state_err(StateError::Changed), "{what}");
        // At the chunk that completes the part that carries the change.
        assert!(refused >= changed_at / STATE_CHUNK, "{what}");
        if changed_at == 0 {
            assert_eq!(refused, 0, "the magic is refused at the first chunk");
        }
        // Whatever was written, the device says it holds part of a blob.
        assert_eq!(d.info().state_digest, 0, "{what}");
        assert_eq!(d.call(decide_body(&step)), interrupted, "{what}");
        assert_eq!(d.call(RequestBody::GetState { offset: 0 }), interrupted);
        assert_eq!(d.call(RequestBody::BeginEpisode), interrupted);
        assert!(matches!(d.call(RequestBody::Stats), ResponseBody::Stats(_)));
        // Configure makes it whole again.
        assert_eq!(d.call(RequestBody::Configure(seven)), ResponseBody::Ack);
        assert_eq!(d.info().state_digest, before);
        assert!(matches!(
            d.call(decide_body(&step)),
            ResponseBody::Scores(_)
        ));
    }
    must_say("An apply pass that does not complete (refused with `Changed` at any chunk, the first included, or abandoned) leaves the device so");
    must_say("and `Info.state_digest` is 0");
}

/// Item 8: during a good apply pass the device is `Interrupted` from its
/// first chunk; an abandoned one leaves it so; both passes make it whole.
#[test]
fn item_8_an_apply_pass_is_interrupted_from_its_first_chunk() {
    let src = busy();
    let blob = blob_of(&src);
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    assert_eq!(d.pass(&blob), acks(blob.len().div_ceil(STATE_CHUNK)));
    assert_eq!(
        d.chunk(0, blob.len(), &blob[..STATE_CHUNK]),
        ResponseBody::Ack
    );
    assert_eq!(d.info().state_digest, 0);
    assert_eq!(
        d.call(RequestBody::GetState { offset: 0 }),
        transfer_err(TransferError::Interrupted)
    );
    // Abandoned: a new check pass does not make it whole; both passes do.
    assert_eq!(d.pass(&blob), acks(blob.len().div_ceil(STATE_CHUNK)));
    assert_eq!(d.info().state_digest, 0);
    // (The Hello above came between the passes: both again.)
    assert_eq!(d.pass(&blob), acks(blob.len().div_ceil(STATE_CHUNK)));
    assert_eq!(d.pass(&blob), acks(blob.len().div_ceil(STATE_CHUNK)));
    assert_eq!(d.info().state_digest, src.digest());
}

/// Item 9: after a check pass, anything but its apply pass's first chunk
/// ends the transfer: refused `OutOfOrder { expected: 0 }` and not applied
/// (or, for `Hello`, `Configure`, `Reset`, served); the next offset 0 is a
/// check pass again.
#[test]
fn item_9_only_the_apply_pass_may_follow_a_check_pass() {
    let src = busy();
    let blob = blob_of(&src);
    let chunks = blob.len().div_ceil(STATE_CHUNK);
    let step = [Candidate::movement(0.0, [0.5; F], [0.5; 4])];
    let between: Vec<RequestBody<N, F>> = vec![
        RequestBody::Stats,
        RequestBody::GetState { offset: 0 },
        decide_body(&step),
        RequestBody::BeginEpisode,
        RequestBody::PutState {
            offset: 192,
            total: blob.len() as u32,
            chunk: heapless::Vec::from_slice(&blob[192..384]).unwrap(),
        },
    ];
    for body in between {
        let mut d = Dev::new(Fw::new(Config::default()).unwrap());
        let before = d.svc.adapter().clone();
        assert_eq!(d.pass(&blob), acks(chunks));
        let what = format!("{body:?}").chars().take(30).collect::<String>();
        assert_eq!(
            d.call(body),
            transfer_err(TransferError::OutOfOrder { expected: 0 }),
            "{what}"
        );
        assert_eq!(d.svc.adapter(), &before, "{what}: applied");
        // The would-be apply pass is a check pass: nothing is imported.
        assert_eq!(d.pass(&blob), acks(chunks));
        assert_eq!(d.svc.adapter(), &before, "{what}: imported");
        assert_eq!(d.pass(&blob), acks(chunks));
        assert_eq!(d.digest(), src.digest());
    }
    // Hello is served and ends the transfer too.
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    let before = d.digest();
    assert_eq!(d.pass(&blob), acks(chunks));
    assert!(matches!(d.hello(), ResponseBody::Info(_)));
    assert_eq!(d.pass(&blob), acks(chunks));
    assert_eq!(d.digest(), before);
    // A retry of the check pass's last chunk (its seq) ends nothing.
    let last = (chunks - 1) * STATE_CHUNK;
    let retry = frame_of(&Request::<N, F> {
        seq: d.seq,
        body: RequestBody::PutState {
            offset: last as u32,
            total: blob.len() as u32,
            chunk: heapless::Vec::from_slice(&blob[last..]).unwrap(),
        },
    });
    assert_eq!(send_frame(&mut d.svc, &retry).body, ResponseBody::Ack);
    assert_eq!(d.pass(&blob), acks(chunks));
    assert_eq!(d.digest(), src.digest());
    must_say("After the last chunk of a check pass that passed, only the first chunk of its apply pass may come. Any other request ends the transfer: `Hello`, `Configure` and `Reset` are served as usual; every other request, `PutState` with another offset included, is refused `Transfer(OutOfOrder { expected: 0 })` and not applied.");
}

/// Item 10: `OutOfOrder.expected` is 0 with no transfer under way (none,
/// or after `Inconsistent`), and `OutOfOrder` does not end a transfer.
#[test]
fn item_10_out_of_order_expected_and_what_it_ends() {
    let src = busy();
    let blob = blob_of(&src);
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    let c = |i: usize| &blob[i * STATE_CHUNK..(i + 1) * STATE_CHUNK];
    assert_eq!(
        d.chunk(192, blob.len(), c(1)),
        transfer_err(TransferError::OutOfOrder { expected: 0 })
    );
    assert_eq!(d.chunk(0, blob.len(), c(0)), ResponseBody::Ack);
    assert_eq!(
        d.chunk(0, blob.len() + 1, c(0)),
        ResponseBody::Ack,
        "offset 0 begins a new check pass"
    );
    assert_eq!(
        d.chunk(192, blob.len(), c(1)),
        transfer_err(TransferError::Inconsistent)
    );
    assert_eq!(
        d.chunk(192, blob.len(), c(1)),
        transfer_err(TransferError::OutOfOrder { expected: 0 }),
        "after Inconsistent"
    );
    // Under way: the expected offset, and the transfer goes on.
    assert_eq!(d.chunk(0, blob.len(), c(0)), ResponseBody::Ack);
    assert_eq!(
        d.chunk(384, blob.len(), c(2)),
        transfer_err(TransferError::OutOfOrder { expected: 192 })
    );
    let rest: Vec<_> = blob
        .chunks(STATE_CHUNK)
        .enumerate()
        .skip(1)
        .map(|(i, ch)| d.chunk(i * STATE_CHUNK, blob.len(), ch))
        .collect();
    assert_eq!(rest, acks(rest.len()));
    assert_eq!(d.pass(&blob), acks(blob.len().div_ceil(STATE_CHUNK)));
    assert_eq!(d.digest(), src.digest());
    must_say("and 0 when no transfer is under way (none begun, or ended by a refusal, by `Inconsistent`, by a completed import or by a request between the passes). `OutOfOrder` does not end a transfer under way");
}

/// Item 12: a list longer than its capacity is `Decode`, except a
/// `Decide` of more than N candidates.
#[test]
fn item_12_too_long_lists() {
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    // The device reads the list's length first: a Decide announcing 9
    // candidates (here followed by none; 9 would not fit a frame).
    d.seq += 1;
    let mut out = [0u8; 64];
    let f = frame::encode_payload(&[d.seq as u8, 3, 9], &mut out)
        .unwrap()
        .to_vec();
    let r = send_frame(&mut d.svc, &f);
    assert_eq!(
        r.body,
        ResponseBody::Error(WireError::Handler(HandlerError::Decide(
            DecideError::TooManyCandidates {
                given: 9,
                capacity: 8
            }
        )))
    );
    // A PutState chunk of 193 bytes: seq, tag 6, offset 0, total 193, len 193.
    d.seq += 1;
    let mut payload = vec![d.seq as u8, 6, 0, 0xC1, 0x01, 0xC1, 0x01];
    payload.extend([1u8; 193]);
    let mut out = [0u8; 512];
    let f = frame::encode_payload(&payload, &mut out).unwrap().to_vec();
    let r = send_frame(&mut d.svc, &f);
    assert_eq!(
        r.body,
        ResponseBody::Error(WireError::Handler(HandlerError::Decode))
    );
    must_say("A length above the capacity `CAP` is a decode error (`Handler(Decode)`), with one exception: a `Decide` whose candidate list is longer than N is answered `Decide(TooManyCandidates { given, capacity })`");
}

/// Item 13: `Hello`'s answer is not cached: the next request with its
/// `seq` is applied.
#[test]
fn item_13_hello_is_not_cached() {
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    let hello = frame_of(&Request::<N, F> {
        seq: 40,
        body: RequestBody::Hello {
            protocol: PROTOCOL_VERSION,
        },
    });
    assert!(matches!(
        send_frame(&mut d.svc, &hello).body,
        ResponseBody::Info(_)
    ));
    let stats = frame_of(&Request::<N, F> {
        seq: 40,
        body: RequestBody::Stats,
    });
    let ResponseBody::Stats(s) = send_frame(&mut d.svc, &stats).body else {
        panic!("the Stats after a Hello with its seq was not applied")
    };
    assert_eq!(s.duplicates, 0);
    must_say("The request after a `Hello` is applied even if it reuses the `Hello`'s `seq`");
}

/// Item 13: a second `Decide` replaces the pending one.
#[test]
fn item_13_a_second_decide_replaces_the_pending_one() {
    let mut rng = Rng::new(3);
    let a = random_step::<N, F>(&mut rng, 0.0);
    let b = random_step::<N, F>(&mut rng, 0.0);
    let mut d = Dev::new(Fw::new(Config::default()).unwrap());
    assert!(matches!(d.call(decide_body(&a)), ResponseBody::Scores(_)));
    assert!(matches!(d.call(decide_body(&b)), ResponseBody::Scores(_)));
    assert_eq!(d.svc.adapter().pending(), Some(&b[..]));
    let outcome = Outcome::moved(0, [0.5; 4]);
    let ResponseBody::Update(got) = d.call(RequestBody::Observe(outcome)) else {
        panic!()
    };
    let mut only_b = Fw::new(Config::default()).unwrap();
    only_b.decide(&b).unwrap();
    let want = only_b.observe(&outcome).unwrap();
    assert_eq!(format!("{got:?}"), format!("{want:?}"));
    must_say("(a second `Decide` before its `Observe` replaces it)");
}

/// Item 13: `delta` and `candidate_drift` are `Some` for every proposal
/// with finite candidate parameters (`Warmup` included), `None` for skips;
/// when the credit is weak and the drift too high at once, `WeakCredit`.
#[test]
fn item_13_report_options_and_the_skip_reason_order() {
    let mut rng = Rng::new(13);
    let mut a = Fw::new(Config {
        delta_a: 0.0501,
        delta_kl: 0.987,
        warmup: 8,
        ..Config::default()
    })
    .unwrap();
    let (mut warmup, mut skips, mut proposals) = (0, 0, 0);
    for _ in 0..400 {
        let step = random_step::<N, F>(&mut rng, 0.2);
        let s = a.decide(&step).unwrap();
        let r = a
            .observe(&random_outcome(&mut rng, &step, &s.probs))
            .unwrap();
        match r.outcome {
            UpdateOutcome::Skipped(_) => {
                skips += 1;
                assert!(r.delta.is_none() && r.candidate_drift.is_none(), "{r:?}");
            }
            UpdateOutcome::RolledBack(cgpi_core::RollbackReason::NonFinite) => {
                assert!(r.delta.is_none() && r.candidate_drift.is_none(), "{r:?}");
            }
            UpdateOutcome::RolledBack(reason) => {
                proposals += 1;
                warmup += usize::from(reason == cgpi_core::RollbackReason::Warmup);
                assert!(r.delta.is_some() && r.candidate_drift.is_some(), "{r:?}");
            }
            UpdateOutcome::Retained => {
                proposals += 1;
                assert!(r.delta.is_some() && r.candidate_drift.is_some(), "{r:?}");
            }
        }
    }
    assert!(
        warmup > 0 && skips > 0 && proposals > warmup,
        "{warmup} {skips} {proposals}"
    );
    // Weak credit (delta_a beyond any credit) and drift above delta_kl = 0
    // at once: WeakCredit.
    // The trained adapter under delta_a = 1e30 and delta_kl = 0 (its
    // blob's configuration edited, and sealed again).
    let mut blob = blob_of(&a);
    for (from, to) in [(0.0501f32, 1e30f32), (0.987, 0.0)] {
        let at = blob[..128]
            .windows(4)
            .position(|w| w == from.to_le_bytes())
            .unwrap();
        blob[at..at + 4].copy_from_slice(&to.to_le_bytes());
    }
    let mut w = Fw::from_state(&seal(blob)).unwrap();
    assert_eq!((w.config().delta_a, w.config().delta_kl), (1e30, 0.0));
    let mut both = 0;
    for _ in 0..100 {
        let step = random_step::<N, F>(&mut rng, 0.2);
        let s = w.decide(&step).unwrap();
        let r = w
            .observe(&random_outcome(&mut rng, &step, &s.probs))
            .unwrap();
        assert_eq!(r.outcome, UpdateOutcome::Skipped(SkipReason::WeakCredit));
        both += usize::from(r.drift > 0.0);
    }
    assert!(
        both > 0,
        "no step had both a weak credit and a drift above 0"
    );
    must_say("when the credit is weak and the drift too high at once, the reason is `WeakCredit`");
    must_say("`delta` and `candidate_drift` are `Some` for every proposal whose candidate parameters are finite (`Retained`, and `RolledBack` for `Warmup`, `Verification` or `CandidateKl`");
}
