//! Exporting, importing and fingerprinting the whole adapter state.
//!
//! Owns: the versioned state blob (postcard) and its 64-bit FNV-1a digest.
//! Must not touch: the method. Import checks every invariant of the blob,
//! part by part, before anything is replaced (then decodes it a second time
//! in place), so a bad blob leaves the running adapter bit-identical and no
//! second adapter is ever on the stack.
//!
//! # Format (version 2)
//!
//! The postcard encoding of the tuple
//! `(StateHeader { magic: *b"CGPI", version: 2, numerics, dims: [n, f, h, k, m] }, Adapter)`,
//! where `numerics` is the [`crate::NUMERICS_VERSION`] of the writer: a blob
//! of other numerics is refused (its memory and parameters would continue
//! with different arithmetic). Version 1 had no `numerics` field.
//! `Adapter` is its serde derive: configuration, retained state (`phi`, then
//! `omega`), verification memory (entries in storage order, then the ring
//! index), the pending decision, the counters. Floats are little-endian IEEE
//! 754 bytes, so the blob and its digest are the same on every target.

use core::fmt;
use postcard::experimental::max_size::MaxSize;
use postcard::ser_flavors::Flavor;
use serde::{Deserialize, Serialize};

use heapless::Vec;

use crate::adapter::Adapter;
use crate::config::{Config, ConfigError};
use crate::memory::{MemoryEntry, VerificationMemory};
use crate::report::Counters;
use crate::reranker::Params;
use crate::step::{validate_step, Candidate, K};

/// First bytes of every state blob.
pub const STATE_MAGIC: [u8; 4] = *b"CGPI";
/// Version of the state blob format.
pub const STATE_VERSION: u16 = 2;

/// The blob header: magic, format version and the adapter's capacities.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct StateHeader {
    pub magic: [u8; 4],
    pub version: u16,
    /// [`crate::NUMERICS_VERSION`] of the writer.
    pub numerics: u16,
    /// `[N, F, H, K, M]`.
    pub dims: [u16; 5],
}

/// Which part of an imported state broke an invariant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum StatePart {
    Retained,
    Memory,
    Pending,
}

/// Why a state could not be exported or imported.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum StateError {
    /// The output buffer is shorter than [`Adapter::state_len`].
    BufferTooSmall { needed: u32 },
    /// The blob does not start with [`STATE_MAGIC`].
    BadMagic,
    /// A format version this build does not read.
    UnsupportedVersion { found: u16 },
    /// The blob was written with other numerics ([`crate::NUMERICS_VERSION`]).
    NumericsMismatch { found: u16, expected: u16 },
    /// The blob was written by an adapter with other capacities.
    DimensionMismatch { found: [u16; 5], expected: [u16; 5] },
    /// The bytes are not a valid encoding (truncated or corrupt).
    Decode,
    /// Bytes follow the encoded state.
    TrailingBytes,
    /// The configuration inside the blob is invalid.
    InvalidConfig(ConfigError),
    /// An invariant of the decoded state does not hold.
    Corrupt(StatePart),
}

impl fmt::Display for StateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StateError::BufferTooSmall { needed } => {
                write!(f, "state needs a {needed}-byte buffer")
            }
            StateError::BadMagic => f.write_str("not a CGPI state blob (bad magic)"),
            StateError::UnsupportedVersion { found } => {
                write!(f, "state format version {found} is not supported (this build reads {STATE_VERSION})")
            }
            StateError::NumericsMismatch { found, expected } => write!(
                f,
                "state written with numerics version {found}, this build computes with numerics version {expected}"
            ),
            StateError::DimensionMismatch { found, expected } => write!(
                f,
                "state for capacities [N, F, H, K, M] = {found:?}, this adapter has {expected:?}"
            ),
            StateError::Decode => f.write_str("state blob is truncated or corrupt"),
            StateError::TrailingBytes => f.write_str("bytes follow the state blob"),
            StateError::InvalidConfig(e) => write!(f, "state blob holds an {e}"),
            StateError::Corrupt(part) => write!(f, "state blob: {part:?} breaks an invariant"),
        }
    }
}

impl core::error::Error for StateError {}

/// 64-bit FNV-1a over the bytes as postcard produces them.
struct Fnv1a(u64);

impl Flavor for Fnv1a {
    type Output = u64;
    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        self.0 = (self.0 ^ u64::from(data)).wrapping_mul(0x0000_0100_0000_01B3);
        Ok(())
    }
    fn finalize(self) -> postcard::Result<u64> {
        Ok(self.0)
    }
}

/// Counts the bytes postcard produces.
struct Count(usize);

