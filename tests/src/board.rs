//! The firmware under QEMU as a device that can be reset and power-cut:
//! both boards the firmware is built for, each UART on a pty, the QEMU
//! monitor on a Unix socket.
//!
//! Owns: QEMU processes of the fault-and-reset tests (killed when dropped).
//! Must not touch: the protocol; a [`Device`] only moves bytes and pulls
//! the plug.
//!
//! * `mps2-an386`: the QEMU-board firmware (`cgpi-fw`, UART0, semihosting).
//! * `netduinoplus2` (STM32F405): the Nucleo-F446RE binary unchanged; its
//!   USART2 is QEMU's second serial port (`-serial null -serial pty`).

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use cgpi_host::link::{SerialTransport, Transport};

/// A QEMU machine and the firmware image it runs.
#[derive(Clone, Debug)]
pub struct Board {
    pub name: &'static str,
    pub machine: &'static str,
    /// `-cpu`, when the machine needs it.
    pub cpu: Option<&'static str>,
    /// Serial arguments: the protocol UART must be the only `pty`.
    pub serial: &'static [&'static str],
    pub semihosting: bool,
    pub elf: PathBuf,
}

impl Board {
    /// The default firmware on `mps2-an386`.
    pub fn mps2_an386(elf: PathBuf) -> Board {
        Board {
            name: "mps2-an386",
            machine: "mps2-an386",
            cpu: Some("cortex-m4"),
            serial: &["-serial", "pty"],
            semihosting: true,
            elf,
        }
    }

    /// The Nucleo-F446RE binary on `netduinoplus2` (USART2 = second serial).
    pub fn netduinoplus2(elf: PathBuf) -> Board {
        Board {
            name: "netduinoplus2",
            machine: "netduinoplus2",
            cpu: None,
            serial: &["-serial", "null", "-serial", "pty"],
            semihosting: false,
            elf,
        }
    }
}

/// The Nucleo-F446RE firmware image: `CGPI_FW_NUCLEO`, or `cgpi-fw-nucleo`
/// next to the QEMU-board image (where `.ci/test.sh` copies it).
pub fn find_nucleo_firmware() -> Result<PathBuf, String> {
    if let Ok(p) = std::env::var("CGPI_FW_NUCLEO") {
        let p = PathBuf::from(p);
        return if p.exists() {
            Ok(p)
        } else {
            Err(format!(
                "CGPI_FW_NUCLEO names {}, which does not exist",
                p.display()
            ))
        };
    }
    let qemu = cgpi_host::qemu::find_firmware("cgpi-fw")?;
    let p = qemu.with_file_name("cgpi-fw-nucleo");
    if p.exists() {
        Ok(p)
    } else {
        Err(format!(
            "the Nucleo firmware {} is missing; build it with\n  .ci/fw-build.sh fw --release --no-default-features --features board-nucleo-f446re --bin cgpi-fw\nand copy target/.../release/cgpi-fw to that name (bash .ci/test.sh does this)",
            p.display()
        ))
    }
}

struct Process {
    child: Child,
    monitor: PathBuf,
}

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.monitor);
    }
}

/// A booted board: its QEMU process and the host end of its UART.
pub struct Device {
    pub board: Board,
    process: Option<Process>,
    port: Option<SerialTransport>,
    /// The pty of the current process.
    pub pty: String,
    /// Warm resets (`system_reset`) and power cuts (QEMU killed and started
    /// again) so far.
    pub resets: u32,
    pub power_cuts: u32,
    boots: u32,
}

fn forward(from: impl std::io::Read, to: mpsc::Sender<String>) {
    for line in BufReader::new(from).lines().map_while(Result::ok) {
        if to.send(line).is_err() {
            break;
        }
    }
}

impl Device {
    /// Boots `board` and opens its UART.
    pub fn boot(board: Board) -> Result<Device, String> {
        let mut d = Device {
            board,
            process: None,
            port: None,
            pty: String::new(),
            resets: 0,
            power_cuts: 0,
            boots: 0,
        };
        d.start()?;
        Ok(d)
    }

