//! The deterministic synthetic step stream of the on-device benchmark
//! (`cgpi-fw/src/stream.rs`), as a crate the host tests depend on: the one
//! place that includes the firmware's file, so every test reproduces the
//! device's results from the same source.
//!
//! Owns: nothing but the re-export. Must not touch: the stream itself (it
//! lives with the firmware, which runs it on the Cortex-M4).
//!
//! Depends on `cgpi-core` only, so `cgpi-host` can take it as a
//! dev-dependency without a cycle. Tests of `cgpi-core` that need the
//! stream live in the `cgpi-tests` crate (`tests/tests/canonical_nan.rs`),
//! which depends on it normally.

#![no_std]

#[path = "../../../cgpi-fw/src/stream.rs"]
mod stream;

pub use stream::*;
