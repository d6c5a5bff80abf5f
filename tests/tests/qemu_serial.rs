//! End to end over a real tty, on both boards the firmware is built for
//! (the QEMU-board image on `mps2-an386`, the Nucleo-F446RE image on
//! `netduinoplus2`): the protocol UART on a pty, the host opening the pty
//! with the `serialport` crate (the code path of a real `/dev/ttyACM0`). Every `Scores` and `Update` from the device must be
//! bit-identical to the in-process core, and every malformed input must get
//! its error response while the device keeps serving with its state intact.

use std::time::Duration;

use cgpi_core::wire::{
    self, frame, HandlerError, LinkError, Request, RequestBody, ResponseBody, WireError,
};
use cgpi_core::{
    Adapter, Candidate, CandidateKind, DecideError, ObserveError, Outcome, RollbackReason,
    UpdateOutcome,
};
use cgpi_host::link::{Link, LinkError as HostError, LinkOptions, SerialTransport};
use cgpi_tests::stream::{lively_config, Stream};
use cgpi_tests::Board;

const N: usize = 8;
const F: usize = 8;
type Local = Adapter<N, F, 8, 32>;
type DeviceLink = Link<SerialTransport, N, F>;

fn bits<T: serde::Serialize>(v: &T) -> Vec<u8> {
    postcard::to_allocvec(v).unwrap()
}

fn connect(qemu: &cgpi_tests::Qemu) -> DeviceLink {
    let transport =
        SerialTransport::open(&qemu.pty, 115_200).expect("open the pty as a serial port");
    // The first Hello may be sent before the firmware enabled its UART:
    // the link re-sends it (same sequence number) until its deadline.
    let options = LinkOptions::default();
    Link::connect(transport, options).expect("handshake with the firmware")
}

fn device_digest(link: &mut DeviceLink) -> u64 {
    link.hello().expect("hello").state_digest
}

fn device_error(r: Result<impl std::fmt::Debug, HostError>) -> WireError {
    match r {
        Err(HostError::Device(e)) => e,
        other => panic!("expected a device error, got {other:?}"),
    }
}

fn encode<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    let mut scratch = vec![0u8; 4096];
    let mut out = vec![0u8; 4096];
    frame::encode(msg, &mut scratch, &mut out).unwrap().to_vec()
}

#[test]
fn mps2_an386_firmware_over_a_pty_matches_the_core_and_survives_bad_input() {
    matches_the_core_and_survives_bad_input(&cgpi_tests::mps2_an386());
}

#[test]
fn nucleo_firmware_on_netduinoplus2_matches_the_core_and_survives_bad_input() {
    matches_the_core_and_survives_bad_input(&cgpi_tests::netduinoplus2());
}

