//! Running the firmware under QEMU: finding the images, booting one with its
//! UART on a pty, running the benchmark to completion.
//!
//! Owns: QEMU processes (always killed when their handle drops, and waited
//! for with a timeout). Must not touch: the method or the protocol.
//!
//! Every function here returns an error rather than panicking; the
//! panicking conveniences for tests live in the `cgpi-tests` crate.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The workspace root (of the source tree this binary was built from).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The release ELF of a firmware binary (`cgpi-fw` or `cgpi-fw-bench`) for
/// the QEMU board, as `.ci/fw-build.sh fw --release` leaves it, or in the
/// directory named by `CGPI_FW_DIR`; an error naming the command to run
/// when it is missing.
pub fn find_firmware(bin: &str) -> Result<PathBuf, String> {
    if let Ok(p) = std::env::var("CGPI_FW_DIR") {
        let p = PathBuf::from(p).join(bin);
        return if p.exists() {
            Ok(p)
        } else {
            Err(format!(
                "CGPI_FW_DIR names {}, which does not exist",
                p.display()
            ))
        };
    }
    let candidates = [
        root()
            .join("cgpi-fw/target/build-std/thumbv7em-none-eabihf/release")
            .join(bin),
        root()
            .join("cgpi-fw/target/thumbv7em-none-eabihf/release")
            .join(bin),
    ];
    let found: Vec<&PathBuf> = candidates.iter().filter(|p| p.exists()).collect();
    match found.as_slice() {
        [] => Err(format!(
            "firmware image `{bin}` not found (looked at {:?}).\nBuild it first: .ci/fw-build.sh fw --release\n(the README's test command, bash .ci/test.sh, does this)",
            candidates
        )),
        // Both toolchains built one: take the newer.
        many => Ok(many
            .iter()
            .max_by_key(|p| p.metadata().and_then(|m| m.modified()).ok())
            .map(|p| (*p).clone())
            .unwrap_or_else(|| many[0].clone())),
    }
}

/// An error with a clear message when `qemu-system-arm` is missing.
pub fn qemu_available() -> Result<(), String> {
    let ok = Command::new("qemu-system-arm")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok {
        Ok(())
    } else {
        Err("qemu-system-arm is not installed; .ci/setup.sh installs it (apt-get install qemu-system-arm)".into())
    }
}

fn qemu_command(elf: &Path) -> Command {
    let mut c = Command::new("qemu-system-arm");
    c.args([
        "-machine",
        "mps2-an386",
        "-cpu",
        "cortex-m4",
        "-display",
        "none",
        "-monitor",
        "none",
    ])
    .args(["-semihosting-config", "enable=on,target=native"])
    .arg("-kernel")
    .arg(elf);
    c
}

fn forward(from: impl std::io::Read, to: mpsc::Sender<String>) {
    for line in BufReader::new(from).lines().map_while(Result::ok) {
        if to.send(line).is_err() {
            break;
        }
    }
}

/// A QEMU process that is killed when dropped.
pub struct Qemu {
    child: Child,
    /// The pty QEMU connected UART0 to.
    pub pty: String,
    /// Lines QEMU and the firmware printed on stderr (semihosting).
    pub log: mpsc::Receiver<String>,
}

impl Qemu {
    /// Boots `elf` with UART0 on a fresh pty (what `cgpi replay --qemu` calls).
    pub fn try_boot_on_pty(elf: &Path) -> Result<Qemu, String> {
        qemu_available()?;
        let mut child = qemu_command(elf)
            .args(["-serial", "pty"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start qemu-system-arm: {e}"))?;
        // QEMU announces the pty on stdout; the firmware logs on stderr.
        let (tx, rx) = mpsc::channel();
        let (Some(stdout), Some(stderr)) = (child.stdout.take(), child.stderr.take()) else {
            return Err("QEMU's output is not piped".into());
        };
        let tx2 = tx.clone();
        std::thread::spawn(move || forward(stdout, tx));
        std::thread::spawn(move || forward(stderr, tx2));
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut seen = Vec::new();
        let pty = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) => {
                    if let Some(i) = line.find("/dev/pts/") {
                        let rest = &line[i..];
                        let end = rest.find(|c: char| c.is_whitespace()).unwrap_or(rest.len());
                        break rest[..end].to_string();
                    }
                    seen.push(line);
                }
                Err(e) => {
                    let _ = child.kill();
                    let status = child.wait().ok();
                    return Err(format!(
                        "QEMU did not report its pty ({e:?}); exit status {status:?}; it printed:\n{}\n(is {} a QEMU-board build? .ci/fw-build.sh fw --release)",
                        seen.join("\n"),
                        elf.display()
                    ));
                }
            }
        };
        Ok(Qemu {
            child,
            pty,
            log: rx,
        })
    }

    /// True while the process runs.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `elf` to completion under `-icount shift=0` (deterministic), with a
/// timeout; returns the exit code and everything printed on stderr.
pub fn try_run_to_exit(elf: &Path, timeout: Duration) -> Result<(i32, String), String> {
    qemu_available()?;
    let mut child = qemu_command(elf)
        .args(["-serial", "null", "-icount", "shift=0"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start qemu-system-arm: {e}"))?;
    let start = Instant::now();
    loop {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!(
                "{} did not finish within {timeout:?}",
                elf.display()
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child
        .wait_with_output()
        .map_err(|e| format!("cannot read QEMU's output: {e}"))?;
    let mut text = String::from_utf8_lossy(&out.stderr).into_owned();
    text.push_str(&String::from_utf8_lossy(&out.stdout));
    Ok((out.status.code().unwrap_or(-1), text))
}
