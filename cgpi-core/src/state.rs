//! Exporting, importing and fingerprinting the whole adapter state.
//!
//! Owns: the versioned state blob (postcard) and its 64-bit FNV-1a digest.
//! Must not touch: the method. Import builds a complete new adapter and
//! checks every invariant before anything is replaced, so a bad blob leaves
//! the running adapter bit-identical.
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

use crate::adapter::Adapter;
use crate::config::ConfigError;
use crate::step::{validate_step, K};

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
        let (header, rest) =
            postcard::take_from_bytes::<StateHeader>(bytes).map_err(|_| StateError::Decode)?;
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
        let (adapter, rest) =
            postcard::take_from_bytes::<Self>(rest).map_err(|_| StateError::Decode)?;
        if !rest.is_empty() {
            return Err(StateError::TrailingBytes);
        }
        adapter
            .config
            .validate(M)
            .map_err(StateError::InvalidConfig)?;
        if !(adapter.retained.params.is_finite() && adapter.retained.optimizer.is_finite()) {
            return Err(StateError::Corrupt(StatePart::Retained));
        }
        if !adapter.memory.is_well_formed() {
            return Err(StateError::Corrupt(StatePart::Memory));
        }
        if let Some(p) = adapter.pending.as_deref() {
            validate_step::<N, F>(p).map_err(|_| StateError::Corrupt(StatePart::Pending))?;
        }
        let mut adapter = adapter;
        let alpha = adapter.config.alpha;
        adapter
            .memory
            .refresh_terms(&adapter.retained.params, alpha);
        Ok(adapter)
    }

    /// Replaces this adapter's whole state with a blob's; on error nothing changes.
    pub fn import_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        *self = Self::from_state(bytes)?;
        Ok(())
    }
}
