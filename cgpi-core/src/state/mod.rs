//! Exporting, importing and fingerprinting the whole adapter state.
//!
//! Owns: the versioned state blob (postcard), its sizes
//! ([`state_blob_len`], [`state_part_len`]), the crate's one 64-bit FNV-1a
//! ([`fnv1a`], [`blob_digest`]) and reading a blob's configuration
//! ([`config_of_blob`]); the blob's header and errors are re-exported at the
//! crate root ([`StateHeader`], [`StateError`]). The streaming import lives in
//! `state/import.rs`. Must not touch: the method. Import checks every invariant of the blob,
//! part by part, before anything is replaced (then decodes it a second time
//! in place), so a bad blob leaves the running adapter bit-identical and no
//! second adapter is ever on the stack.
//!
//! # Format (version 4)
//!
//! The postcard encoding of the tuple
//! `(StateHeader { magic: *b"CGPI", version: 4, numerics, dims: [n, f, h, k, m] }, Adapter)`,
//! followed by its check: the CRC-32/ISO-HDLC of every byte before it, 4
//! bytes little-endian ([`STATE_CHECK_LEN`]). `numerics` is the
//! [`crate::NUMERICS_VERSION`] of the writer: a blob of other numerics is
//! refused (its memory and parameters would continue with different
//! arithmetic). Version 3 was the same with two counters fewer (no health
//! counters `saturated_steps`, `no_op_retains`); version 2 was version 3
//! without the check; version 1 had no `numerics` field either.
//! `Adapter` is its serde derive: configuration, retained state (`phi`, then
//! `omega`), verification memory (entries in storage order, then the ring
//! index), the pending decision, the counters. Floats are little-endian IEEE
//! 754 bytes, so the blob and its digest are the same on every target.

use postcard::experimental::max_size::MaxSize;
use postcard::ser_flavors::Flavor;
use serde::Serialize;

use heapless::Vec;

use crate::adapter::Adapter;
use crate::config::Config;
use crate::memory::{MemoryEntry, VerificationMemory};
use crate::report::Counters;
use crate::reranker::Params;
use crate::step::{Candidate, K};

pub(crate) mod format;
mod import;

use format::{StateError, StateHeader, StatePart, STATE_MAGIC, STATE_VERSION};
pub(crate) use import::{ImportPass, StateImport};

/// Bytes of the check that ends every blob: the CRC-32/ISO-HDLC (the frame
/// CRC of the wire protocol) of all the bytes before it, little-endian.
pub const STATE_CHECK_LEN: usize = 4;

/// The older format version whose blobs an import still recognises (to
/// refuse them by version): version 2, the current layout without the check.
const OLD_VERSION: u16 = 2;

/// The 64-bit FNV-1a offset basis.
const FNV_OFFSET: u64 = 0xCBF2_9CE4_8422_2325;
/// The 64-bit FNV-1a prime.
const FNV_PRIME: u64 = 0x0000_0100_0000_01B3;

/// One byte into a 64-bit FNV-1a hash: the one FNV-1a of the crate (state
/// digest, configuration digest, the digests of an import's parts).
const fn fnv1a_step(hash: u64, byte: u8) -> u64 {
    (hash ^ byte as u64).wrapping_mul(FNV_PRIME)
}

/// 64-bit FNV-1a over the bytes as postcard produces them.
struct Fnv1a(u64);

impl Flavor for Fnv1a {
    type Output = u64;
    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        self.0 = fnv1a_step(self.0, data);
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

/// One byte into a CRC-32/ISO-HDLC register (reflected, table of
/// [`crate::checksum::CRC`], the frames' CRC): start from `!0`, end with
/// `!register`.
fn crc_step(register: u32, byte: u8) -> u32 {
    let table = crate::checksum::CRC.table();
    let i = usize::from((register as u8) ^ byte);
    table.first().and_then(|t| t.get(i)).copied().unwrap_or(0) ^ (register >> 8)
}

/// Passes the bytes on to `inner` and ends them with their CRC-32: the
/// check of a state blob.
struct Checked<Fl> {
    inner: Fl,
    register: u32,
}

impl<Fl: Flavor> Flavor for Checked<Fl> {
    type Output = Fl::Output;
    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        self.register = crc_step(self.register, data);
        self.inner.try_push(data)
    }
    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        self.register = data.iter().fold(self.register, |r, &b| crc_step(r, b));
        self.inner.try_extend(data)
    }
    fn finalize(mut self) -> postcard::Result<Fl::Output> {
        self.inner.try_extend(&(!self.register).to_le_bytes())?;
        self.inner.finalize()
    }
}

/// 64-bit FNV-1a of a value's postcard encoding (the configuration digest
/// of the wire protocol's `Info`).
pub fn fnv1a<T: Serialize + ?Sized>(value: &T) -> u64 {
    postcard::serialize_with_flavor(value, Fnv1a(FNV_OFFSET)).unwrap_or(0)
}

/// The digest of a state blob, as [`Adapter::digest`] computes it: the
/// 64-bit FNV-1a of the blob's bytes (all of them, its check included).
pub fn blob_digest(blob: &[u8]) -> u64 {
    blob.iter().fold(FNV_OFFSET, |h, &b| fnv1a_step(h, b))
}

