//! # cgpi-core: Credit-Guided Policy Improvement without a heap
//!
//! A frozen vision-language navigation backbone scores the candidate moves
//! (plus STOP) at every step. CGPI adapts a tiny residual reranker on top of
//! those scores at test time, without any reward, in an
//! *identify – propose – verify – retain* loop. This crate is that loop,
//! exactly as pinned down by `docs/METHOD.md` (cited below as §N),
//! in `#![no_std]` Rust with no allocator and no `unsafe`, so the same code
//! runs on a robot's Cortex-M4F companion microcontroller and on a desk.
//!
//! ## The two phases
//!
//! ```
//! use cgpi_core::{Candidate, Config, Outcome, UpdateOutcome};
//! use cgpi_core::profile::FirmwareAdapter;
//!
//! let mut adapter = FirmwareAdapter::new(Config::default()).unwrap();
//! adapter.begin_episode();
//! // Phase 1: the backbone's logits, reranker features and pre-action evidence.
//! let step = [
//!     Candidate::movement(1.2, [0.1; 8], [0.4, 0.3, 0.2, -0.1]),
//!     Candidate::movement(0.7, [-0.3; 8], [-0.2, 0.0, 0.1, 0.3]),
//!     Candidate::stop(-1.0, [0.0; 8], [-1.0, -1.0, -1.0, -1.0]),
//! ];
//! let scores = adapter.decide(&step).unwrap();
//! assert_eq!(scores.probs.len(), 3);
//! // Phase 2: the robot executed candidate 0; the next observation's evidence.
//! let report = adapter.observe(&Outcome::moved(0, [0.9, 0.8, 0.6, 0.0])).unwrap();
//! // The memory is still empty, so nothing can be verified yet.
//! assert!(matches!(report.outcome, UpdateOutcome::RolledBack(_) | UpdateOutcome::Skipped(_)));
//! ```
//!
//! ## Design
//!
//! **Capacity lives in the type.** `Adapter<N, F, H, M>` holds at most `N`
//! candidates per step, `F` reranker features, `H` hidden units and `M`
//! verification-memory entries; `K = 4` evidence views. Everything is a
//! fixed-size array, a `heapless::Vec` or an `nalgebra` static matrix, so
//! `size_of::<Adapter<..>>()` is the whole memory cost (see [`profile`]).
//! Dimension limits are checked at compile time.
//!
//! **One module per concern, named after the paper.**
//! `step` (the input and its validation), `reranker` (`r_phi`, §1),
//! `policy` (`pi0`, `pit`, drift, §1), `credit` (§2), `proposal` (gate,
//! loss and gradient, §3), `optim` (SGD and Adam, §3), `memory` (the
//! verification memory and `J`, §4), `retention` (the ordered
//! retain/rollback rules, §4), `report` (§6), `adapter` (the loop and the
//! protocols of §5) and `config`. Their public types are re-exported here,
//! at the crate root, which is their one path. Five modules are public for
//! what is not a type of the method: [`state`] (the blob's sizes, digest and
//! configuration), [`wire`] (the serial protocol), [`profile`] (the two
//! dimension profiles), [`rng`] and [`math`]. Outside the loop, a step is
//! scored under any parameters with [`Params::policy`] (a [`StepPolicy`]),
//! the candidate `phi+` a step verified comes from
//! [`Adapter::observe_verified`], and [`RetainedState::step`] is one
//! optimiser step.
//!
//! ## What the crate owns and must not touch
//!
//! Owns: the method of `docs/METHOD.md` §1–§6 in `f32` (the numerics of
//! [`NUMERICS_VERSION`]), the adapter's whole state and its blob
//! ([`STATE_VERSION`]), and the device side of the serial protocol
//! ([`wire::PROTOCOL_VERSION`]), which the firmware runs unchanged. Must not
//! touch: I/O of any kind, an allocator, `unsafe`, a panic on any input, the
//! frozen backbone (the crate only ever sees its logits), anything the
//! adapter may not know (no oracle, no goal, no reward), and everything host
//! side (step logs, the evaluation metrics of §7, simulators).
//!
//! **Retention is assignment, rollback is doing nothing.** A proposal is
//! computed into a fresh `(phi+, omega+)` value from a borrowed snapshot of
//! the retained state. Retention assigns it; rollback drops it. The retained
//! state is never modified in place, so rollback is bit-exact by construction.
//!
//! **Bad input cannot hurt.** Every public operation validates its whole
//! input before the first write and returns a typed, `Display`-able error
//! ([`DecideError`], [`ObserveError`], [`ConfigError`], [`StateError`]); on
//! error the adapter is bit-identical to before (its [`Adapter::digest`]
//! does not change). Numerical trouble that valid input can still cause
//! (an overflow to infinity, a NaN) is absorbed by the rules: every gate
//! and retention comparison is written so that NaN fails it, and a
//! non-finite candidate is rolled back with reason `NonFinite`.
//! No code path panics; CI checks the crate builds for `thumbv7em-none-eabihf`.
//!
//! **Bit-identical everywhere.** All arithmetic is `f32` in a fixed order,
//! `tanh`, `exp` and `log` are the crate's own [`math`] (IEEE `+ - * /` and
//! bit manipulation only), the rest of `libm` that remains is deterministic
//! on every target (`sqrtf` and `fabsf`, which IEEE 754 defines exactly, and
//! Adam's software `powf`), and Rust never fuses or reorders float
//! operations, so the same inputs give the same bits on x86-64 and on a
//! Cortex-M4F. The initial reranker comes from an integer PRNG
//! ([`rng::SplitMix64`]). The one thing hardware does differently is the
//! sign and payload of a NaN, so every NaN in a reported value is made
//! canonical (`0x7fc00000`); NaN never enters the state.
//!
//! ## Where the spec left a choice
//!
//! * `J` of an empty memory is 0, so `Delta = 0` (reachable only with `warmup = 0`).
//! * A candidate whose parameters *or optimiser moments* are not all finite
//!   is rolled back (`NonFinite`) before rule 1, so even `DirectCommit` never
//!   retains a NaN or an infinite moment (which would freeze Adam for good).
//! * When several gate conditions fail, the reason reported is the first in
//!   §3's order: `WeakCredit`, `Drifted`, `Disabled`.
//! * `Delta` and `D(phi+; s_t)` are reported for every finite candidate
//!   (§6), whichever rule decides.
//! * An interaction whose own `log pit(a)` is not finite (finite but extreme
//!   base logits, near `±f32::MAX`) is not inserted into the memory: its
//!   term would make `J` infinite and block every later verification.
//! * A `decide` while another decision is pending replaces it;
//!   `begin_episode` drops it.
//! * A candidate with `pit_j = 0` contributes 0 to the drift.
//! * SGD leaves `omega` untouched; Adam's `b^t` is `libm::powf(b, t)`
//!   (software, the same bits on every target; replacing it would be a new
//!   numerics version).
//! * `tanh`, `exp` and `log` are the crate's own [`math`] functions rather
//!   than `libm`'s (numerics version 2; version 1 used `libm`'s `tanhf`,
//!   `expf` and `logf`): their accuracy is stated and tested against an
//!   `f64` reference over the whole `f32` range.
//! * Health diagnostics (`docs/METHOD.md` §6, §9): a residual is saturated
//!   when `|tanh r| >= 1 - 2^-24` ([`SATURATED_TANH`]) under `phi_t`; a
//!   retain is a no-op when no probability of the step moves by more than
//!   `2^-23` ([`NO_OP_BOUND`]), compared on the drift's own exponentials.
//!   No rule reads them: the numerics are unchanged.

