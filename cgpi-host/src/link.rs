//! The host end of the wire protocol: a [`Link`] to a CGPI device over any
//! byte transport.
//!
//! Owns: sequence numbers, per-request timeouts, retries that reuse the
//! sequence number (the device answers a repeat from its cache, so a retry
//! is never applied twice), resynchronisation after garbage, the handshake,
//! reboot detection (a device without a session answers `NoSession`, which
//! becomes [`LinkError::Rebooted`]; what to do then is the
//! [`crate::engine::Recorder`]'s) and a typed error for every failure. Must not touch: the method; results
//! are whatever the device computed.

use std::fmt;
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use cgpi_core::wire::frame;
use cgpi_core::wire::{
    HandlerError, Info, Request, RequestBody, Response, ResponseBody, Stats, WireError,
    PROTOCOL_VERSION, STATE_CHUNK,
};
use cgpi_core::{Candidate, Config, Outcome, Scores, StateError, UpdateReport};

/// A byte pipe to a device: a serial port, a pty, or an in-process service.
pub trait Transport {
    /// Sends all of `bytes`.
    fn send(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Reads what is available into `buf`, waiting at most about `wait`;
    /// `Ok(0)` when nothing arrived.
    fn recv(&mut self, buf: &mut [u8], wait: Duration) -> io::Result<usize>;
}

/// A serial port opened with the `serialport` crate (a USB CDC device, a UART
/// adapter, or a pty).
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
}

impl SerialTransport {
    /// Opens `path` at `baud` in raw 8N1 mode.
    pub fn open(path: &str, baud: u32) -> Result<Self, LinkError> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(20))
            .open()
            .map_err(|e| LinkError::Open(format!("{path}: {e}")))?;
        Ok(SerialTransport { port })
    }
}

impl Transport for SerialTransport {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.port.write_all(bytes)?;
        self.port.flush()
    }

    fn recv(&mut self, buf: &mut [u8], wait: Duration) -> io::Result<usize> {
        self.port
            .set_timeout(wait.max(Duration::from_millis(1)))
            .map_err(io::Error::other)?;
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e)
                if e.kind() == io::ErrorKind::TimedOut || e.kind() == io::ErrorKind::WouldBlock =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }
}

/// Everything that can go wrong on the host side of a link.
#[derive(Debug)]
pub enum LinkError {
    /// The transport could not be opened.
    Open(String),
    /// An I/O error on the transport.
    Io(io::Error),
    /// No response to request `seq` after every attempt.
    Timeout { seq: u32, attempts: u32 },
    /// The device answered with an error code.
    Device(WireError),
    /// The device speaks another protocol version.
    VersionMismatch { device: u16, host: u16 },
    /// The device computes with another version of the numerics
    /// (`cgpi_core::NUMERICS_VERSION`): its results would not be this host's.
    NumericsMismatch { device: u16, host: u16 },
    /// The device was built for other capacities than this host's types.
    DimensionMismatch { device: [u16; 5], host: [u16; 2] },
    /// The device answered something that does not fit the request.
    UnexpectedResponse(String),
    /// The device has no session: it rebooted since the last handshake
    /// (`NoSession`). Nothing of the request was applied; the device runs
    /// the adapter it booted with until the host restores its state.
    Rebooted,
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::Open(s) => write!(f, "cannot open the device: {s}"),
            LinkError::Io(e) => write!(f, "link I/O error: {e}"),
            LinkError::Timeout { seq, attempts } => {
                write!(f, "no response to request {seq} after {attempts} attempt(s)")
            }
            LinkError::Device(e) => write!(f, "device error: {e}"),
            LinkError::VersionMismatch { device, host } => {
                write!(f, "device speaks protocol version {device}, this host {host}")
            }
            LinkError::NumericsMismatch { device, host } => write!(
                f,
                "device computes with numerics version {device}, this host with {host}"
            ),
            LinkError::DimensionMismatch { device, host } => write!(
                f,
                "device capacities [N, F, H, K, M] = {device:?} do not match this host's N, F = {host:?}"
            ),
            LinkError::UnexpectedResponse(s) => write!(f, "unexpected response: {s}"),
            LinkError::Rebooted => f.write_str(
                "the device has rebooted since the handshake (it answered NoSession); its state is the one it booted with",
            ),
        }
    }
}

