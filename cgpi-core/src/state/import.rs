//! The streaming state import: a blob read one part at a time, in two
//! passes over the same bytes, so that no buffer ever holds the whole blob
//! and no second adapter is ever on the stack.
//!
//! Owns: [`StateImport`] (the parts in blob order, their checks, their
//! digests, the running CRC-32) and [`ImportPass`]. Must not touch: the
//! format itself (header, check, part sizes: `super`), nor anything of the
//! adapter but the fields a part names. Used by [`Adapter::import_state`]
//! (the whole blob at once) and by the device service's `PutState` (one
//! chunk at a time).

use heapless::Vec;
use serde::Deserialize;

use super::{
    blob_digest, check_header, crc_step, state_part_len, StateError, StateHeader, StatePart,
    OLD_VERSION, STATE_CHECK_LEN, STATE_MAGIC, STATE_VERSION,
};
use crate::adapter::Adapter;
use crate::config::Config;
use crate::memory::{MemoryEntry, VerificationMemory};
use crate::report::Counters;

/// The counters of state format versions 2 and 3: [`Counters`] without
/// `saturated_steps` and `no_op_retains`, read only to recognise a version 2
/// blob whole (and refuse it by version).
#[derive(serde::Deserialize)]
#[allow(dead_code)] // read for its length only
struct OldCounters {
    episodes: u32,
    decisions: u32,
    observations: u32,
    skipped: [u32; 3],
    proposals: u32,
    retained: u32,
    rolled_back: [u32; 4],
    inserted: u32,
}
use crate::reranker::Params;
use crate::step::{validate_step, Candidate};

/// What a pass of a [`StateImport`] does with the parts it reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImportPass {
    /// Decode and check every part, note its digest, and verify the blob's
    /// CRC-32 check; the adapter is not touched.
    Check,
    /// Decode every part again, compare its digest with the checked pass's,
    /// and write it into the adapter.
    Apply,
}

/// The parts of a blob in the order an import reads them (the field order
/// of the `Adapter` serde derive, after the header, then the check).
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
    /// The 4-byte CRC-32 at the end.
    Check,
    /// Check pass, after a refusal: the rest of the blob is only hashed.
    Skip,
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
            Part::Check => 10,
            Part::Entry(_) | Part::Skip | Part::End => return None,
        })
    }
}

/// Parts of a blob that are not memory entries.
const FIXED_PARTS: usize = 11;

/// A state import that reads a blob one part at a time, in two passes over
/// the same bytes, so that no buffer ever holds the whole blob.
///
/// The [`ImportPass::Check`] pass decodes and checks every part (each
/// invariant [`Adapter::import_state`] promises), notes each part's 64-bit
/// FNV-1a digest, and runs the CRC-32 of the blob's bytes; the adapter is
/// untouched, so a blob that fails leaves it bit-identical. The Check pass
/// refuses only at its end ([`StateImport::finish`], after the blob's last
/// byte): a blob whose CRC-32 check fails is refused
/// [`StateError::Checksum`] whatever else is wrong with it (every
/// single-byte corruption is); a blob whose check holds gets the refusal of
/// the first part that failed, if any. (A whole blob of format version 2,
/// which had no check, is refused [`StateError::UnsupportedVersion`].)
///
/// The [`ImportPass::Apply`] pass ([`StateImport::into_apply`]) reads the
/// same bytes again, refuses a part whose digest differs from the checked
/// one ([`StateError::Changed`], the only refusal of an Apply pass) before
/// writing it, and writes every other part into the adapter; its
/// [`StateImport::finish`] refreshes the derived state. An Apply pass that
/// stops early leaves the adapter holding part of the blob: the device
/// service refuses to compute on such an adapter until a whole import or a
/// reset.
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
    /// Length of the blob.
    total: u32,
    /// Bytes of the blob read by this pass.
    pos: u32,
    /// CRC-32 register over the bytes before the check.
    register: u32,
    /// The blob's last [`STATE_CHECK_LEN`] bytes: its stored check.
    stored: [u8; STATE_CHECK_LEN],
    /// Check pass: the first part that failed.
    refusal: Option<StateError>,
    /// The header names [`OLD_VERSION`] (read without the check).
    old: bool,
    /// A Check pass that finished and passed.
    passed: bool,
    fixed: [u64; FIXED_PARTS],
    entries: [u64; M],
}

impl<const N: usize, const F: usize, const H: usize, const M: usize> Default
    for StateImport<N, F, H, M>
{
    fn default() -> Self {
        Self::new(0)
    }
}

impl<const N: usize, const F: usize, const H: usize, const M: usize> StateImport<N, F, H, M> {
    /// The Check pass of a new import of a blob of `total` bytes.
    pub fn new(total: usize) -> Self {
        StateImport {
            pass: ImportPass::Check,
            next: Part::Header,
            memory_len: 0,
            finite: true,
            total: u32::try_from(total).unwrap_or(u32::MAX),
            pos: 0,
            register: !0,
            stored: [0; STATE_CHECK_LEN],
            refusal: None,
            old: false,
            passed: false,
            fixed: [0; FIXED_PARTS],
            entries: [0; M],
        }
    }