#![no_std]
#![cfg_attr(feature = "core-float-math", feature(core_float_math))]
#![deny(unsafe_code)]
#![warn(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

// `std` only for the run-time CPU detection of `isa` (feature `runtime-dispatch`).
#[cfg(all(feature = "runtime-dispatch", target_arch = "x86_64"))]
extern crate std;

/// Version of the numerics: the exact arithmetic (operation order and the
/// transcendental functions) that turns inputs into outputs. Outputs are
/// bit-identical between two builds only when this number is equal; the state
/// blob, the step log and the device's `Info` carry it, and a blob or log of
/// another version is refused with a message that names both versions.
///
/// * 1: `libm`'s `tanhf`, `expf`, `logf`; nalgebra's matrix-vector product and dot.
/// * 2: the crate's own [`math`] transcendentals; the forward pass of
///   the reranker (`Params`) with every sum in index order.
pub const NUMERICS_VERSION: u16 = 2;

mod adapter;
mod checksum;
mod config;
mod credit;
pub mod isa;
pub mod math;
mod memory;
mod optim;
mod policy;
mod proposal;
mod report;
mod reranker;
mod retention;
pub mod rng;
pub mod state;
mod step;
pub mod text;
pub mod wire;

pub use adapter::{Adapter, RetainedState, Scores};
pub use config::{
    Ablation, Config, ConfigError, ConfigField, EvidenceStats, Optimizer, Protocol, SignalVariant,
};
pub use credit::CreditKind;
pub use memory::{MemoryCandidate, MemoryEntry, VerificationMemory};
pub use optim::OptimizerState;
pub use policy::StepPolicy;
pub use proposal::SkipReason;
pub use report::{Counters, UpdateOutcome, UpdateReport, NO_OP_BOUND, SATURATED_TANH};
pub use reranker::Params;
pub use retention::RollbackReason;
pub use state::format::{StateError, StateHeader, StatePart, STATE_MAGIC, STATE_VERSION};
pub use step::{
    Candidate, CandidateField, CandidateKind, DecideError, Evidence, ObserveError, Outcome, K,
};

