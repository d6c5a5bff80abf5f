//! Where a step runs: the core in this process, or a device over a link.
//!
//! Owns: the [`Engine`] trait that replay, the bridge and the demo drive,
//! its two implementations, and [`Recorder`], which writes a step log of
//! whatever an engine did. Must not touch: the method.

use std::fmt;
use std::io::Write;

use cgpi_core::{Adapter, Candidate, Outcome, Scores, UpdateReport};

use crate::link::{Link, LinkError, Transport};
use crate::steplog::{
    LogCandidate, LogError, LogHeader, LogScores, LogWriter, Oracle, StepRecord, LOG_VERSION,
};

/// An error of an engine: the adapter refused the input, or the link failed.
#[derive(Debug)]
pub enum EngineError {
    Decide(cgpi_core::DecideError),
    Observe(cgpi_core::ObserveError),
    Link(LinkError),
    Log(LogError),
    /// A candidate's feature count does not match the engine's `F`.
    FeatureWidth {
        candidate: usize,
        expected: usize,
        got: usize,
    },
    Other(String),
}

impl fmt::Display for EngineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EngineError::Decide(e) => write!(f, "decide refused: {e}"),
            EngineError::Observe(e) => write!(f, "observe refused: {e}"),
            EngineError::Link(e) => write!(f, "{e}"),
            EngineError::Log(e) => write!(f, "step log: {e}"),
            EngineError::FeatureWidth {
                candidate,
                expected,
                got,
            } => {
                write!(
                    f,
                    "candidate {candidate} has {got} features, the adapter takes {expected}"
                )
            }
            EngineError::Other(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for EngineError {}

impl From<LinkError> for EngineError {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::Device(cgpi_core::wire::WireError::Handler(
                cgpi_core::wire::HandlerError::Decide(d),
            )) => EngineError::Decide(d),
            LinkError::Device(cgpi_core::wire::WireError::Handler(
                cgpi_core::wire::HandlerError::Observe(o),
            )) => EngineError::Observe(o),
            LinkError::Device(cgpi_core::wire::WireError::Handler(
                cgpi_core::wire::HandlerError::WrongPhase,
            )) => EngineError::Observe(cgpi_core::ObserveError::NoPendingDecision),
            other => EngineError::Link(other),
        }
    }
}

impl From<LogError> for EngineError {
    fn from(e: LogError) -> Self {
        EngineError::Log(e)
    }
}

/// Converts logged candidates to core candidates of width `F`.
pub fn to_core<const F: usize>(cands: &[LogCandidate]) -> Result<Vec<Candidate<F>>, EngineError> {
    cands
        .iter()
        .enumerate()
        .map(|(j, c)| {
            c.to_core::<F>().ok_or(EngineError::FeatureWidth {
                candidate: j,
                expected: F,
                got: c.features.len(),
            })
        })
        .collect()
}

/// Something that runs CGPI steps.
pub trait Engine<const N: usize, const F: usize> {
    fn begin_episode(&mut self) -> Result<(), EngineError>;
    fn decide(&mut self, candidates: &[Candidate<F>]) -> Result<Scores<N>, EngineError>;
    fn observe(&mut self, outcome: &Outcome) -> Result<UpdateReport, EngineError>;
    /// Digest of the whole adapter state.
    fn digest(&mut self) -> Result<u64, EngineError>;
    /// The adapter's state blob.
    fn state(&mut self) -> Result<Vec<u8>, EngineError>;
    /// The configuration in force.
    fn config(&mut self) -> Result<cgpi_core::Config, EngineError>;
    /// `[N, F, H, K, M]`.
    fn dims(&self) -> [u16; 5];
}

impl<const N: usize, const F: usize, const H: usize, const M: usize> Engine<N, F>
    for Adapter<N, F, H, M>
{
    fn begin_episode(&mut self) -> Result<(), EngineError> {
        Adapter::begin_episode(self);
        Ok(())
    }
    fn decide(&mut self, candidates: &[Candidate<F>]) -> Result<Scores<N>, EngineError> {
        Adapter::decide(self, candidates).map_err(EngineError::Decide)
    }
    fn observe(&mut self, outcome: &Outcome) -> Result<UpdateReport, EngineError> {
        Adapter::observe(self, outcome).map_err(EngineError::Observe)
    }
    fn digest(&mut self) -> Result<u64, EngineError> {
        Ok(Adapter::digest(self))
    }
    fn state(&mut self) -> Result<Vec<u8>, EngineError> {
        let mut buf = vec![0u8; self.state_len()];
        let n = self
            .export_state(&mut buf)
            .map_err(|e| EngineError::Other(e.to_string()))?
            .len();
        buf.truncate(n);
        Ok(buf)
    }
    fn config(&mut self) -> Result<cgpi_core::Config, EngineError> {
        Ok(*Adapter::config(self))
    }
    fn dims(&self) -> [u16; 5] {
        Self::DIMS
    }
}