    /// The Apply pass over the same blob, after a Check pass that finished
    /// and passed. (After anything else, the Apply pass refuses the first
    /// part.)
    pub fn into_apply(self) -> Self {
        let checked = self.pass == ImportPass::Check && self.passed;
        StateImport {
            pass: ImportPass::Apply,
            next: if checked { Part::Header } else { Part::End },
            memory_len: 0,
            finite: true,
            pos: 0,
            register: !0,
            refusal: None,
            passed: false,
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

    /// Reads the whole blob `bytes` (of the length given to [`Self::new`]):
    /// every part, then [`Self::finish`].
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
                None => break,
            }
        }
        if !rest.is_empty() {
            let e = self.refused(StateError::TrailingBytes);
            if self.pass == ImportPass::Apply {
                return Err(e);
            }
        }
        self.finish(adapter)
    }

    /// After the blob's last byte: the verdict. Ending a Check pass, its
    /// refusal, if any: [`StateError::Checksum`] if the blob's check fails,
    /// else the first failed part's. Ending an Apply pass, recomputes the
    /// memory's cached terms of `J(phi_t)` and the pending step's evaluation.
    pub fn finish(&mut self, adapter: &mut Adapter<N, F, H, M>) -> Result<(), StateError> {
        if self.pass == ImportPass::Apply {
            if !self.complete() {
                return Err(StateError::Changed);
            }
            adapter
                .memory
                .refresh_terms(&adapter.retained.params, adapter.config.alpha);
            adapter.refresh_pending_eval();
            return Ok(());
        }
        if self.pos < self.total {
            // Fewer bytes than announced.
            self.refuse(StateError::Decode);
        }
        let whole_old = self.old && self.refusal.is_none() && self.complete();
        let computed = !self.register;
        let found = u32::from_le_bytes(self.stored);
        let verdict = if whole_old || (self.old && computed == found) {
            Err(StateError::UnsupportedVersion {
                found: OLD_VERSION,
                expected: STATE_VERSION,
            })
        } else if computed != found || (self.total as usize) < STATE_CHECK_LEN {
            Err(StateError::Checksum { found, computed })
        } else if let Some(e) = self.refusal {
            Err(e)
        } else if !self.complete() {
            Err(StateError::Decode)
        } else {
            Ok(())
        };
        self.next = Part::End;
        self.passed = verdict.is_ok();
        verdict
    }

    /// Check pass: notes the first refusal; the rest of the blob is only
    /// hashed. Apply pass: any refusal is [`StateError::Changed`] (the
    /// Check pass accepted these bytes).
    fn refuse(&mut self, e: StateError) {
        if self.pass == ImportPass::Check {
            if self.refusal.is_none() {
                self.refusal = Some(e);
            }
            if self.next != Part::End {
                self.next = Part::Skip;
            }
        }
    }

    /// [`Self::refuse`], and the error to return now: none in a Check pass
    /// (its refusals wait for the check), `Changed` in an Apply pass.
    fn refused(&mut self, e: StateError) -> StateError {
        self.refuse(e);
        if self.pass == ImportPass::Check {
            self.refusal.unwrap_or(e)
        } else {
            StateError::Changed
        }
    }

    /// Takes `bytes`, the next bytes of the blob, into the running check.
    fn absorb(&mut self, bytes: &[u8]) {
        let body = self.total.saturating_sub(STATE_CHECK_LEN as u32);
        for &b in bytes {
            if self.pos < body {
                self.register = crc_step(self.register, b);
            } else if let Some(s) = self.stored.get_mut((self.pos - body) as usize) {
                *s = b;
            }
            self.pos = self.pos.saturating_add(1);
        }
    }

    /// Reads the next part from the front of `input`: `Some(bytes used)`,
    /// or `None` when `input` holds only the beginning of the part (or is
    /// empty). A Check pass refuses nothing here (see [`Self::finish`]); an
    /// Apply pass refuses a part that differs from the checked one.
    pub fn part(
        &mut self,
        adapter: &mut Adapter<N, F, H, M>,
        input: &[u8],
    ) -> Result<Option<usize>, StateError> {
        match self.part_inner(adapter, input) {
            Ok(used) => Ok(used),
            Err(e) => {
                let e = self.refused(e);
                match (self.pass, self.next) {
                    // Noted; the rest of the bytes is only hashed.
                    (ImportPass::Check, Part::Skip) => Ok(Some(0)),
                    // Bytes after the blob's end: left unread.
                    (ImportPass::Check, _) => Ok(None),
                    (ImportPass::Apply, _) => Err(e),
                }
            }
        }
    }

    fn part_inner(
        &mut self,
        adapter: &mut Adapter<N, F, H, M>,
        input: &[u8],
    ) -> Result<Option<usize>, StateError> {
        let corrupt = |part| Err(StateError::Corrupt(part));
        // The parts end where the check begins (a blob of the old version
        // has none).
        let end = if self.old {
            self.total
        } else {
            self.total.saturating_sub(STATE_CHECK_LEN as u32)
        };
        let room = end.saturating_sub(self.pos) as usize;
        let rest = (self.total.saturating_sub(self.pos)) as usize;
        let body = input.get(..room.min(input.len())).unwrap_or(&[]);
        // Every byte of the part is available: it cannot be incomplete.
        let whole = body.len() == room;
        // Parameters and moments: non-finite values are refused once all
        // three sets have decoded (at the second moment).
        let note_finite = |p: &Params<F, H>, s: &mut Self| -> Result<(), StateError> {
            s.finite &= p.is_finite();
            Ok(())
        };
        let part = self.next;
        let used = match part {
            Part::Header => self.read::<StateHeader>(
                body,
                whole,
                |h, s| {
                    if h.magic == STATE_MAGIC && h.version == OLD_VERSION {
                        s.old = true;
                        Ok(())
                    } else {
                        check_header::<N, F, H, M>(h)
                    }
                },
                |_| {},
            )?,
            Part::Config => self.read::<Config>(
                body,
                whole,
                |c, _| c.validate(M).map_err(StateError::InvalidConfig),
                |c| adapter.config = c,
            )?,
            Part::Params => self
                .read::<Params<F, H>>(body, whole, note_finite, |p| adapter.retained.params = p)?,
            Part::Step => self.read::<u32>(
                body,
                whole,
                |_, _| Ok(()),
                |t| adapter.retained.optimizer.step = t,
            )?,
            Part::FirstMoment => self.read::<Params<F, H>>(body, whole, note_finite, |p| {
                adapter.retained.optimizer.m = p
            })?,
            Part::SecondMoment => self.read::<Params<F, H>>(
                body,
                whole,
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
                body,
                whole,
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
                body,
                whole,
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
                body,
                whole,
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
                body,
                whole,
                |p, _| match p.as_deref() {
                    Some(p) => validate_step::<N, F>(p)
                        .map(|_| ())
                        .map_err(|_| StateError::Corrupt(StatePart::Pending)),
                    None => Ok(()),
                },
                |p| adapter.pending = p,
            )?,
            Part::Counters => {
                let used = if self.old {
                    // Version 2 has the counters of before the health
                    // diagnostics; it is only recognised, never applied.
                    self.read::<OldCounters>(body, whole, |_, _| Ok(()), |_| {})?
                } else {
                    self.read::<Counters>(body, whole, |_, _| Ok(()), |c| adapter.counters = c)?
                };
                // The counters end the parts: bytes between them and the
                // check are not part of a blob.
                if used.is_some_and(|n| n != room) {
                    return Err(StateError::TrailingBytes);
                }
                used
            }
            Part::Check => {
                let Some(check) = input.get(..STATE_CHECK_LEN) else {
                    return Ok(None);
                };
                self.read::<[u8; STATE_CHECK_LEN]>(check, true, |_, _| Ok(()), |_| {})?
            }
            Part::Skip => {
                let n = rest.min(input.len());
                self.absorb(input.get(..n).unwrap_or(&[]));
                if self.pos >= self.total {
                    self.next = Part::End;
                }
                return Ok(if n == 0 { None } else { Some(n) });
            }
            Part::End if input.is_empty() => None,
            Part::End => return Err(StateError::TrailingBytes),
        };
        if let Some(n) = used {
            self.absorb(input.get(..n).unwrap_or(&[]));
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
                Part::Counters if self.old => Part::End,
                Part::Counters => Part::Check,
                Part::Check | Part::Skip | Part::End => Part::End,
            };
        }
        Ok(used)
    }

    /// Decodes one part of type `T` from the front of `input`, checks it
    /// (both passes), notes or compares its digest, and (Apply pass) hands
    /// it to `apply`. `whole`: `input` holds every byte the part may use.
    /// Not inlined: the stack holds one part at a time.
    #[inline(never)]
    fn read<'a, T: Deserialize<'a>>(
        &mut self,
        input: &'a [u8],
        whole: bool,
        check: impl FnOnce(&T, &mut Self) -> Result<(), StateError>,
        apply: impl FnOnce(T),
    ) -> Result<Option<usize>, StateError> {
        let (value, rest) = match postcard::take_from_bytes::<T>(input) {
            Ok(x) => x,
            Err(postcard::Error::DeserializeUnexpectedEnd)
                if !whole && input.len() < state_part_len::<N, F, H, M>() =>
            {
                return Ok(None)
            }
            Err(_) => return Err(StateError::Decode),
        };
        let used = input.len() - rest.len();
        let digest = blob_digest(input.get(..used).unwrap_or(&[]));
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
            ImportPass::Apply => {}
        }
        check(&value, self)?;
        if self.pass == ImportPass::Apply {
            apply(value);
        }
        Ok(Some(used))
    }
}