fn matches_the_core_and_survives_bad_input(board: &Board) {
    let qemu = cgpi_tests::boot(board);
    // Every request has a timeout, so a silent device fails the test rather than hanging it.
    let mut link = connect(&qemu);
    let info = *link.info().unwrap();
    assert_eq!(info.dims, [8, 8, 8, 4, 32]);
    assert_eq!(info.protocol, wire::PROTOCOL_VERSION);

    // ---- 600 steps over 50 episodes, bit for bit against the core ----
    let config = lively_config();
    link.configure(config).unwrap();
    let mut local = Local::new(config).unwrap();
    assert_eq!(device_digest(&mut link), local.digest());
    let mut stream = Stream::new(0x5EED_0003);
    let mut buf = [Candidate::movement(0.0, [0.0; F], [0.0; 4]); N];
    let (mut stops, mut retained, mut rollbacks) = (0, 0, [0u32; 4]);
    for i in 0..600 {
        if i % 12 == 0 {
            link.begin_episode().unwrap();
            local.begin_episode();
        }
        let n = stream.step(&mut buf);
        let step = &buf[..n];
        let device_scores = link.decide(step).unwrap();
        let local_scores = local.decide(step).unwrap();
        assert_eq!(
            bits(&device_scores),
            bits(&local_scores),
            "step {i}: scores differ"
        );
        let outcome = stream.outcome(step, &local_scores.probs);
        if step[usize::from(outcome.action)].kind == CandidateKind::Stop {
            stops += 1;
        }
        let device_report = link.observe(&outcome).unwrap();
        let local_report = local.observe(&outcome).unwrap();
        assert_eq!(
            bits(&device_report),
            bits(&local_report),
            "step {i}: update reports differ"
        );
        match local_report.outcome {
            UpdateOutcome::Retained => retained += 1,
            UpdateOutcome::RolledBack(r) => rollbacks[r.index()] += 1,
            UpdateOutcome::Skipped(_) => {}
        }
    }
    assert!(
        stops > 0 && retained > 0,
        "stops {stops}, retained {retained}"
    );
    for r in RollbackReason::ALL {
        assert!(
            rollbacks[r.index()] > 0,
            "no {r:?} rollback in the stream: {rollbacks:?}"
        );
    }
    let digest = local.digest();
    assert_eq!(device_digest(&mut link), digest);
    let (blob, blob_digest) = link.get_state().unwrap();
    assert_eq!(blob_digest, digest);
    let mut expect = vec![0u8; local.state_len()];
    assert_eq!(blob, local.export_state(&mut expect).unwrap());

    // ---- malformed input: its error, the device keeps serving, state unchanged ----
    // Wait for the expected answers, then for a quiet line (robust under load).
    let (quiet, max) = (Duration::from_millis(300), Duration::from_secs(5));
    // Random garbage (with delimiters in it): only link errors come back.
    let mut rng = 0x1234_5678u64;
    let garbage: Vec<u8> = (0..600)
        .map(|_| {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            // A delimiter now and then, so the garbage forms many bad frames.
            if rng.is_multiple_of(40) {
                0
            } else {
                (rng % 256) as u8
            }
        })
        .chain([0])
        .collect();
    let answers = link.send_raw(&garbage, 1, quiet, max).unwrap();
    assert!(!answers.is_empty());
    for a in &answers {
        let r = a.as_ref().expect("a well-formed error frame");
        assert!(
            r.seq.is_none() && matches!(r.body, ResponseBody::Error(WireError::Link(_))),
            "{r:?}"
        );
    }
    assert_eq!(device_digest(&mut link), digest);

    // Truncated frame, flipped CRC bit, oversize frame.
    let frame_bytes = encode(&Request::<N, F> {
        seq: 900_001,
        body: RequestBody::Stats,
    });
    let mut truncated = frame_bytes[..frame_bytes.len() / 2].to_vec();
    truncated.push(0);
    let mut flipped = frame_bytes.clone();
    flipped[2] ^= 0x04;
    let mut oversize = vec![0x42u8; info.max_request_frame as usize + 64];
    oversize.push(0);
    for (name, bytes, want) in [
        ("truncated", truncated, None),
        ("flipped CRC", flipped, Some(LinkError::Crc)),
        ("oversize", oversize, Some(LinkError::Oversize)),
    ] {
        let answers = link.send_raw(&bytes, 1, quiet, max).unwrap();
        assert_eq!(answers.len(), 1, "{name}: {answers:?}");
        let r = answers[0].as_ref().unwrap();
        match (&r.body, want) {
            (ResponseBody::Error(WireError::Link(e)), Some(w)) => assert_eq!(*e, w, "{name}"),
            (ResponseBody::Error(WireError::Link(_)), None) => {}
            other => panic!("{name}: {other:?}"),
        }
        assert_eq!(device_digest(&mut link), digest, "{name} changed the state");
    }

    // Bad requests through the normal path.
    let mut nan = buf;
    nan[0].features[2] = f32::NAN;
    assert!(matches!(
        device_error(link.decide(&nan[..3])),
        WireError::Handler(HandlerError::Decide(DecideError::NonFinite { .. }))
    ));
    let mut inf = buf;
    inf[1].evidence[0] = f32::INFINITY;
    assert!(matches!(
        device_error(link.decide(&inf[..3])),
        WireError::Handler(HandlerError::Decide(DecideError::NonFinite { .. }))
    ));
    let two_stops = [
        Candidate::stop(0.0, [0.0; F], [0.0; 4]),
        Candidate::stop(0.5, [0.0; F], [0.0; 4]),
    ];
    assert_eq!(
        device_error(link.decide(&two_stops)),
        WireError::Handler(HandlerError::Decide(DecideError::MultipleStops))
    );
    // Too many candidates: the host's Link refuses those itself, so send the
    // frame of a wider message type as raw bytes. It is longer than any
    // request frame: refused at the link layer with `seq: None` (no CRC
    // verified the bytes that would name it).
    let many: Vec<Candidate<F>> = (0..N + 1)
        .map(|j| Candidate::movement(j as f32, [0.0; F], [0.0; 4]))
        .collect();
    let wide = encode(&Request::<{ N + 1 }, F> {
        seq: 900_002,
        body: RequestBody::Decide(heapless::Vec::from_slice(&many).unwrap()),
    });
    let answers = link.send_raw(&wide, 1, quiet, max).unwrap();
    let r = answers[0].as_ref().unwrap();
    assert_eq!(r.seq, None);
    assert_eq!(
        r.body,
        ResponseBody::Error(WireError::Link(LinkError::Oversize))
    );
    // Observe before decide.
    assert_eq!(
        device_error(link.observe(&Outcome::stopped(0))),
        WireError::Handler(HandlerError::WrongPhase)
    );
    assert_eq!(device_digest(&mut link), digest);
    // A bad action index for a pending decision (the decision itself changes the state).
    let n = stream.step(&mut buf);
    link.decide(&buf[..n]).unwrap();
    local.decide(&buf[..n]).unwrap();
    let pending = local.digest();
    assert_eq!(device_digest(&mut link), pending);
    assert_eq!(
        device_error(link.observe(&Outcome::moved(200, [0.0; 4]))),
        WireError::Handler(HandlerError::Observe(ObserveError::ActionOutOfRange {
            action: 200,
            candidates: n as u8
        }))
    );
    assert_eq!(device_digest(&mut link), pending);
    // Still serving: the pending step completes identically on both sides.
    let o = stream.outcome(&buf[..n], &local.score(&buf[..n]).unwrap().probs);
    assert_eq!(
        bits(&link.observe(&o).unwrap()),
        bits(&local.observe(&o).unwrap())
    );
    assert_eq!(device_digest(&mut link), local.digest());

    // The device counted it all.
    let stats = link.stats().unwrap();
    assert!(stats.frames_bad >= 3, "{stats:?}");
    assert!(
        stats.errors[wire::ErrorKind::Decide as usize] >= 3,
        "{stats:?}"
    );
    assert!(
        stats.errors[wire::ErrorKind::WrongPhase as usize] >= 1,
        "{stats:?}"
    );
    drop(link);
    drop(qemu);
}
