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

/// A fake systemd NOTIFY_SOCKET: every datagram the daemon sends (READY=1, STATUS=, ...) with
/// its time of arrival.
#[allow(dead_code)]
pub struct Notes {
    path: std::path::PathBuf,
    notes: std::sync::Arc<std::sync::Mutex<Vec<(Instant, String)>>>,
}

#[allow(dead_code)]
impl Notes {
    pub fn listen(path: &std::path::Path) -> Notes {
        let sock = std::os::unix::net::UnixDatagram::bind(path).unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let notes = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let n2 = notes.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            loop {
                match sock.recv(&mut buf) {
                    Ok(n) => n2.lock().unwrap().push((
                        Instant::now(),
                        String::from_utf8_lossy(&buf[..n]).into_owned(),
                    )),
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        if std::sync::Arc::strong_count(&n2) == 1 {
                            return;
                        }
                    }
                    Err(_) => return,
                }
            }
        });
        Notes {
            path: path.to_path_buf(),
            notes,
        }
    }

    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    pub fn all(&self) -> Vec<(Instant, String)> {
        self.notes.lock().unwrap().clone()
    }

    /// When the first note that `f` accepts arrived, waiting at most `limit` for it.
    pub fn wait_for(&self, f: impl Fn(&str) -> bool, limit: Duration) -> Option<Instant> {
        let t = Instant::now();
        loop {
            if let Some((at, _)) = self.notes.lock().unwrap().iter().find(|(_, n)| f(n)) {
                return Some(*at);
            }
            if t.elapsed() > limit {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// `endobridge check-config` on `text` written to `dir/c.toml`: its exit code, and its
/// stdout and stderr together.
#[allow(dead_code)]
pub fn check_config(dir: &std::path::Path, text: &str) -> (Option<i32>, String) {
    let p = dir.join("c.toml");
    std::fs::write(&p, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .arg("check-config")
        .arg(&p)
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr),
    )
}
