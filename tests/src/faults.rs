//! A faulty line and a device that reboots: the test-side proxy between a
//! host `Link` and a device's UART.
//!
//! Owns: byte faults (flipped, dropped and inserted bytes, from a seeded
//! generator) and scheduled reboots of the device behind it. Must not
//! touch: the protocol; it only damages bytes and pulls the plug.
//!
//! Delimiters (0x00) are created, dropped and damaged only when
//! `delimiters` is set: a lost delimiter merges a frame with the next, which
//! the device answered with a `seq` no CRC checked until issue 9 item 1 was
//! fixed (protocol version 2: no answer to an unverified frame names a
//! `seq`). The reset test sets it.

use std::io;
use std::time::Duration;

use cgpi_host::bridge::{VirtualService, VirtualTransport};
use cgpi_host::link::{InProcess, Transport};

/// A device that can be rebooted.
pub trait Resettable {
    /// A warm reset (RAM kept): watchdog, brown-out, QEMU `system_reset`.
    fn warm_reset(&mut self) -> Result<(), String>;
    /// A power cut (RAM lost).
    fn power_cut(&mut self) -> Result<(), String>;
}

/// What happens at a scheduled point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// Warm reset before the request of this send reaches the device.
    ResetBefore,
    /// Warm reset just after the request was sent (the device may have
    /// applied it; its answer is lost).
    ResetAfter,
    /// Power cut before the request is sent.
    PowerCutBefore,
    /// Power cut after the request was sent.
    PowerCutAfter,
}

/// SplitMix64.
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }
}

/// Seeded byte faults of one direction (or both) of a line: each byte is,
/// with probability `p_byte`, flipped in one bit, dropped, preceded by an
/// inserted random byte, or duplicated; bytes are never reordered.
#[derive(Clone, Debug)]
pub struct LineNoise {
    rng: Rng,
    /// Probability that a byte is damaged.
    pub p_byte: f64,
    /// Damage delimiters (0x00) too, and let a flip or an insertion create
    /// one (see the module docs).
    pub delimiters: bool,
    /// Bytes damaged so far.
    pub faults: u64,
}

impl LineNoise {
    pub fn new(seed: u64, p_byte: f64, delimiters: bool) -> Self {
        LineNoise {
            rng: Rng(seed),
            p_byte,
            delimiters,
            faults: 0,
        }
    }

    /// `bytes` as they arrive at the other end.
    pub fn damage(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(bytes.len() + 4);
        for &b in bytes {
            if b == 0 && !self.delimiters || self.rng.unit() >= self.p_byte {
                out.push(b);
                continue;
            }
            self.faults += 1;
            match self.rng.below(4) {
                0 => {
                    let mut x = b ^ (1 << self.rng.below(8));
                    if x == 0 && !self.delimiters {
                        x = b ^ 0x80 ^ 0x01;
                    }
                    out.push(x);
                }
                1 => {} // dropped
                2 => {
                    let lo = u64::from(!self.delimiters);
                    out.push((lo + self.rng.below(256 - lo)) as u8);
                    out.push(b);
                }
                _ => {
                    out.push(b);
                    out.push(b);
                }
            }
        }
        out
    }

    /// The generator, for timing decisions that follow the same seed.
    pub fn rng(&mut self) -> &mut Rng {
        &mut self.rng
    }
}

/// The proxy: `inner` behind a damaged line, rebooted at scheduled sends.
pub struct Faulty<T> {
    pub inner: T,
    noise: LineNoise,
    /// `(send index, event)`, sorted.
    events: Vec<(u64, Event)>,
    sends: u64,
    /// Events applied so far, in order.
    pub applied: Vec<(u64, Event)>,
}

impl<T: Transport + Resettable> Faulty<T> {
    /// `inner` behind a line that damages bytes with probability `p_byte`,
    /// delimiters too when `delimiters` is set.
    pub fn new(
        inner: T,
        seed: u64,
        p_byte: f64,
        delimiters: bool,
        mut events: Vec<(u64, Event)>,
    ) -> Self {
        events.sort_by_key(|e| e.0);
        Faulty {
            inner,
            noise: LineNoise::new(seed, p_byte, delimiters),
            events,
            sends: 0,
            applied: Vec::new(),
        }
    }

    /// Bytes damaged so far.
    pub fn faults(&self) -> u64 {
        self.noise.faults
    }

    fn fire(&mut self, after: bool) -> io::Result<()> {
        while let Some(&(at, ev)) = self.events.first() {
            let is_after = matches!(ev, Event::ResetAfter | Event::PowerCutAfter);
            let due = at < self.sends || (at == self.sends && is_after == after);
            if !due {
                return Ok(());
            }
            self.events.remove(0);
            if after {
                // Let the device start on the request (a real reset lands anywhere).
                std::thread::sleep(Duration::from_millis(self.noise.rng().below(4)));
            }
            let r = match ev {
                Event::ResetBefore | Event::ResetAfter => self.inner.warm_reset(),
                Event::PowerCutBefore | Event::PowerCutAfter => self.inner.power_cut(),
            };
            r.map_err(io::Error::other)?;
            self.applied.push((self.sends, ev));
        }
        Ok(())
    }

    /// Events not applied yet.
    pub fn remaining(&self) -> usize {
        self.events.len()
    }
}

impl<T: Transport + Resettable> Transport for Faulty<T> {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.sends += 1;
        self.fire(false)?;
        let damaged = self.noise.damage(bytes);
        self.inner.send(&damaged)?;
        self.fire(true)
    }

    fn recv(&mut self, buf: &mut [u8], wait: Duration) -> io::Result<usize> {
        let mut tmp = vec![0u8; buf.len() / 2];
        let n = self.inner.recv(&mut tmp, wait)?;
        let damaged = self.noise.damage(&tmp[..n]);
        let m = damaged.len().min(buf.len());
        buf[..m].copy_from_slice(&damaged[..m]);
        Ok(m)
    }
}

/// The firmware's device service in this process (the firmware profile,
/// as `cgpi bridge --virtual` runs it), rebooted on demand: a warm reset
/// and a power cut both start a fresh service (default configuration, no
/// session); the boot counter survives a warm reset only.
pub struct VirtualDevice {
    pub transport: VirtualTransport,
    pub boot: u32,
}

impl VirtualDevice {
    pub fn new() -> Self {
        VirtualDevice {
            transport: Self::service(1),
            boot: 1,
        }
    }

    fn service(boot: u32) -> VirtualTransport {
        let adapter = cgpi_core::Adapter::new(cgpi_core::Config::default())
            .unwrap_or_else(|e| panic!("default configuration: {e}"));
        let mut s = VirtualService::new(adapter, [0, 1, 0]);
        s.set_boot(boot);
        InProcess::new(s)
    }
}

impl Default for VirtualDevice {
    fn default() -> Self {
        Self::new()
    }
}

impl Resettable for VirtualDevice {
    fn warm_reset(&mut self) -> Result<(), String> {
        self.boot += 1;
        self.transport = Self::service(self.boot);
        Ok(())
    }
    fn power_cut(&mut self) -> Result<(), String> {
        self.boot = 1;
        self.transport = Self::service(1);
        Ok(())
    }
}

impl Transport for VirtualDevice {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.transport.send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], wait: Duration) -> io::Result<usize> {
        self.transport.recv(buf, wait)
    }
}
