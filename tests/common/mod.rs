//! What the process-level integration tests share: a child process that is killed if the test
//! fails first, and the signal-then-wait a test uses to stop one.

pub mod ws;

use std::io::Read;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// A child process (a daemon, `endobridge rig`), killed if a test fails before it is stopped:
/// a panicking test must not leave a process running on the machine.
#[allow(dead_code)]
pub struct Reaped(pub Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

#[allow(dead_code)]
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

/// The rig simulator's binary (target/debug/endobridge-sim), built as the test build's own
/// dependencies were: the whole workspace with its dev-dependencies (what `cargo test
/// --workspace` resolves, so this test's own target is named), and the window feature where
/// this test has it. So only the simulator's `main` is compiled; a plain `cargo build -p
/// endobridge-sim` resolves other features of a dozen shared crates and builds them all again.
#[allow(dead_code)]
pub fn sim_bin() -> std::path::PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(|d| d.parent()).unwrap().to_path_buf();
    let mut args = vec![
        "build",
        "--workspace",
        "--bin",
        "endobridge-sim",
        "--test",
        env!("CARGO_CRATE_NAME"),
    ];
    if cfg!(feature = "window") {
        args.extend(["--features", "endobridge/window"]);
    }
    let status = Command::new(env!("CARGO"))
        .args(&args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("cargo runs");
    assert!(status.success(), "cargo {}", args.join(" "));
    dir.join("endobridge-sim")
}

/// This test binary's pty tests one at a time (each of them runs a daemon and a rig on
/// pseudo-terminals, and a freed pty number goes to the next pty opened), each in a folder of
/// its own: the turn is held, and the folder kept, while both live.
#[allow(dead_code)]
pub fn pty_test() -> (std::sync::MutexGuard<'static, ()>, tempfile::TempDir) {
    static PTY_TESTS: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let turn = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    (turn, tempfile::tempdir().unwrap())
}

/// The number right after the first `name` in `text` (a command's counters: "(samples 6001"),
/// a test failure naming both where there is none.
#[allow(dead_code)]
pub fn number_after(text: &str, name: &str) -> u64 {
    let at = text
        .find(name)
        .unwrap_or_else(|| panic!("no '{name}' in:\n{text}"));
    text[at + name.len()..]
        .trim_start()
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|d| d.parse().ok())
        .unwrap_or_else(|| panic!("no number after '{name}' in:\n{text}"))
}

/// The number right before the first `name` in `text` ("6001 samples ("), a test failure
/// naming both where there is none.
#[allow(dead_code)]
pub fn number_before(text: &str, name: &str) -> u64 {
    let i = text
        .find(name)
        .unwrap_or_else(|| panic!("no {name:?} in:\n{text}"));
    text[..i]
        .trim_end()
        .rsplit(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no number before {name:?} in:\n{text}"))
}