impl<T: Transport, const N: usize, const F: usize> Engine<N, F> for Link<T, N, F> {
    fn begin_episode(&mut self) -> Result<(), EngineError> {
        Ok(Link::begin_episode(self)?)
    }
    fn decide(&mut self, candidates: &[Candidate<F>]) -> Result<Scores<N>, EngineError> {
        Ok(Link::decide(self, candidates)?)
    }
    fn observe(&mut self, outcome: &Outcome) -> Result<UpdateReport, EngineError> {
        Ok(Link::observe(self, outcome)?)
    }
    fn digest(&mut self) -> Result<u64, EngineError> {
        Ok(self.hello()?.state_digest)
    }
    fn state(&mut self) -> Result<Vec<u8>, EngineError> {
        Ok(self.get_state()?.0)
    }
    fn config(&mut self) -> Result<cgpi_core::Config, EngineError> {
        // The device reports only a digest of its configuration; the blob has it all.
        let blob = self.get_state()?.0;
        config_of_blob(&blob)
    }
    fn dims(&self) -> [u16; 5] {
        self.info()
            .map(|i| i.dims)
            .unwrap_or([N as u16, F as u16, 0, 4, 0])
    }
}

/// The configuration stored in a state blob (header, then the adapter's first field).
pub fn config_of_blob(blob: &[u8]) -> Result<cgpi_core::Config, EngineError> {
    let (_, rest) = postcard::take_from_bytes::<cgpi_core::StateHeader>(blob)
        .map_err(|e| EngineError::Other(format!("state header: {e}")))?;
    let (config, _) = postcard::take_from_bytes::<cgpi_core::Config>(rest)
        .map_err(|e| EngineError::Other(format!("state config: {e}")))?;
    Ok(config)
}

/// Runs an engine and records every step into a step log.
pub struct Recorder<E, W: Write> {
    pub engine: E,
    log: Option<LogWriter<W>>,
    pending: Option<(bool, Vec<LogCandidate>, LogScores)>,
    begin_next: bool,
    /// Oracle fields to attach to the next observed step.
    pub oracle: Option<Oracle>,
}

impl<E, W: Write> Recorder<E, W> {
    /// Wraps `engine`; with `out`, writes a log whose header is taken from the engine now.
    pub fn new<const N: usize, const F: usize>(
        mut engine: E,
        out: Option<W>,
        writer: &str,
    ) -> Result<Self, EngineError>
    where
        E: Engine<N, F>,
    {
        let log = match out {
            None => None,
            Some(out) => {
                let header = LogHeader {
                    version: LOG_VERSION,
                    numerics: cgpi_core::NUMERICS_VERSION,
                    dims: engine.dims(),
                    config: engine.config()?,
                    initial_state: engine.state()?,
                    writer: writer.to_string(),
                };
                Some(LogWriter::new(out, &header)?)
            }
        };
        Ok(Recorder {
            engine,
            log,
            pending: None,
            begin_next: false,
            oracle: None,
        })
    }

    pub fn begin_episode<const N: usize, const F: usize>(&mut self) -> Result<(), EngineError>
    where
        E: Engine<N, F>,
    {
        self.engine.begin_episode()?;
        self.begin_next = true;
        self.pending = None;
        Ok(())
    }

    pub fn decide<const N: usize, const F: usize>(
        &mut self,
        candidates: &[Candidate<F>],
    ) -> Result<Scores<N>, EngineError>
    where
        E: Engine<N, F>,
    {
        let scores = self.engine.decide(candidates)?;
        self.pending = Some((
            self.begin_next,
            candidates.iter().map(LogCandidate::from_core).collect(),
            LogScores::from_core(&scores),
        ));
        Ok(scores)
    }

    pub fn observe<const N: usize, const F: usize>(
        &mut self,
        outcome: &Outcome,
    ) -> Result<UpdateReport, EngineError>
    where
        E: Engine<N, F>,
    {
        let report = self.engine.observe(outcome)?;
        if let Some((begin, candidates, scores)) = self.pending.take() {
            self.begin_next = false;
            if let Some(log) = self.log.as_mut() {
                log.step(&StepRecord {
                    begin_episode: begin,
                    candidates,
                    outcome: *outcome,
                    scores: Some(scores),
                    report: Some(report),
                    oracle: self.oracle.take(),
                })?;
            }
        }
        Ok(report)
    }
}