impl std::error::Error for LinkError {}

impl From<io::Error> for LinkError {
    fn from(e: io::Error) -> Self {
        LinkError::Io(e)
    }
}

/// Timeouts and retries.
#[derive(Clone, Copy, Debug)]
pub struct LinkOptions {
    /// How long to wait for each response.
    pub timeout: Duration,
    /// Extra attempts after the first, each with the same sequence number.
    pub retries: u32,
}

impl Default for LinkOptions {
    fn default() -> Self {
        LinkOptions {
            timeout: Duration::from_secs(2),
            retries: 2,
        }
    }
}

/// Splits a byte stream into decoded, CRC-checked response payloads.
#[derive(Default)]
struct ResponseReader {
    partial: Vec<u8>,
}

impl ResponseReader {
    /// Adds bytes; returns every complete frame's decode result.
    fn feed<const N: usize>(&mut self, bytes: &[u8]) -> Vec<Result<Response<N>, String>> {
        let mut out = Vec::new();
        for &b in bytes {
            if b != frame::DELIMITER {
                self.partial.push(b);
                continue;
            }
            if self.partial.is_empty() {
                continue;
            }
            let mut raw = std::mem::take(&mut self.partial);
            let decoded = frame::decode_frame(&mut raw)
                .map_err(|e| format!("response frame: {e:?}"))
                .and_then(|body| {
                    frame::decode::<Response<N>>(body).map_err(|e| format!("response payload: {e}"))
                });
            out.push(decoded);
        }
        out
    }
}

/// A link to a device with capacities `N` (candidates) and `F` (features).
pub struct Link<T: Transport, const N: usize, const F: usize> {
    transport: T,
    options: LinkOptions,
    next_seq: u32,
    reader: ResponseReader,
    info: Option<Info>,
    /// Responses that arrived for no pending request (stale or to garbage).
    pub stray_frames: u64,
    /// Requests sent again (same `seq`) after a damaged or unverifiable
    /// answer, without waiting for the timeout.
    pub early_resends: u64,
    /// Attempts that waited the whole timeout (no answer at all).
    pub timeouts: u64,
}

impl<T: Transport, const N: usize, const F: usize> Link<T, N, F> {
    /// Wraps a transport without talking to the device.
    pub fn new(transport: T, options: LinkOptions) -> Self {
        Link {
            transport,
            options,
            next_seq: 1,
            reader: ResponseReader::default(),
            info: None,
            stray_frames: 0,
            early_resends: 0,
            timeouts: 0,
        }
    }

    /// Wraps a transport and performs the handshake.
    pub fn connect(transport: T, options: LinkOptions) -> Result<Self, LinkError> {
        let mut link = Self::new(transport, options);
        // A lone delimiter ends any half frame left on the line.
        link.transport.send(&[frame::DELIMITER])?;
        link.hello()?;
        Ok(link)
    }

    /// The device's `Info` from the last handshake.
    pub fn info(&self) -> Option<&Info> {
        self.info.as_ref()
    }

    /// The transport back (e.g. to open a new link on the same device).
    pub fn into_transport(self) -> T {
        self.transport
    }

    /// The transport, for tests that inject raw bytes.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// `Hello`: checks protocol version and capacities.
    pub fn hello(&mut self) -> Result<Info, LinkError> {
        match self.call(RequestBody::Hello {
            protocol: PROTOCOL_VERSION,
        }) {
            Ok(ResponseBody::Info(info)) => {
                if info.protocol != PROTOCOL_VERSION {
                    return Err(LinkError::VersionMismatch {
                        device: info.protocol,
                        host: PROTOCOL_VERSION,
                    });
                }
                if info.numerics_version != cgpi_core::NUMERICS_VERSION {
                    return Err(LinkError::NumericsMismatch {
                        device: info.numerics_version,
                        host: cgpi_core::NUMERICS_VERSION,
                    });
                }
                if usize::from(info.dims[0]) != N || usize::from(info.dims[1]) != F {
                    return Err(LinkError::DimensionMismatch {
                        device: info.dims,
                        host: [N as u16, F as u16],
                    });
                }
                self.info = Some(info);
                Ok(info)
            }
            Err(LinkError::Device(WireError::Handler(
                cgpi_core::wire::HandlerError::UnsupportedProtocol { device, host },
            ))) => Err(LinkError::VersionMismatch { device, host }),
            Ok(other) => Err(LinkError::UnexpectedResponse(format!("{other:?} to Hello"))),
            Err(e) => Err(e),
        }
    }

