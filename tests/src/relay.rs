//! A faulty serial line on real ptys: the relay between a host program
//! (`cgpi bridge --device`, `cgpi replay --device`, `cgpi.Device`) and a
//! device's UART (the firmware under QEMU).
//!
//! Owns: a fresh pty pair whose slave end the host opens like any serial
//! port, the device's pty on the other side, and seeded byte faults in both
//! directions ([`LineNoise`]: bit flips, drops, inserted and duplicated
//! bytes, delimiters included, never reordered). Must not touch: the
//! protocol; it only moves bytes and damages some.
//!
//! The host end may be closed and opened again (a host program killed and
//! restarted on the same path): the relay waits for it. When the device's
//! pty goes away (QEMU killed), the relay keeps the host end open and
//! silent, as a line whose device lost power.
//!
//! `cgpi-relay` (`tests/src/bin/cgpi-relay.rs`) runs it as a process.

use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

use crate::faults::LineNoise;

/// Counters of a running relay.
#[derive(Default, Debug)]
pub struct RelayCounts {
    /// Bytes from the host to the device, and of those damaged.
    pub to_device: AtomicU64,
    pub to_device_faults: AtomicU64,
    /// Bytes from the device to the host, and of those damaged.
    pub to_host: AtomicU64,
    pub to_host_faults: AtomicU64,
}

/// A running relay (stopped when dropped).
pub struct Relay {
    /// The path the host opens.
    pub pty: String,
    pub counts: Arc<RelayCounts>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Relay {
    /// Opens `device` (a pty path) and a new pty pair for the host; bytes
    /// are damaged with probability `p_byte` each, from generators seeded by
    /// `seed`.
    pub fn start(device: &str, seed: u64, p_byte: f64) -> Result<Relay, String> {
        let (mut master, slave) = TTYPort::pair().map_err(|e| format!("pty pair: {e}"))?;
        let pty = slave
            .name()
            .ok_or_else(|| "the new pty has no name".to_string())?;
        // The host opens the slave by its path; the relay keeps no copy (so
        // a restarted host can open it exclusively again).
        drop(slave);
        master
            .set_timeout(Duration::from_millis(1))
            .map_err(|e| format!("pty: {e}"))?;
        let mut dev = serialport::new(device, 115_200)
            .timeout(Duration::from_millis(1))
            .open()
            .map_err(|e| format!("open {device}: {e}"))?;
        let stop = Arc::new(AtomicBool::new(false));
        let counts = Arc::new(RelayCounts::default());
        let (stop2, counts2) = (stop.clone(), counts.clone());
        let mut up = LineNoise::new(seed, p_byte, true);
        let mut down = LineNoise::new(seed ^ 0xD0_4E_11_7E, p_byte, true);
        let thread = std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while !stop2.load(Ordering::Relaxed) {
                let mut idle = true;
                // Host to device.
                match master.read(&mut buf) {
                    Ok(n) if n > 0 => {
                        idle = false;
                        let before = up.faults;
                        let out = up.damage(&buf[..n]);
                        counts2.to_device.fetch_add(n as u64, Ordering::Relaxed);
                        counts2
                            .to_device_faults
                            .fetch_add(up.faults - before, Ordering::Relaxed);
                        let _ = dev.write_all(&out);
                    }
                    Ok(_) => {}
                    Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
                    // No host has the slave open (EIO): wait for one.
                    Err(_) => std::thread::sleep(Duration::from_millis(2)),
                }
                // Device to host.
                match dev.read(&mut buf) {
                    Ok(n) if n > 0 => {
                        idle = false;
                        let before = down.faults;
                        let out = down.damage(&buf[..n]);
                        counts2.to_host.fetch_add(n as u64, Ordering::Relaxed);
                        counts2
                            .to_host_faults
                            .fetch_add(down.faults - before, Ordering::Relaxed);
                        let _ = master.write_all(&out);
                    }
                    Ok(_) => {}
                    Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
                    // The device's pty is gone (QEMU killed): a dead line.
                    Err(_) => std::thread::sleep(Duration::from_millis(2)),
                }
                if idle {
                    std::thread::yield_now();
                }
            }
        });
        Ok(Relay {
            pty,
            counts,
            stop,
            thread: Some(thread),
        })
    }

    /// Bytes damaged so far: (host to device, device to host).
    pub fn faults(&self) -> (u64, u64) {
        (
            self.counts.to_device_faults.load(Ordering::Relaxed),
            self.counts.to_host_faults.load(Ordering::Relaxed),
        )
    }

    /// Bytes carried so far: (host to device, device to host).
    pub fn bytes(&self) -> (u64, u64) {
        (
            self.counts.to_device.load(Ordering::Relaxed),
            self.counts.to_host.load(Ordering::Relaxed),
        )
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
