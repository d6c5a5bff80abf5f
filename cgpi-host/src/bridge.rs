//! `cgpi bridge`: JSON lines on stdin/stdout for the perception computer.
//! (Being written: see BRIDGE.md once it lands.)

use std::path::PathBuf;

/// Options of `cgpi bridge`.
#[derive(Clone, Debug)]
pub struct BridgeOptions {
    /// Serial device of the microcontroller (`None` with `virtual_device`).
    pub device: Option<String>,
    pub baud: u32,
    /// Use the in-process device service instead of a microcontroller.
    pub virtual_device: bool,
    /// Record a step log here.
    pub log: Option<PathBuf>,
    /// Configuration sent to the device before the session (default: the core's default).
    pub config: Option<cgpi_core::Config>,
}

/// Runs the bridge until stdin closes.
pub fn run(_opts: BridgeOptions) -> Result<(), String> {
    Err("cgpi bridge is not implemented yet".into())
}