    /// Sends one request and waits for its response, retrying with the same
    /// sequence number. An `Error` response becomes `LinkError::Device`,
    /// except `NoSession`, which becomes `LinkError::Rebooted`.
    pub fn call(&mut self, body: RequestBody<N, F>) -> Result<ResponseBody<N>, LinkError> {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1).max(1);
        let mut scratch = vec![0u8; 1 << 16];
        let mut out = vec![0u8; 1 << 16];
        let frame = frame::encode(&Request { seq, body }, &mut scratch, &mut out)
            .map_err(|e| LinkError::UnexpectedResponse(format!("request does not encode: {e:?}")))?
            .to_vec();
        let attempts = self.options.retries + 1;
        for _ in 0..attempts {
            self.transport.send(&frame)?;
            if let Some(resp) = self.wait_for(seq)? {
                return match resp {
                    ResponseBody::Error(WireError::Handler(
                        cgpi_core::wire::HandlerError::NoSession,
                    )) => Err(LinkError::Rebooted),
                    ResponseBody::Error(e) => Err(LinkError::Device(e)),
                    other => Ok(other),
                };
            }
        }
        Err(LinkError::Timeout { seq, attempts })
    }

    /// Reads until the response to `seq` arrives (`Some`), or a frame says
    /// that the request or its answer may have been lost (`None`, to re-send
    /// at once), or the timeout passes (`None`).
    ///
    /// Re-sending at once is safe: the retry carries the same `seq`, so a
    /// device that did apply the request answers the repeat from its cache
    /// (PROTOCOL.md, exactly-once) and the stale second answer is a stray
    /// frame later. Two kinds of frame trigger it:
    /// * an answer with `seq: None` (the device could not verify a frame:
    ///   maybe ours);
    /// * a frame that fails the CRC or does not decode here: an answer
    ///   damaged on the line, maybe ours, whose `seq` cannot be trusted.
    fn wait_for(&mut self, seq: u32) -> Result<Option<ResponseBody<N>>, LinkError> {
        let deadline = Instant::now() + self.options.timeout;
        let mut buf = [0u8; 512];
        loop {
            let now = Instant::now();
            if now >= deadline {
                self.timeouts += 1;
                return Ok(None);
            }
            let n = self
                .transport
                .recv(&mut buf, (deadline - now).min(Duration::from_millis(50)))?;
            let mut resend = false;
            for r in self.reader.feed::<N>(buf.get(..n).unwrap_or(&buf)) {
                match r {
                    Ok(Response { seq: Some(s), body }) if s == seq => return Ok(Some(body)),
                    Ok(Response {
                        seq: None,
                        body: ResponseBody::Error(_),
                    })
                    | Err(_) => {
                        self.stray_frames += 1;
                        resend = true;
                    }
                    Ok(_) => self.stray_frames += 1,
                }
            }
            if resend {
                self.early_resends += 1;
                return Ok(None);
            }
        }
    }

    /// Sends raw bytes (for tests that inject garbage) and collects the
    /// response frames: it returns once the line has been quiet for `quiet`
    /// after the last frame (or after sending, when `at_least` frames came),
    /// and at the latest after `max`.
    pub fn send_raw(
        &mut self,
        bytes: &[u8],
        at_least: usize,
        quiet: Duration,
        max: Duration,
    ) -> Result<Vec<Result<Response<N>, String>>, LinkError> {
        self.transport.send(bytes)?;
        let start = Instant::now();
        let mut last = start;
        let mut buf = [0u8; 512];
        let mut all = Vec::new();
        loop {
            let now = Instant::now();
            if now - start >= max || (all.len() >= at_least && now - last >= quiet) {
                return Ok(all);
            }
            let n = self.transport.recv(&mut buf, Duration::from_millis(20))?;
            let frames = self.reader.feed::<N>(buf.get(..n).unwrap_or(&buf));
            if !frames.is_empty() {
                last = Instant::now();
                all.extend(frames);
            }
        }
    }

    fn ack(&mut self, body: RequestBody<N, F>) -> Result<(), LinkError> {
        match self.call(body)? {
            ResponseBody::Ack => Ok(()),
            other => Err(LinkError::UnexpectedResponse(format!("{other:?}"))),
        }
    }

    /// `Configure`: a fresh adapter under `config`.
    pub fn configure(&mut self, config: Config) -> Result<(), LinkError> {
        self.ack(RequestBody::Configure(config))?;
        self.config_changed(&config);
        Ok(())
    }

    /// Keeps the handshake's `Info` current after the host changed the
    /// configuration (the digest the device would now report).
    fn config_changed(&mut self, config: &Config) {
        if let Some(info) = self.info.as_mut() {
            info.config_digest = cgpi_core::state::fnv1a(config);
        }
    }

    /// `BeginEpisode`.
    pub fn begin_episode(&mut self) -> Result<(), LinkError> {
        self.ack(RequestBody::BeginEpisode)
    }

    /// `Reset`: a fresh adapter under the current configuration.
    pub fn reset(&mut self) -> Result<(), LinkError> {
        self.ack(RequestBody::Reset)
    }

    /// `Decide`. More than `N` candidates is refused here, before sending.
    pub fn decide(&mut self, candidates: &[Candidate<F>]) -> Result<Scores<N>, LinkError> {
        let v = heapless::Vec::from_slice(candidates).map_err(|_| {
            LinkError::Device(WireError::Handler(cgpi_core::wire::HandlerError::Decide(
                cgpi_core::DecideError::TooManyCandidates {
                    given: candidates.len().min(usize::from(u16::MAX)) as u16,
                    capacity: N as u16,
                },
            )))
        })?;
        match self.call(RequestBody::Decide(v))? {
            ResponseBody::Scores(s) => Ok(s),
            other => Err(LinkError::UnexpectedResponse(format!(
                "{other:?} to Decide"
            ))),
        }
    }

    /// `Observe`.
    pub fn observe(&mut self, outcome: &Outcome) -> Result<UpdateReport, LinkError> {
        match self.call(RequestBody::Observe(*outcome))? {
            ResponseBody::Update(r) => Ok(r),
            other => Err(LinkError::UnexpectedResponse(format!(
                "{other:?} to Observe"
            ))),
        }
    }

    /// The digest of the device's current state (from a `GetState` of the
    /// first chunk: unlike `Hello`, it fails with `Rebooted` after a reboot).
    pub fn state_digest(&mut self) -> Result<u64, LinkError> {
        match self.call(RequestBody::GetState { offset: 0 })? {
            ResponseBody::StateChunk { digest, .. } => Ok(digest),
            other => Err(LinkError::UnexpectedResponse(format!(
                "{other:?} to GetState"
            ))),
        }
    }

    /// `Stats`.
    pub fn stats(&mut self) -> Result<Stats, LinkError> {
        match self.call(RequestBody::Stats)? {
            ResponseBody::Stats(s) => Ok(s),
            other => Err(LinkError::UnexpectedResponse(format!("{other:?} to Stats"))),
        }
    }

    /// The whole state blob and its digest, in `GetState` chunks. Restarts
    /// (up to three times) if the digest changes between chunks.
    pub fn get_state(&mut self) -> Result<(Vec<u8>, u64), LinkError> {
        for _ in 0..3 {
            let mut blob = Vec::new();
            let mut first_digest = None;
            loop {
                match self.call(RequestBody::GetState {
                    offset: blob.len() as u32,
                })? {
                    ResponseBody::StateChunk {
                        total,
                        digest,
                        chunk,
                        ..
                    } => {
                        if *first_digest.get_or_insert(digest) != digest {
                            break;
                        }
                        blob.extend_from_slice(&chunk);
                        if blob.len() >= total as usize || chunk.is_empty() {
                            return Ok((blob, digest));
                        }
                    }
                    other => {
                        return Err(LinkError::UnexpectedResponse(format!(
                            "{other:?} to GetState"
                        )))
                    }
                }
            }
        }
        Err(LinkError::UnexpectedResponse(
            "state kept changing during GetState".into(),
        ))
    }

    /// Uploads a state blob in `PutState` chunks, twice (PROTOCOL.md §7):
    /// the device checks the first pass and writes the second into its
    /// adapter, so a blob it refuses leaves its state as it was.
    ///
    /// A device that had finished checking an earlier upload of the same
    /// length (one this host abandoned between its passes) takes the first
    /// pass for that upload's apply pass and refuses it as `Changed`; the
    /// refusal ended its transfer, so the upload starts once more.
    pub fn put_state(&mut self, blob: &[u8]) -> Result<(), LinkError> {
        match self.put_state_passes(blob) {
            Err(LinkError::Device(WireError::Handler(HandlerError::State(
                StateError::Changed,
            )))) => self.put_state_passes(blob),
            other => other,
        }?;
        if let Ok(config) = crate::engine::config_of_blob(blob) {
            self.config_changed(&config);
        }
        Ok(())
    }

    /// Both passes of one upload.
    fn put_state_passes(&mut self, blob: &[u8]) -> Result<(), LinkError> {
        let total = blob.len() as u32;
        for _pass in 0..2 {
            let mut offset = 0usize;
            loop {
                let end = (offset + STATE_CHUNK).min(blob.len());
                let chunk = heapless::Vec::from_slice(blob.get(offset..end).unwrap_or(&[]))
                    .map_err(|_| LinkError::UnexpectedResponse("chunk".into()))?;
                self.ack(RequestBody::PutState {
                    offset: offset as u32,
                    total,
                    chunk,
                })?;
                offset = end;
                if offset >= blob.len() {
                    break;
                }
            }
        }
        Ok(())
    }
}