impl Flavor for Count {
    type Output = usize;
    fn try_push(&mut self, _data: u8) -> postcard::Result<()> {
        self.0 += 1;
        Ok(())
    }
    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        self.0 += data.len();
        Ok(())
    }
    fn finalize(self) -> postcard::Result<usize> {
        Ok(self.0)
    }
}

/// 64-bit FNV-1a of a value's postcard encoding (the configuration digest
/// of the wire protocol's `Info`).
pub fn fnv1a<T: Serialize + ?Sized>(value: &T) -> u64 {
    postcard::serialize_with_flavor(value, Fnv1a(FNV_OFFSET)).unwrap_or(0)
}

const FNV_OFFSET: u64 = 0xCBF2_9CE4_8422_2325;

impl<const N: usize, const F: usize, const H: usize, const M: usize> Adapter<N, F, H, M> {
    /// `[N, F, H, K, M]` as written in the header.
    pub const DIMS: [u16; 5] = [N as u16, F as u16, H as u16, K as u16, M as u16];

    fn header() -> StateHeader {
        StateHeader {
            magic: STATE_MAGIC,
            version: STATE_VERSION,
            numerics: crate::NUMERICS_VERSION,
            dims: Self::DIMS,
        }
    }

    /// Length in bytes of the current state blob.
    pub fn state_len(&self) -> usize {
        self.serialize_state_with(Count(0)).unwrap_or(0)
    }

    /// Streams the state blob into any postcard flavor (no buffer needed).
    pub fn serialize_state_with<Fl: Flavor>(&self, flavor: Fl) -> postcard::Result<Fl::Output> {
        postcard::serialize_with_flavor(&(Self::header(), self), flavor)
    }

    /// Writes the whole state (parameters, optimiser, memory, pending
    /// decision, counters) into `buf`; returns the bytes used.
    pub fn export_state<'b>(&self, buf: &'b mut [u8]) -> Result<&'b mut [u8], StateError> {
        let needed = self.state_len();
        if buf.len() < needed {
            return Err(StateError::BufferTooSmall {
                needed: needed as u32,
            });
        }
        postcard::to_slice(&(Self::header(), self), buf).map_err(|_| StateError::BufferTooSmall {
            needed: needed as u32,
        })
    }

    /// A 64-bit FNV-1a digest of the state blob: equal digests mean, up to
    /// hash collisions, bit-identical adapters.
    pub fn digest(&self) -> u64 {
        self.serialize_state_with(Fnv1a(FNV_OFFSET)).unwrap_or(0)
    }

    /// Decodes and checks a state blob into a new adapter.
    pub fn from_state(bytes: &[u8]) -> Result<Self, StateError> {
        Self::check_state(bytes)?;
        let mut adapter = Adapter {
            config: crate::config::Config::default(),
            retained: crate::adapter::RetainedState::initial(0),
            memory: VerificationMemory::new(),
            pending: None,
            counters: Counters::default(),
        };
        adapter.apply_state(bytes)?;
        Ok(adapter)
    }

    /// Replaces this adapter's whole state with a blob's; on error nothing changes.
    ///
    /// In place, without a second adapter (which a microcontroller could not
    /// hold on its stack): the blob is first decoded and checked part by part
    /// (configuration, retained state, one memory entry at a time, pending
    /// decision, counters), each part dropped once checked; only a blob that
    /// passes every check is decoded a second time, straight into `self`.
    pub fn import_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        Self::check_state(bytes)?;
        self.apply_state(bytes)
    }

    /// Every check of an import, keeping at most one part of the blob at a
    /// time: each part is decoded in its own (not inlined) function, so the
    /// stack holds one part's frame, never all of them at once.
    #[inline(never)]
    fn check_state(bytes: &[u8]) -> Result<(), StateError> {
        let rest = Self::check_header(bytes)?;
        let (config, rest) = take::<Config>(rest)?;
        config.validate(M).map_err(StateError::InvalidConfig)?;
        // `RetainedState` is `(params, (step, m, v))`: three parameter sets,
        // checked one by one (the same bytes, the same errors).
        let (params_finite, rest) = check_params::<F, H>(rest)?;
        let (_step, rest) = take::<u32>(rest)?;
        let (m_finite, rest) = check_params::<F, H>(rest)?;
        let (v_finite, rest) = check_params::<F, H>(rest)?;
        if !(params_finite && m_finite && v_finite) {
            return Err(StateError::Corrupt(StatePart::Retained));
        }
        let (len, mut rest) = take::<u32>(rest)?;
        let len = len as usize;
        if len > M {
            return Err(StateError::Corrupt(StatePart::Memory));
        }
        for _ in 0..len {
            rest = check_entry::<N, F>(rest)?;
        }
        let (oldest, rest) = take::<u16>(rest)?;
        if !VerificationMemory::<N, F, M>::ring_well_formed(len, oldest) {
            return Err(StateError::Corrupt(StatePart::Memory));
        }
        let rest = check_pending::<N, F>(rest)?;
        let (_counters, rest) = take::<Counters>(rest)?;
        if !rest.is_empty() {
            return Err(StateError::TrailingBytes);
        }
        Ok(())
    }

    fn check_header(bytes: &[u8]) -> Result<&[u8], StateError> {
        let (header, rest) = take::<StateHeader>(bytes)?;
        if header.magic != STATE_MAGIC {
            return Err(StateError::BadMagic);
        }
        if header.version != STATE_VERSION {
            return Err(StateError::UnsupportedVersion {
                found: header.version,
            });
        }
        if header.numerics != crate::NUMERICS_VERSION {
            return Err(StateError::NumericsMismatch {
                found: header.numerics,
                expected: crate::NUMERICS_VERSION,
            });
        }
        if header.dims != Self::DIMS {
            return Err(StateError::DimensionMismatch {
                found: header.dims,
                expected: Self::DIMS,
            });
        }
        Ok(rest)
    }

    /// Decodes a blob that passed [`Self::check_state`] into `self`, part by
    /// part (the field order of the `Adapter` serde derive), then refreshes
    /// the memory's cached terms of `J(phi_t)`. The bytes decoded once
    /// already, so no step here can fail; the errors are for the type system.
    #[inline(never)]
    fn apply_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let rest = Self::check_header(bytes)?;
        let (config, rest) = take::<Config>(rest)?;
        self.config = config;
        let retained = &mut self.retained;
        let rest = take_into(&mut retained.params, rest)?;
        let (step, rest) = take::<u32>(rest)?;
        retained.optimizer.step = step;
        let rest = take_into(&mut retained.optimizer.m, rest)?;
        let rest = take_into(&mut retained.optimizer.v, rest)?;
        let (len, mut rest) = take::<u32>(rest)?;
        self.memory.restore_begin();
        for _ in 0..len {
            rest = restore_entry(&mut self.memory, rest)?;
        }
        let (oldest, rest) = take::<u16>(rest)?;
        self.memory.restore_end(oldest);
        let rest = take_into(&mut self.pending, rest)?;
        let (counters, _) = take::<Counters>(rest)?;
        self.counters = counters;
        self.memory
            .refresh_terms(&self.retained.params, self.config.alpha);
        Ok(())
    }
}

