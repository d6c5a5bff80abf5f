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
    /// The second pass of an import ([`ImportPass::Apply`]) read a part
    /// whose bytes differ from those the first pass checked.
    Changed,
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
            StateError::Changed => f.write_str(
                "state blob changed between the check and the apply pass of its import",
            ),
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
        let mut adapter = Adapter {
            config: crate::config::Config::default(),
            retained: crate::adapter::RetainedState::initial(0),
            memory: VerificationMemory::new(),
            pending: None,
            counters: Counters::default(),
        };
        adapter.import_state(bytes)?;
        Ok(adapter)
    }

    /// Replaces this adapter's whole state with a blob's; on error nothing changes.
    ///
    /// In place, without a second adapter (which a microcontroller could not
    /// hold on its stack): a [`StateImport`] first reads and checks the blob
    /// part by part (configuration, retained state, one memory entry at a
    /// time, pending decision, counters), each part dropped once checked;
    /// only a blob that passes every check is read a second time, straight
    /// into `self`.
    pub fn import_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let mut import = StateImport::<N, F, H, M>::new();
        import.run(self, bytes)?;
        let mut import = import.into_apply();
        import.run(self, bytes)
    }
}

/// What a pass of a [`StateImport`] does with the parts it reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImportPass {
    /// Decode and check every part, and note its digest; the adapter is
    /// not touched.
    Check,
    /// Decode every part again, compare its digest with the checked pass's,
    /// and write it into the adapter.
    Apply,
}

/// The parts of a blob in the order an import reads them (the field order
/// of the `Adapter` serde derive, after the header).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Part {
    Header,
    Config,
    Params,
    Step,
    FirstMoment,
    SecondMoment,
    MemoryLen,
    Entry(u16),
    Oldest,
    Pending,
    Counters,
    End,
}

impl Part {
    /// Its digest slot among the parts that are not memory entries.
    fn fixed_slot(self) -> Option<usize> {
        Some(match self {
            Part::Header => 0,
            Part::Config => 1,
            Part::Params => 2,
            Part::Step => 3,
            Part::FirstMoment => 4,
            Part::SecondMoment => 5,
            Part::MemoryLen => 6,
            Part::Oldest => 7,
            Part::Pending => 8,
            Part::Counters => 9,
            Part::Entry(_) | Part::End => return None,
        })
    }
}

/// Parts of a blob that are not memory entries.
const FIXED_PARTS: usize = 10;

/// A state import that reads a blob one part at a time, in two passes over
/// the same bytes, so that no buffer ever holds the whole blob.
///
/// The [`ImportPass::Check`] pass decodes and checks every part (each
/// invariant [`Adapter::import_state`] promises) and notes each part's
/// 64-bit FNV-1a digest; the adapter is untouched, so a blob that fails
/// leaves it bit-identical. The [`ImportPass::Apply`] pass
/// ([`StateImport::into_apply`]) reads the same bytes again, refuses a part
/// whose digest differs from the checked one ([`StateError::Changed`])
/// before writing it, and writes every other part into the adapter; its
/// [`StateImport::finish`] refreshes the derived state. An Apply pass that
/// stops early leaves the adapter holding part of the blob
/// ([`StateImport::wrote`]): the device service refuses to compute on such
/// an adapter until a whole import or a reset.
///
/// [`StateImport::part`] takes the next part from the front of its input and
/// says how many bytes it used, or that the input holds only the beginning
/// of it: a caller with chunks keeps the unread bytes and appends the next
/// chunk (the device service does, in a buffer of
/// [`state_part_len`] bytes); a caller with the whole blob calls
/// [`StateImport::run`].
#[derive(Clone, Debug)]
pub struct StateImport<const N: usize, const F: usize, const H: usize, const M: usize> {
    pass: ImportPass,
    next: Part,
    memory_len: u16,
    finite: bool,
    wrote: bool,
    fixed: [u64; FIXED_PARTS],
    entries: [u64; M],
}