/// The device service running in this process: the same bytes as over a
/// wire, without one (tests, `--virtual` bridges, replays). The service's
/// capacities are erased: any profile's `DeviceService` fits.
pub struct InProcess {
    serve: Serve,
    outbox: std::collections::VecDeque<u8>,
}

/// Feeds request bytes to the service; its response frames go to the outbox.
type Serve = Box<dyn FnMut(&[u8], &mut std::collections::VecDeque<u8>)>;

impl InProcess {
    pub fn new<
        const N: usize,
        const F: usize,
        const H: usize,
        const M: usize,
        const RX: usize,
        const TX: usize,
        const S: usize,
    >(
        service: cgpi_core::wire::DeviceService<N, F, H, M, RX, TX, S>,
    ) -> Self {
        let mut service = Box::new(service);
        InProcess {
            serve: Box::new(move |bytes, outbox| service.receive_all(bytes, |f| outbox.extend(f))),
            outbox: Default::default(),
        }
    }
}

impl Transport for InProcess {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        (self.serve)(bytes, &mut self.outbox);
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], _wait: Duration) -> io::Result<usize> {
        let n = buf.len().min(self.outbox.len());
        for (dst, src) in buf.iter_mut().zip(self.outbox.drain(..n)) {
            *dst = src;
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::{VirtualService, VirtualTransport};
    use cgpi_core::{Adapter, Candidate, Config, Outcome};

    /// The in-process device behind a line that damages one byte of the
    /// next answer while `armed` (then disarms).
    struct DamageNextAnswer {
        inner: VirtualTransport,
        armed: bool,
    }

    impl Transport for DamageNextAnswer {
        fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
            self.inner.send(bytes)
        }
        fn recv(&mut self, buf: &mut [u8], wait: Duration) -> io::Result<usize> {
            let n = self.inner.recv(buf, wait)?;
            if self.armed && n > 4 {
                self.armed = false;
                // A data byte in the middle; never turned into a delimiter.
                let b = &mut buf[n / 2];
                *b ^= if *b == 1 { 2 } else { 1 };
            }
            Ok(n)
        }
    }

    fn bits<T: serde::Serialize>(v: &T) -> Vec<u8> {
        postcard::to_allocvec(v).unwrap()
    }

    #[test]
    fn a_damaged_answer_is_re_sent_at_once_and_applied_once() {
        let config = Config::default();
        let service = VirtualService::new(Adapter::new(config).unwrap(), [0, 1, 0]);
        let line = DamageNextAnswer {
            inner: InProcess::new(service),
            armed: false,
        };
        // A long timeout: waiting for it would show in `timeouts`.
        let options = LinkOptions {
            timeout: Duration::from_secs(10),
            retries: 2,
        };
        let mut link = Link::<_, 8, 8>::connect(line, options).unwrap();
        let mut local = Adapter::<8, 8, 8, 32>::new(config).unwrap();
        let cands = [
            Candidate::movement(0.5, [0.25; 8], [0.5, 0.0, -0.5, 0.25]),
            Candidate::stop(-0.5, [0.0; 8], [0.75, 0.5, 0.5, 0.0]),
        ];

        link.transport_mut().armed = true;
        let scores = link.decide(&cands).unwrap();
        assert_eq!(bits(&scores), bits(&local.decide(&cands).unwrap()));
        let outcome = Outcome::moved(0, [0.5, 0.0, -0.5, 0.25]);
        link.transport_mut().armed = true;
        let report = link.observe(&outcome).unwrap();
        assert_eq!(bits(&report), bits(&local.observe(&outcome).unwrap()));

        // Each damaged answer was re-sent at once, without a timeout...
        assert_eq!((link.early_resends, link.timeouts), (2, 0));
        // ...with the same seq: answered from the cache, applied once.
        let stats = link.stats().unwrap();
        assert_eq!(stats.duplicates, 2, "{stats:?}");
        assert_eq!((stats.decisions, stats.observations), (1, 1), "{stats:?}");
        assert_eq!(link.state_digest().unwrap(), local.digest());
    }

    fn blob_of(a: &Adapter<8, 8, 8, 32>) -> Vec<u8> {
        let mut buf = vec![0u8; a.state_len()];
        let n = a.export_state(&mut buf).unwrap().len();
        buf.truncate(n);
        buf
    }

    /// An upload whose first pass the device takes for the apply pass of an
    /// abandoned upload of the same length (refused as `Changed`) starts
    /// once more, and ends with the device holding the new blob.
    #[test]
    fn an_upload_after_an_abandoned_one_of_the_same_length_starts_again() {
        let service = VirtualService::new(Adapter::new(Config::default()).unwrap(), [0, 1, 0]);
        let mut link =
            Link::<_, 8, 8>::connect(InProcess::new(service), LinkOptions::default()).unwrap();
        let a = Adapter::<8, 8, 8, 32>::new(Config {
            seed: 1,
            ..Config::default()
        })
        .unwrap();
        let b = Adapter::<8, 8, 8, 32>::new(Config {
            seed: 2,
            ..Config::default()
        })
        .unwrap();
        let (blob_a, blob_b) = (blob_of(&a), blob_of(&b));
        assert_eq!(blob_a.len(), blob_b.len());
        assert_ne!(blob_a, blob_b);
        // The check pass of `a` alone: the upload is abandoned there.
        for (i, part) in blob_a.chunks(STATE_CHUNK).enumerate() {
            link.ack(RequestBody::PutState {
                offset: (i * STATE_CHUNK) as u32,
                total: blob_a.len() as u32,
                chunk: heapless::Vec::from_slice(part).unwrap(),
            })
            .unwrap();
        }
        link.put_state(&blob_b).unwrap();
        assert_eq!(link.state_digest().unwrap(), b.digest());
        // And a blob the device refuses is an error, its state unchanged.
        let mut bad = blob_a.clone();
        bad[0] = b'X';
        assert!(matches!(
            link.put_state(&bad),
            Err(LinkError::Device(WireError::Handler(HandlerError::State(
                StateError::Checksum { .. }
            ))))
        ));
        assert_eq!(link.state_digest().unwrap(), b.digest());
    }
}
