//! `cgpi bridge` as a child process: its stdin, its stdout lines (read by a
//! thread, so an answer can be waited for with a timeout) and its stderr
//! (collected by a thread, so a chatty bridge never blocks on it).
//!
//! Owns: the process (killed when dropped). Must not touch: what is sent;
//! the tests decide that.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

/// A running `cgpi bridge` (or any `cgpi` command that reads lines).
pub struct BridgeProcess {
    pub child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<String>,
    stderr: Arc<Mutex<String>>,
}

impl BridgeProcess {
    /// Starts the workspace's `cgpi` with `args`.
    pub fn spawn(args: &[&str]) -> BridgeProcess {
        let mut child = Command::new(crate::cgpi_bin())
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run cgpi");
        let stdout = child.stdout.take().expect("piped stdout");
        let stderr = child.stderr.take().expect("piped stderr");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let text = Arc::new(Mutex::new(String::new()));
        let sink = text.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let mut s = sink.lock().unwrap_or_else(|e| e.into_inner());
                s.push_str(&line);
                s.push('\n');
            }
        });
        BridgeProcess {
            stdin: child.stdin.take(),
            child,
            lines,
            stderr: text,
        }
    }

    /// What the process wrote on stderr so far.
    pub fn stderr(&self) -> String {
        self.stderr
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Writes one request line.
    pub fn send(&mut self, line: &str) {
        let stdin = self.stdin.as_mut().expect("stdin is open");
        writeln!(stdin, "{line}")
            .and_then(|()| stdin.flush())
            .expect("write to the bridge");
    }

    /// The next answer line within `within`; kills the process and panics
    /// with its stderr otherwise (a hang, never a slow answer, gets here).
    pub fn recv(&mut self, within: Duration, what: &str) -> String {
        match self.lines.recv_timeout(within) {
            Ok(l) => l,
            Err(e) => {
                let _ = self.child.kill();
                let _ = self.child.wait();
                std::thread::sleep(Duration::from_millis(50));
                panic!(
                    "no answer to {what} within {within:?} ({e:?}); stderr:\n{}",
                    self.stderr()
                );
            }
        }
    }

    /// Sends `line` and waits up to `within` for its answer.
    pub fn call_within(&mut self, line: &str, within: Duration) -> String {
        self.send(line);
        self.recv(within, line)
    }

    /// Whether another line arrives within `within`.
    pub fn more_output_within(&self, within: Duration) -> bool {
        self.lines.recv_timeout(within).is_ok()
    }

    /// Kills the process (SIGKILL, no chance to clean up).
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Closes stdin and waits for the exit; the exit status and stderr.
    pub fn finish(mut self) -> (std::process::ExitStatus, String) {
        drop(self.stdin.take());
        let status = self.child.wait().expect("wait for cgpi");
        // The stderr thread ends at the pipe's end; give it a moment.
        std::thread::sleep(Duration::from_millis(50));
        (status, self.stderr())
    }

    /// [`BridgeProcess::finish`], asserting that nothing was written on
    /// stdout after the last answer read.
    pub fn finish_without_more_output(mut self) -> (std::process::ExitStatus, String) {
        drop(self.stdin.take());
        let status = self.child.wait().expect("wait for cgpi");
        assert!(
            !self.more_output_within(Duration::from_secs(5)),
            "output after the last answer"
        );
        (status, self.stderr())
    }
}

impl Drop for BridgeProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
