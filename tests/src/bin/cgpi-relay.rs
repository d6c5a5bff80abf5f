//! `cgpi-relay DEVICE_PTY [P_BYTE [SEED]]`: a faulty line between a new pty
//! and `DEVICE_PTY` (the firmware under QEMU), for host programs tested on a
//! real pty (`cgpi-py`'s tests). Prints `relay: PATH` once the host end is
//! open, then relays until stdin closes; prints the byte and fault counts on
//! stderr at the end. See `cgpi_tests::relay`.

use std::io::{BufRead, Write};

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parse = |i: usize, default: f64| -> Result<f64, String> {
        match args.get(i) {
            None => Ok(default),
            Some(s) => s.parse::<f64>().map_err(|e| format!("{s}: {e}")),
        }
    };
    let run = || -> Result<(), String> {
        let device = args
            .first()
            .ok_or("usage: cgpi-relay DEVICE_PTY [P_BYTE [SEED]]")?;
        let p = parse(1, 1e-3)?;
        if !(0.0..=1.0).contains(&p) {
            return Err(format!("P_BYTE {p}: not a probability"));
        }
        let seed = parse(2, 1.0)? as u64;
        let relay = cgpi_tests::relay::Relay::start(device, seed, p)?;
        let mut out = std::io::stdout().lock();
        writeln!(out, "relay: {}", relay.pty).map_err(|e| e.to_string())?;
        out.flush().map_err(|e| e.to_string())?;
        for line in std::io::stdin().lock().lines() {
            if line.is_err() {
                break;
            }
        }
        let (b, f) = (relay.bytes(), relay.faults());
        eprintln!(
            "cgpi-relay: {} bytes to the device ({} damaged), {} to the host ({} damaged)",
            b.0, f.0, b.1, f.1
        );
        Ok(())
    };
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cgpi-relay: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