/// The two dimension profiles the project builds and measures: the one
/// definition of their sizes. Firmware, host, bridge and simulator take
/// their `N`, `F`, `H`, `M` and buffer sizes from here.
pub mod profile {
    /// One profile: its dimensions, the buffer sizes derived from them, and
    /// the adapter and device-service types.
    macro_rules! profile {
        ($(#[$doc:meta])* $name:ident: N = $n:literal, F = $f:literal, H = $h:literal, M = $m:literal) => {
            $(#[$doc])*
            pub mod $name {
                use crate::state::{state_blob_len, state_part_len};
                use crate::wire::{request_frame_len, response_frame_len, DeviceService};

                /// Candidates per step.
                pub const N: usize = $n;
                /// Reranker features per candidate.
                pub const F: usize = $f;
                /// Hidden units of the reranker.
                pub const H: usize = $h;
                /// Verification memory entries.
                pub const M: usize = $m;
                /// Largest request frame (receive buffer).
                pub const RX: usize = request_frame_len::<N, F>();
                /// Largest response frame (transmit buffer).
                pub const TX: usize = response_frame_len::<N>();
                /// Largest state blob (`GetState` / `PutState` transfer).
                pub const STATE: usize = state_blob_len::<N, F, H, M>();
                /// Largest part of a state blob: the service's import buffer
                /// (`PutState` holds one part at a time, never the blob).
                pub const STATE_PART: usize = state_part_len::<N, F, H, M>();

                /// The adapter of this profile.
                pub type Adapter = crate::Adapter<N, F, H, M>;
                /// The device service of this profile, with its buffers.
                pub type Service = DeviceService<N, F, H, M, RX, TX, STATE_PART>;
            }
        };
    }

    profile! {
        /// Firmware profile for small Cortex-M4F parts: N = 8, F = 8, H = 8, M = 32.
        firmware: N = 8, F = 8, H = 8, M = 32
    }

    profile! {
        /// Reference dimensions for benchmarks: N = 16, F = 16, H = 16, M = 64.
        reference: N = 16, F = 16, H = 16, M = 64
    }

    profile! {
        /// The small profile, for parts with 16 KiB of RAM (the micro:bit's
        /// nRF51822): the firmware profile's N, F and H with half its
        /// verification memory, N = 8, F = 8, H = 8, M = 16. What it costs:
        /// the verification objective `J` (`docs/METHOD.md` §4) averages over
        /// at most 16 remembered interactions instead of 32, so a proposal is
        /// checked against a shorter past, and the memory forgets an
        /// interaction after 16 credit-supported steps instead of 32.
        small: N = 8, F = 8, H = 8, M = 16
    }

    /// [`firmware::Adapter`].
    pub type FirmwareAdapter = firmware::Adapter;
    /// [`reference::Adapter`].
    pub type ReferenceAdapter = reference::Adapter;
}