    fn start(&mut self) -> Result<(), String> {
        self.boots += 1;
        let monitor = std::env::temp_dir().join(format!(
            "cgpi-monitor-{}-{}-{}.sock",
            std::process::id(),
            self.board.name,
            self.boots
        ));
        let _ = std::fs::remove_file(&monitor);
        let mut c = Command::new("qemu-system-arm");
        c.args(["-machine", self.board.machine]);
        if let Some(cpu) = self.board.cpu {
            c.args(["-cpu", cpu]);
        }
        c.args(["-display", "none", "-monitor"])
            .arg(format!("unix:{},server,nowait", monitor.display()))
            .args(self.board.serial);
        if self.board.semihosting {
            c.args(["-semihosting-config", "enable=on,target=native"]);
        }
        c.arg("-kernel").arg(&self.board.elf);
        let mut child = c
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start qemu-system-arm: {e} (.ci/setup.sh installs it)"))?;
        let (tx, rx) = mpsc::channel();
        let (Some(stdout), Some(stderr)) = (child.stdout.take(), child.stderr.take()) else {
            return Err("QEMU's output is not piped".into());
        };
        let tx2 = tx.clone();
        std::thread::spawn(move || forward(stdout, tx));
        std::thread::spawn(move || forward(stderr, tx2));
        let process = Process { child, monitor };
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut seen = Vec::new();
        let pty = loop {
            match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(line) => {
                    if let Some(i) = line.find("/dev/pts/") {
                        let rest = &line[i..];
                        let end = rest.find(|c: char| c.is_whitespace()).unwrap_or(rest.len());
                        break rest[..end].to_string();
                    }
                    seen.push(line);
                }
                Err(e) => {
                    return Err(format!(
                        "QEMU ({}) did not report its pty ({e:?}); it printed:\n{}",
                        self.board.machine,
                        seen.join("\n")
                    ))
                }
            }
        };
        // Keep draining QEMU's output so that it never blocks on a full pipe.
        std::thread::spawn(move || for _ in rx {});
        self.port =
            Some(SerialTransport::open(&pty, 115_200).map_err(|e| format!("open {pty}: {e}"))?);
        self.pty = pty;
        self.process = Some(process);
        Ok(())
    }

    /// A warm reset: `system_reset` on the QEMU monitor (RAM is kept, the
    /// CPU restarts at the reset vector).
    pub fn system_reset(&mut self) -> Result<(), String> {
        let Some(p) = &self.process else {
            return Err("no QEMU process".into());
        };
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut sock = loop {
            match UnixStream::connect(&p.monitor) {
                Ok(s) => break s,
                Err(e) if Instant::now() > deadline => {
                    return Err(format!("monitor {}: {e}", p.monitor.display()))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        sock.write_all(b"system_reset\n")
            .map_err(|e| format!("monitor: {e}"))?;
        // The monitor echoes a prompt once it has run the command.
        sock.set_read_timeout(Some(Duration::from_secs(5)))
            .map_err(|e| e.to_string())?;
        let mut r = BufReader::new(sock);
        let mut line = String::new();
        let mut prompts = 0;
        while prompts < 2 {
            line.clear();
            match r.read_line(&mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) => prompts += line.matches("(qemu)").count(),
            }
        }
        self.resets += 1;
        Ok(())
    }

    /// A power cut: QEMU is killed (RAM lost) and started again, on a new pty.
    pub fn power_cut(&mut self) -> Result<(), String> {
        self.port = None;
        self.process = None;
        self.power_cuts += 1;
        self.start()
    }
}

impl Transport for Device {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        match self.port.as_mut() {
            Some(p) => p.send(bytes),
            None => Ok(()),
        }
    }
    fn recv(&mut self, buf: &mut [u8], wait: Duration) -> std::io::Result<usize> {
        match self.port.as_mut() {
            Some(p) => p.recv(buf, wait),
            None => {
                std::thread::sleep(wait);
                Ok(0)
            }
        }
    }
}

/// The path of the QEMU-board firmware image (see `cgpi_host::qemu::find_firmware`).
pub fn qemu_board_firmware() -> Result<PathBuf, String> {
    cgpi_host::qemu::find_firmware("cgpi-fw")
}

impl crate::faults::Resettable for Device {
    fn warm_reset(&mut self) -> Result<(), String> {
        self.system_reset()
    }
    fn power_cut(&mut self) -> Result<(), String> {
        Device::power_cut(self)
    }
}
