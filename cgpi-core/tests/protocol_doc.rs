//! PROTOCOL.md cannot rot: every golden frame in it (a fenced block
//! ```` ```golden NAME ````) is parsed out of the document and compared with
//! the encoder's output for the message named here, and every message named
//! here has its block in the document. The payload bytes are checked too:
//! the document's COBS and CRC are decoded by an independent bitwise CRC.
//!
//! `CGPI_PRINT_GOLDEN=1 cargo test -p cgpi-core --test protocol_doc -- --nocapture`
//! prints the blocks (to write the document after a deliberate change).

use cgpi_core::state::StatePart;
use cgpi_core::wire::frame;
use cgpi_core::wire::*;
use cgpi_core::*;

const N: usize = 8;
const F: usize = 8;

fn enc<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    let mut scratch = [0u8; 2048];
    let mut out = [0u8; 2048];
    frame::encode(msg, &mut scratch, &mut out).unwrap().to_vec()
}

fn rq(seq: u32, body: RequestBody<N, F>) -> Vec<u8> {
    enc(&Request { seq, body })
}

fn rs(seq: Option<u32>, body: ResponseBody<N>) -> Vec<u8> {
    enc(&Response { seq, body })
}

fn herr(seq: u32, e: HandlerError) -> Vec<u8> {
    rs(Some(seq), ResponseBody::Error(WireError::Handler(e)))
}

/// A configuration written out field by field (not `Config::default()`,
/// so that a change of defaults does not change the document).
fn config() -> Config {
    Config {
        seed: 0x0C6B_1D5E_ED00_0001,
        alpha: 2.0,
        evidence: EvidenceStats {
            mu: [0.0; 4],
            sigma: [1.0; 4],
            eps: 1e-6,
        },
        signal: SignalVariant::Cgpi,
        kappa: 0.5,
        a_max: 2.0,
        delta_a: 0.1,
        delta_kl: 1.0,
        delta_keep: 0.0,
        lambda_kl: 0.1,
        lambda_reg: 1e-4,
        optimizer: Optimizer::Sgd { lr: 0.01 },
        warmup: 4,
        protocol: Protocol::Continual,
        ablation: Ablation::FULL,
    }
}

/// The named golden messages of PROTOCOL.md.
fn golden() -> Vec<(&'static str, Vec<u8>)> {
    let mut chunk = heapless::Vec::<u8, STATE_CHUNK>::new();
    chunk.extend_from_slice(b"CGPI").unwrap();
    let stop = Candidate::stop(0.5, [1.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0; 4]);
    let mv = Candidate::movement(-1.0, [0.25; F], [1.0, 0.0, 0.5, -0.5]);
    let mut two = heapless::Vec::<Candidate<F>, N>::new();
    two.extend_from_slice(&[mv, stop]).unwrap();
    let mut logits = heapless::Vec::<f32, N>::new();
    logits.extend_from_slice(&[0.5, -1.0]).unwrap();
    let mut probs = heapless::Vec::<f32, N>::new();
    probs.extend_from_slice(&[0.75, 0.25]).unwrap();
    vec![
        (
            "hello",
            rq(
                1,
                RequestBody::Hello {
                    protocol: PROTOCOL_VERSION,
                },
            ),
        ),
        (
            "info",
            rs(
                Some(1),
                ResponseBody::Info(Info {
                    protocol: PROTOCOL_VERSION,
                    numerics_version: 2,
                    firmware: [0, 1, 0],
                    dims: [8, 8, 8, 4, 32],
                    max_request_frame: 438,
                    max_response_frame: 227,
                    config_digest: 0x0123_4567_89AB_CDEF,
                    state_digest: 0xFEDC_BA98_7654_3210,
                    boot: 1,
                }),
            ),
        ),
        ("configure", rq(2, RequestBody::Configure(config()))),
        ("ack", rs(Some(300), ResponseBody::Ack)),
        ("begin_episode", rq(3, RequestBody::BeginEpisode)),
        ("decide", rq(4, RequestBody::Decide(two))),
        (
            "scores",
            rs(
                Some(4),
                ResponseBody::Scores(Scores {
                    logits,
                    probs,
                    drift: 0.125,
                }),
            ),
        ),
        (
            "observe",
            rq(
                7,
                RequestBody::Observe(Outcome::moved(2, [1.0, 0.0, -1.0, 0.5])),
            ),
        ),
        (
            "update",
            rs(
                Some(7),
                ResponseBody::Update(UpdateReport {
                    credit_kind: CreditKind::Movement,
                    credit: 0.5,
                    clipped_credit: 0.5,
                    drift: 0.25,
                    outcome: UpdateOutcome::RolledBack(RollbackReason::Verification),
                    delta: Some(-0.125),
                    candidate_drift: None,
                    inserted: true,
                    memory_len: 3,
                }),
            ),
        ),
        ("get_state", rq(8, RequestBody::GetState { offset: 192 })),
        (
            "state_chunk",
            rs(
                Some(8),
                ResponseBody::StateChunk {
                    offset: 0,
                    total: 1000,
                    digest: 0x0123_4567_89AB_CDEF,
                    chunk: chunk.clone(),
                },
            ),
        ),
        (
            "put_state",
            rq(
                9,
                RequestBody::PutState {
                    offset: 0,
                    total: 1000,
                    chunk,
                },
            ),
        ),
        ("reset", rq(10, RequestBody::Reset)),
        ("stats_request", rq(11, RequestBody::Stats)),
        (
            "stats",
            rs(
                Some(11),
                ResponseBody::Stats(Stats {
                    frames_ok: 200,
                    frames_bad: 1,
                    duplicates: 2,
                    errors: [0, 1, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0, 0],
                    decisions: 100,
                    observations: 99,
                    proposals: 40,
                    retained: 12,
                }),
            ),
        ),
        (
            "error_crc",
            rs(None, ResponseBody::Error(WireError::Link(LinkError::Crc))),
        ),
        (
            "error_unsupported_protocol",
            herr(
                1,
                HandlerError::UnsupportedProtocol {
                    device: PROTOCOL_VERSION,
                    host: 2,
                },
            ),
        ),
        (
            "error_too_many_candidates",
            herr(
                5,
                HandlerError::Decide(DecideError::TooManyCandidates {
                    given: 9,
                    capacity: 8,
                }),
            ),
        ),
        (
            "error_config",
            herr(
                2,
                HandlerError::Config(ConfigError {
                    field: ConfigField::EvidenceSigma(3),
                }),
            ),
        ),
        (
            "error_state_dimension_mismatch",
            herr(
                9,
                HandlerError::State(StateError::DimensionMismatch {
                    found: [4, 8, 8, 4, 32],
                    expected: [8, 8, 8, 4, 32],
                }),
            ),
        ),
        (
            "error_state_corrupt_memory",
            herr(
                9,
                HandlerError::State(StateError::Corrupt(StatePart::Memory)),
            ),
        ),
        (
            "error_state_checksum",
            herr(
                9,
                HandlerError::State(StateError::Checksum {
                    found: 0x0123_4567,
                    computed: 0x89AB_CDEF,
                }),
            ),
        ),
        (
            "error_transfer_out_of_order",
            herr(
                9,
                HandlerError::Transfer(TransferError::OutOfOrder { expected: 192 }),
            ),
        ),
        (
            "error_state_changed",
            herr(12, HandlerError::State(StateError::Changed)),
        ),
        (
            "error_transfer_interrupted",
            herr(13, HandlerError::Transfer(TransferError::Interrupted)),
        ),
    ]
}

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Every ```` ```golden NAME ```` block of the document: name and bytes.
fn blocks(doc: &str) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut lines = doc.lines();
    while let Some(line) = lines.next() {
        let Some(name) = line.trim().strip_prefix("```golden ") else {
            continue;
        };
        let mut bytes = Vec::new();
        for l in lines.by_ref() {
            if l.trim() == "```" {
                break;
            }
            for tok in l.split_whitespace() {
                bytes.push(
                    u8::from_str_radix(tok, 16)
                        .unwrap_or_else(|_| panic!("block {name}: `{tok}` is not a hex byte")),
                );
            }
        }
        out.push((name.trim().to_string(), bytes));
    }
    out
}

