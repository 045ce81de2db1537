//! The handshake kept across the daemon's restarts (issue 20, SPEC.md §8.5): the link's
//! runner hands [`super::link::SavedLink`]s to a writer thread of its own (never a file write
//! on the haptic path), which keeps the newest in the service's runtime directory
//! (`$RUNTIME_DIRECTORY/rig-link.json`, preserved by systemd across `restart`); the next run
//! reads it back at start and offers it to its supervisor, which decides from the frames
//! whether the device is the same session.

use super::link::SavedLink;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{SyncSender, TrySendError};

/// The file name inside the runtime directory.
pub const FILE_NAME: &str = "rig-link.json";

/// A kept handshake is written again at least this often while the link is up (device and
/// host clocks drift apart by up to 0.01 %: a fresh pair keeps the resume check tight).
pub const REFRESH_US: u64 = 10_000_000;

/// `$RUNTIME_DIRECTORY/rig-link.json` when systemd gave the service a runtime directory (the
/// first, where several are listed); None elsewhere: nothing is kept.
pub fn runtime_file() -> Option<PathBuf> {
    runtime_file_in(&std::env::var_os("RUNTIME_DIRECTORY")?)
}

/// The file in `dirs`, systemd's colon-separated `RUNTIME_DIRECTORY`.
pub fn runtime_file_in(dirs: &std::ffi::OsStr) -> Option<PathBuf> {
    let first = dirs.to_str()?.split(':').find(|d| !d.is_empty())?;
    Some(Path::new(first).join(FILE_NAME))
}

/// CLOCK_BOOTTIME in µs: monotonic across processes, counting suspend.
pub fn boottime_us() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through the pointer, which lives on this frame
    let r = unsafe { libc::clock_gettime(libc::CLOCK_BOOTTIME, &mut ts) };
    if r != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1000
}

/// Why a kept handshake could not be read (a missing file is no error: nothing was kept).
#[derive(Debug, thiserror::Error)]
#[error("{}: {msg}; ignored (the rig comes back with its Hello)", path.display())]
pub struct KeepError {
    pub path: PathBuf,
    pub msg: String,
}

/// Read what an earlier run kept, and remove it: a handshake is offered once, to the next
/// run only (a run that takes it over keeps it anew).
pub fn take(path: &Path) -> Result<Option<SavedLink>, KeepError> {
    let text = match std::fs::read(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(KeepError {
                path: path.into(),
                msg: e.to_string(),
            });
        }
    };
    let _ = std::fs::remove_file(path);
    serde_json::from_slice(&text)
        .map(Some)
        .map_err(|e| KeepError {
            path: path.into(),
            msg: format!("not a kept handshake ({e})"),
        })
}

/// Write `s` to `path` whole or not at all (a temporary file beside it, renamed).
pub fn write(path: &Path, s: &SavedLink) -> std::io::Result<()> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_vec_pretty(s).map_err(std::io::Error::other)?;
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// The keeper is started from the rig thread and would inherit its real-time priority and its
/// CPU: a file write there, at the rig's priority, delays the haptic path. Normal scheduling,
/// and the CPUs of the process's main thread (the daemon keeps those off the rig's CPU).
fn leave_the_rig_thread() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pthread_self() is this thread; param lives on this frame
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) };
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes it for the main thread (its
    // tid is the pid), sched_setaffinity(0, ..) applies it to this thread
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let size = std::mem::size_of::<libc::cpu_set_t>();
        if libc::sched_getaffinity(libc::getpid(), size, &mut set) == 0 {
            libc::sched_setaffinity(0, size, &set);
        }
    }
}

/// The runner's side: offers are taken without waiting (a full queue drops the offer; the
/// next refresh brings it), written on the keeper's own thread.
pub struct Keeper {
    tx: Option<SyncSender<SavedLink>>,
    thread: Option<std::thread::JoinHandle<()>>,
    last: Option<(SavedLink, u64)>,
}

impl Keeper {
    /// Start the writer thread for `path`.
    pub fn start(path: PathBuf) -> Self {
        let (tx, rx) = std::sync::mpsc::sync_channel::<SavedLink>(1);
        let thread = std::thread::Builder::new()
            .name("endobridge-keep".into())
            .spawn(move || {
                leave_the_rig_thread();
                let mut warned = false;
                for s in rx {
                    if let Err(e) = write(&path, &s)
                        && !std::mem::replace(&mut warned, true)
                    {
                        tracing::warn!(
                            "{}: cannot keep the rig's handshake ({e}): after a restart an old \
                             rig must reconnect",
                            path.display()
                        );
                    }
                }
            })
            .ok();
        Self {
            tx: thread.is_some().then_some(tx),
            thread,
            last: None,
        }
    }

    /// Keep `s` (at host time `now_us`) when it is another handshake than the one kept, or
    /// the kept one is [`REFRESH_US`] old.
    pub fn offer(&mut self, s: SavedLink, now_us: u64) {
        let same = |a: &SavedLink, b: &SavedLink| {
            SavedLink {
                device_us: 0,
                host_boot_us: 0,
                ..a.clone()
            } == SavedLink {
                device_us: 0,
                host_boot_us: 0,
                ..b.clone()
            }
        };
        if self
            .last
            .as_ref()
            .is_some_and(|(l, t)| same(l, &s) && now_us.saturating_sub(*t) < REFRESH_US)
        {
            return;
        }
        if let Some(tx) = &self.tx {
            match tx.try_send(s.clone()) {
                Ok(()) => self.last = Some((s, now_us)),
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {}
            }
        }
    }

    /// Keep `s` whatever was kept before (the run's end), and wait until it is written.
    pub fn finish(mut self, s: Option<SavedLink>) {
        if let (Some(tx), Some(s)) = (self.tx.take(), s) {
            let _ = tx.send(s);
        }
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kept() -> SavedLink {
        SavedLink {
            transport: "/dev/ttyUSB0 @ 921600".into(),
            device_id: 7,
            firmware_version: 0x010000,
            capabilities: 9,
            max_rate_hz: 1000,
            minor: 0,
            sample_rate_hz: 1000,
            stale_after_ms: 50,
            device_us: 5_000_000,
            host_boot_us: 9_000_000,
        }
    }

    #[test]
    fn a_kept_handshake_is_read_back_once_and_a_damaged_one_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(FILE_NAME);
        assert!(take(&p).unwrap().is_none(), "nothing kept: no error");
        let mut k = Keeper::start(p.clone());
        k.offer(kept(), 0);
        k.finish(Some(SavedLink {
            device_us: 6_000_000,
            ..kept()
        }));
        let back = take(&p).unwrap().unwrap();
        assert_eq!(back.device_us, 6_000_000, "the run's last word is kept");
        assert!(take(&p).unwrap().is_none(), "offered to the next run only");
        std::fs::write(&p, "{ not json").unwrap();
        let e = take(&p).unwrap_err().to_string();
        assert!(e.contains(FILE_NAME) && e.contains("ignored"), "{e}");
    }

    #[test]
    fn the_runtime_directory_names_the_file() {
        let p = runtime_file_in("/run/endobridge:/run/other".as_ref());
        assert_eq!(p.unwrap(), Path::new("/run/endobridge/rig-link.json"));
        assert_eq!(runtime_file_in("".as_ref()), None);
        assert!(boottime_us() > 0);
    }
}
