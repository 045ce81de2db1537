//! What the process-level integration tests share: a child process that is killed if the test
//! fails first, and the signal-then-wait a test uses to stop one.

use std::io::Read;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// A child process (a daemon, `endobridge rig`), killed if a test fails before it is stopped:
/// a panicking test must not leave a process running on the machine.
pub struct Reaped(pub Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

impl Reaped {
    /// Send `signal` (`"TERM"`, `"INT"`) and wait at most `limit` for the exit (a test failure
    /// naming `signal` otherwise).
    pub fn signal_and_wait(&mut self, signal: &str, limit: Duration) -> ExitStatus {
        let ok = Command::new("kill")
            .args([&format!("-{signal}"), &self.0.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success(), "kill -{signal} failed");
        let t = Instant::now();
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return s;
            }
            assert!(
                t.elapsed() < limit,
                "no exit on SIG{signal} within {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Everything the child wrote to its piped stdout (after it exited).
    pub fn stdout(&mut self) -> String {
        let mut out = String::new();
        if let Some(mut s) = self.0.stdout.take() {
            s.read_to_string(&mut out).unwrap();
        }
        out
    }
}