/// Bitwise CRC-32/ISO-HDLC, independent of the `crc` crate.
fn crc32_bitwise(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// COBS decoding as the document describes it (independent of the crate).
fn cobs_decode(frame: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < frame.len() {
        let code = usize::from(frame[i]);
        assert!(code > 0 && i + code <= frame.len(), "bad COBS");
        out.extend_from_slice(&frame[i + 1..i + code]);
        i += code;
        if code < 0xFF && i < frame.len() {
            out.push(0);
        }
    }
    out
}

#[test]
fn every_golden_frame_in_protocol_md_is_what_the_encoder_writes() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/PROTOCOL.md"))
        .expect("PROTOCOL.md");
    let want = golden();
    if std::env::var_os("CGPI_PRINT_GOLDEN").is_some() {
        for (name, bytes) in &want {
            println!("```golden {name}\n{}\n```\n", hex(bytes));
        }
    }
    let got = blocks(&doc);
    let names: Vec<&str> = got.iter().map(|(n, _)| n.as_str()).collect();
    for (name, bytes) in &want {
        let Some((_, doc_bytes)) = got.iter().find(|(n, _)| n == name) else {
            panic!("PROTOCOL.md has no golden block `{name}` (it has {names:?})")
        };
        assert_eq!(
            hex(doc_bytes),
            hex(bytes),
            "PROTOCOL.md golden block `{name}` differs from the encoder"
        );
        // The document's bytes are a frame: COBS, CRC-32 little-endian, 0x00.
        assert_eq!(doc_bytes.last(), Some(&0), "{name}: no delimiter");
        let raw = cobs_decode(&doc_bytes[..doc_bytes.len() - 1]);
        let (payload, crc) = raw.split_at(raw.len() - 4);
        assert_eq!(crc32_bitwise(payload).to_le_bytes(), crc, "{name}: CRC");
    }
    for (name, _) in &got {
        assert!(
            want.iter().any(|(n, _)| n == name),
            "PROTOCOL.md golden block `{name}` is not checked by this test"
        );
    }
    assert!(got.len() >= 20);
}

/// The sizes the document states for the firmware profile.
#[test]
fn sizes_stated_in_protocol_md_are_the_firmware_profile_s() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/PROTOCOL.md"))
        .expect("PROTOCOL.md");
    let rx = request_frame_len::<8, 8>();
    let tx = response_frame_len::<8>();
    let sentence = format!("`max_request_frame` = {rx} and `max_response_frame` = {tx}");
    assert!(doc.contains(&sentence), "PROTOCOL.md must say: {sentence}");
    assert!(doc.contains(&format!(
        "# CGPI serial protocol, version {PROTOCOL_VERSION}"
    )));
    let part = format!(
        "{} bytes for the firmware profile and {} at the\nreference dimensions",
        thousands(cgpi_core::wire::state_part_len::<8, 8, 8, 32>()),
        thousands(cgpi_core::wire::state_part_len::<16, 16, 16, 64>()),
    );
    assert!(doc.contains(&part), "PROTOCOL.md must say: {part}");
}

/// `1362` as the document writes it, `1 362`.
fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}