/// The configuration a state blob holds (the first field after its
/// header), without reading the rest of the blob or checking it: for a
/// blob already accepted, e.g. by a device. A blob whose header is not of
/// this format ([`STATE_MAGIC`], [`STATE_VERSION`]) is refused; any other
/// check is [`Adapter::import_state`]'s.
pub fn config_of_blob(blob: &[u8]) -> Result<Config, StateError> {
    let (header, rest) =
        postcard::take_from_bytes::<StateHeader>(blob).map_err(|_| StateError::Decode)?;
    if header.magic != STATE_MAGIC {
        return Err(StateError::BadMagic);
    }
    if header.version != STATE_VERSION {
        return Err(StateError::UnsupportedVersion {
            found: header.version,
            expected: STATE_VERSION,
        });
    }
    let (config, _) = postcard::take_from_bytes::<Config>(rest).map_err(|_| StateError::Decode)?;
    Ok(config)
}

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

    /// Streams the state blob, its check included, into any postcard
    /// flavor (no buffer needed).
    pub fn serialize_state_with<Fl: Flavor>(&self, flavor: Fl) -> postcard::Result<Fl::Output> {
        let checked = Checked {
            inner: flavor,
            register: !0,
        };
        postcard::serialize_with_flavor(&(Self::header(), self), checked)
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
        self.serialize_state_with(postcard::ser_flavors::Slice::new(buf))
            .map_err(|_| StateError::BufferTooSmall {
                needed: needed as u32,
            })
    }

    /// A 64-bit FNV-1a digest of the state blob (all of it, its check
    /// included): equal digests mean, up to hash collisions, bit-identical
    /// adapters.
    pub fn digest(&self) -> u64 {
        self.serialize_state_with(Fnv1a(FNV_OFFSET)).unwrap_or(0)
    }

    /// Decodes and checks a state blob into a new adapter.
    pub fn from_state(bytes: &[u8]) -> Result<Self, StateError> {
        let mut adapter = Adapter {
            config: crate::config::Config::default(),
            retained: crate::adapter::RetainedState::initial(0),
            memory: VerificationMemory::new(),
            pending: None,
            pending_eval: crate::policy::PolicyEval::zero(),
            counters: Counters::default(),
        };
        adapter.import_state(bytes)?;
        Ok(adapter)
    }

    /// Replaces this adapter's whole state with a blob's; on error nothing changes.
    ///
    /// In place, without a second adapter (which a microcontroller could not
    /// hold on its stack): a streaming import (`state/import.rs`) first reads and checks the blob
    /// part by part (configuration, retained state, one memory entry at a
    /// time, pending decision, counters), each part dropped once checked,
    /// and its CRC-32 check; only a blob that passes every check is read a
    /// second time, straight into `self`. A blob whose check fails is
    /// refused [`StateError::Checksum`], whatever else is wrong with it.
    pub fn import_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let mut import = StateImport::<N, F, H, M>::new(bytes.len());
        import.run(self, bytes)?;
        let mut import = import.into_apply();
        import.run(self, bytes)
    }
}

/// The largest part of a state blob: the bytes a chunked import must be able
/// to hold at once (`PutState` holds one part at a time, never the blob).
pub const fn state_part_len<const N: usize, const F: usize, const H: usize, const M: usize>(
) -> usize {
    const fn max(a: usize, b: usize) -> usize {
        if a > b {
            a
        } else {
            b
        }
    }
    max(
        max(
            max(StateHeader::POSTCARD_MAX_SIZE, Config::POSTCARD_MAX_SIZE),
            max(Params::<F, H>::POSTCARD_MAX_SIZE, u32::POSTCARD_MAX_SIZE),
        ),
        max(
            max(
                MemoryEntry::<N, F>::POSTCARD_MAX_SIZE,
                u16::POSTCARD_MAX_SIZE,
            ),
            max(
                <Option<Vec<Candidate<F>, N>> as MaxSize>::POSTCARD_MAX_SIZE,
                Counters::POSTCARD_MAX_SIZE,
            ),
        ),
    )
}

/// Largest state blob of an adapter, its check included: the bytes a
/// `GetState` transfer may carry.
pub const fn state_blob_len<const N: usize, const F: usize, const H: usize, const M: usize>(
) -> usize {
    StateHeader::POSTCARD_MAX_SIZE
        + <Adapter<N, F, H, M> as MaxSize>::POSTCARD_MAX_SIZE
        + STATE_CHECK_LEN
}

fn check_header<const N: usize, const F: usize, const H: usize, const M: usize>(
    header: &StateHeader,
) -> Result<(), StateError> {
    if header.magic != STATE_MAGIC {
        return Err(StateError::BadMagic);
    }
    if header.version != STATE_VERSION {
        return Err(StateError::UnsupportedVersion {
            found: header.version,
            expected: STATE_VERSION,
        });
    }
    if header.numerics != crate::NUMERICS_VERSION {
        return Err(StateError::NumericsMismatch {
            found: header.numerics,
            expected: crate::NUMERICS_VERSION,
        });
    }
    let expected = Adapter::<N, F, H, M>::DIMS;
    if header.dims != expected {
        return Err(StateError::DimensionMismatch {
            found: header.dims,
            expected,
        });
    }
    Ok(())
}