/// Decodes one parameter set; whether all of it is finite.
#[inline(never)]
fn check_params<const F: usize, const H: usize>(bytes: &[u8]) -> Result<(bool, &[u8]), StateError> {
    let (params, rest) = take::<Params<F, H>>(bytes)?;
    Ok((params.is_finite(), rest))
}

/// Decodes and checks one memory entry.
#[inline(never)]
fn check_entry<const N: usize, const F: usize>(bytes: &[u8]) -> Result<&[u8], StateError> {
    let (entry, rest) = take::<MemoryEntry<N, F>>(bytes)?;
    if entry.is_well_formed() {
        Ok(rest)
    } else {
        Err(StateError::Corrupt(StatePart::Memory))
    }
}

/// Decodes and checks the pending decision.
#[inline(never)]
fn check_pending<const N: usize, const F: usize>(bytes: &[u8]) -> Result<&[u8], StateError> {
    let (pending, rest) = take::<Option<Vec<Candidate<F>, N>>>(bytes)?;
    if let Some(p) = pending.as_deref() {
        validate_step::<N, F>(p).map_err(|_| StateError::Corrupt(StatePart::Pending))?;
    }
    Ok(rest)
}

/// Decodes one entry (checked already) onto the end of the memory.
#[inline(never)]
fn restore_entry<'a, const N: usize, const F: usize, const M: usize>(
    memory: &mut VerificationMemory<N, F, M>,
    bytes: &'a [u8],
) -> Result<&'a [u8], StateError> {
    let (entry, rest) = take::<MemoryEntry<N, F>>(bytes)?;
    memory.restore_entry(entry);
    Ok(rest)
}

/// Decodes a part (checked already) over `dst`.
#[inline(never)]
fn take_into<'a, T: Deserialize<'a>>(dst: &mut T, bytes: &'a [u8]) -> Result<&'a [u8], StateError> {
    let (value, rest) = take::<T>(bytes)?;
    *dst = value;
    Ok(rest)
}

fn take<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<(T, &'a [u8]), StateError> {
    postcard::take_from_bytes::<T>(bytes).map_err(|_| StateError::Decode)
}