impl<const N: usize, const F: usize, const H: usize, const M: usize> Default
    for StateImport<N, F, H, M>
{
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize, const F: usize, const H: usize, const M: usize> StateImport<N, F, H, M> {
    /// The Check pass of a new import.
    pub fn new() -> Self {
        StateImport {
            pass: ImportPass::Check,
            next: Part::Header,
            memory_len: 0,
            finite: true,
            wrote: false,
            fixed: [0; FIXED_PARTS],
            entries: [0; M],
        }
    }

    /// The Apply pass over the same blob, after a Check pass that finished.
    /// (After anything else, the Apply pass refuses the first part.)
    pub fn into_apply(self) -> Self {
        let checked = self.pass == ImportPass::Check && self.next == Part::End;
        StateImport {
            pass: ImportPass::Apply,
            next: if checked { Part::Header } else { Part::End },
            memory_len: 0,
            finite: true,
            wrote: false,
            ..self
        }
    }

    /// Which pass this is.
    pub fn pass(&self) -> ImportPass {
        self.pass
    }

    /// Whether this pass has read the whole blob.
    pub fn complete(&self) -> bool {
        self.next == Part::End
    }

    /// Whether this (Apply) pass has written into the adapter.
    pub fn wrote(&self) -> bool {
        self.wrote
    }

    /// Reads the whole blob `bytes`: every part, then [`Self::finish`].
    pub fn run(
        &mut self,
        adapter: &mut Adapter<N, F, H, M>,
        bytes: &[u8],
    ) -> Result<(), StateError> {
        let mut rest = bytes;
        while !self.complete() {
            match self.part(adapter, rest)? {
                Some(used) => rest = rest.get(used..).unwrap_or(&[]),
                // The blob ends inside a part.
                None => return Err(StateError::Decode),
            }
        }
        if !rest.is_empty() {
            return Err(StateError::TrailingBytes);
        }
        self.finish(adapter)
    }

    /// After the blob's last byte: an error if a part is missing. Ending an
    /// Apply pass, recomputes the memory's cached terms of `J(phi_t)`.
    pub fn finish(&mut self, adapter: &mut Adapter<N, F, H, M>) -> Result<(), StateError> {
        if !self.complete() {
            return Err(StateError::Decode);
        }
        if self.pass == ImportPass::Apply {
            adapter
                .memory
                .refresh_terms(&adapter.retained.params, adapter.config.alpha);
        }
        Ok(())
    }

    /// Reads the next part from the front of `input`: `Some(bytes used)`,
    /// or `None` when `input` holds only the beginning of the part (or is
    /// empty). After the last part, any input is [`StateError::TrailingBytes`].
    pub fn part(
        &mut self,
        adapter: &mut Adapter<N, F, H, M>,
        input: &[u8],
    ) -> Result<Option<usize>, StateError> {
        let corrupt = |part| Err(StateError::Corrupt(part));
        // Parameters and moments: non-finite values are refused once all
        // three sets have decoded (at the second moment).
        let note_finite = |p: &Params<F, H>, s: &mut Self| -> Result<(), StateError> {
            s.finite &= p.is_finite();
            Ok(())
        };
        let part = self.next;
        let used = match part {
            Part::Header => {
                self.read::<StateHeader>(input, |h, _| check_header::<N, F, H, M>(h), |_| {})?
            }
            Part::Config => self.read::<Config>(
                input,
                |c, _| c.validate(M).map_err(StateError::InvalidConfig),
                |c| adapter.config = c,
            )?,
            Part::Params => {
                self.read::<Params<F, H>>(input, note_finite, |p| adapter.retained.params = p)?
            }
            Part::Step => self.read::<u32>(
                input,
                |_, _| Ok(()),
                |t| adapter.retained.optimizer.step = t,
            )?,
            Part::FirstMoment => {
                self.read::<Params<F, H>>(input, note_finite, |p| adapter.retained.optimizer.m = p)?
            }
            Part::SecondMoment => self.read::<Params<F, H>>(
                input,
                |p, s| {
                    note_finite(p, s)?;
                    if s.finite {
                        Ok(())
                    } else {
                        corrupt(StatePart::Retained)
                    }
                },
                |p| adapter.retained.optimizer.v = p,
            )?,
            Part::MemoryLen => self.read::<u32>(
                input,
                |&len, s| match u16::try_from(len) {
                    Ok(len) if usize::from(len) <= M => {
                        s.memory_len = len;
                        Ok(())
                    }
                    _ => corrupt(StatePart::Memory),
                },
                |_| adapter.memory.restore_begin(),
            )?,
            Part::Entry(_) => self.read::<MemoryEntry<N, F>>(
                input,
                |e, _| {
                    if e.is_well_formed() {
                        Ok(())
                    } else {
                        corrupt(StatePart::Memory)
                    }
                },
                |e| adapter.memory.restore_entry(e),
            )?,
            Part::Oldest => self.read::<u16>(
                input,
                |&oldest, s| {
                    if VerificationMemory::<N, F, M>::ring_well_formed(
                        usize::from(s.memory_len),
                        oldest,
                    ) {
                        Ok(())
                    } else {
                        corrupt(StatePart::Memory)
                    }
                },
                |oldest| adapter.memory.restore_end(oldest),
            )?,
            Part::Pending => self.read::<Option<Vec<Candidate<F>, N>>>(
                input,
                |p, _| match p.as_deref() {
                    Some(p) => validate_step::<N, F>(p)
                        .map(|_| ())
                        .map_err(|_| StateError::Corrupt(StatePart::Pending)),
                    None => Ok(()),
                },
                |p| adapter.pending = p,
            )?,
            Part::Counters => {
                self.read::<Counters>(input, |_, _| Ok(()), |c| adapter.counters = c)?
            }
            Part::End if input.is_empty() => None,
            Part::End => return Err(StateError::TrailingBytes),
        };
        if used.is_some() {
            self.next = match part {
                Part::Header => Part::Config,
                Part::Config => Part::Params,
                Part::Params => Part::Step,
                Part::Step => Part::FirstMoment,
                Part::FirstMoment => Part::SecondMoment,
                Part::SecondMoment => Part::MemoryLen,
                Part::MemoryLen if self.memory_len > 0 => Part::Entry(0),
                Part::MemoryLen => Part::Oldest,
                Part::Entry(i) if i.saturating_add(1) < self.memory_len => Part::Entry(i + 1),
                Part::Entry(_) => Part::Oldest,
                Part::Oldest => Part::Pending,
                Part::Pending => Part::Counters,
                Part::Counters | Part::End => Part::End,
            };
        }
        Ok(used)
    }

    /// Decodes one part of type `T` from the front of `input`, checks it
    /// (both passes), notes or compares its digest, and (Apply pass) hands
    /// it to `apply`. Not inlined: the stack holds one part at a time.
    #[inline(never)]
    fn read<'a, T: Deserialize<'a>>(
        &mut self,
        input: &'a [u8],
        check: impl FnOnce(&T, &mut Self) -> Result<(), StateError>,
        apply: impl FnOnce(T),
    ) -> Result<Option<usize>, StateError> {
        let (value, rest) = match postcard::take_from_bytes::<T>(input) {
            Ok(x) => x,
            Err(postcard::Error::DeserializeUnexpectedEnd) => return Ok(None),
            Err(_) => return Err(StateError::Decode),
        };
        let used = input.len() - rest.len();
        check(&value, self)?;
        let digest = input
            .get(..used)
            .unwrap_or(&[])
            .iter()
            .fold(FNV_OFFSET, |h, &b| {
                (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3)
            });
        let slot = match self.next {
            Part::Entry(i) => self.entries.get_mut(usize::from(i)),
            part => part.fixed_slot().and_then(|i| self.fixed.get_mut(i)),
        };
        let Some(slot) = slot else {
            return Err(StateError::Decode);
        };
        match self.pass {
            ImportPass::Check => *slot = digest,
            ImportPass::Apply if *slot != digest => return Err(StateError::Changed),
            ImportPass::Apply => {
                self.wrote = true;
                apply(value);
            }
        }
        Ok(Some(used))
    }
}

/// The largest part of a state blob: the bytes a chunked import must be able
/// to hold at once (see [`StateImport`]).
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

fn check_header<const N: usize, const F: usize, const H: usize, const M: usize>(
    header: &StateHeader,
) -> Result<(), StateError> {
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
    let expected = Adapter::<N, F, H, M>::DIMS;
    if header.dims != expected {
        return Err(StateError::DimensionMismatch {
            found: header.dims,
            expected,
        });
    }
    Ok(())
}
