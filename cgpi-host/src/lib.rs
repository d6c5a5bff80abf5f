//! # cgpi-host: the desk and robot side of CGPI
//!
//! For now this crate holds the `cgpi` command line and the synthetic
//! episode stream of its `demo` main job ([`synthetic`]). The serial link,
//! step logs, replay and the bridge for the perception computer come next
//! (see the README's roadmap).

pub mod bridge;
pub mod config_file;
pub mod engine;
pub mod json;
pub mod link;
pub mod plot;
pub mod qemu;
pub mod replay;
pub mod sim;
pub mod steplog;
pub mod summary;
pub mod synthetic;
