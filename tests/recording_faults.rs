//! A recording whose writes fail (a full disk): the recorder logs one line with the file and
//! the error and stops, the rig path goes on, the failure shows in the handle's status, and
//! `finish` returns a report instead of an error; the daemon answers every sample and exits
//! 0 on SIGTERM. The full disk is a writer that fails after N bytes, `/dev/full`, and a
//! file-size limit (RLIMIT_FSIZE) on the daemon's process: no root, nothing mounted.

mod common;
use common::Reaped;
use endobridge::session::{self, Event, Recorder, SessionInfo};
use endobridge_protocol::*;
use std::io::{Read, Seek, SeekFrom, Write};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Everything this test binary logs, to count the recorder's lines.
fn log() -> &'static Arc<Mutex<Vec<u8>>> {
    static LOG: OnceLock<Arc<Mutex<Vec<u8>>>> = OnceLock::new();
    LOG.get_or_init(|| {
        let buf = Arc::new(Mutex::new(Vec::new()));
        let b2 = buf.clone();
        let make = move || Sink(b2.clone());
        tracing::subscriber::set_global_default(
            tracing_subscriber::fmt()
                .with_writer(make)
                .with_ansi(false)
                .finish(),
        )
        .unwrap();
        buf
    })
}

struct Sink(Arc<Mutex<Vec<u8>>>);
impl Write for Sink {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn log_lines(containing: &str) -> Vec<String> {
    String::from_utf8_lossy(&log().lock().unwrap())
        .lines()
        .filter(|l| l.contains(containing))
        .map(str::to_string)
        .collect()
}

/// A disk with room for `room` bytes: then every write fails with ENOSPC.
#[derive(Clone)]
struct SmallDisk {
    data: Arc<Mutex<Vec<u8>>>,
    pos: u64,
    room: usize,
}

impl Write for SmallDisk {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let mut d = self.data.lock().unwrap();
        let at = self.pos as usize;
        if at + b.len() > self.room {
            return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
        }
        if d.len() < at + b.len() {
            d.resize(at + b.len(), 0);
        }
        d[at..at + b.len()].copy_from_slice(b);
        self.pos += b.len() as u64;
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for SmallDisk {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let len = self.data.lock().unwrap().len() as i64;
        self.pos = match to {
            SeekFrom::Start(p) => p as i64,
            SeekFrom::End(d) => len + d,
            SeekFrom::Current(d) => self.pos as i64 + d,
        }
        .max(0) as u64;
        Ok(self.pos)
    }
}

fn wire(seq: u16, m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(seq, seq as u64 * 1000, m, &mut out).unwrap();
    out[..n].to_vec()
}

fn sample(i: u16) -> Event {
    Event::Rx {
        host_us: i as u64 * 1000,
        bytes: wire(
            i,
            &Message::RigSample(RigSample {
                insertion_counts: i as i32,
                roll_counts: (i as i32 * 7919) % 65536,
                ..Default::default()
            }),
        )
        .into(),
    }
}

fn wait_for(what: &str, f: impl Fn() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < Duration::from_secs(20), "no {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_full_disk_stops_the_recording_with_one_line_and_a_report() {
    log();
    let disk = SmallDisk {
        data: Arc::new(Mutex::new(Vec::new())),
        pos: 0,
        room: 30_000,
    };
    let rec = Recorder::start_with_writer(
        disk.clone(),
        "small-disk.mcap",
        &SessionInfo::default(),
        100_000,
    );
    let mut i = 0u16;
    // a rig at full rate until the disk is full (64 KiB chunks: a few of them fit)
    while rec.handle.failed().is_none() {
        for _ in 0..200 {
            rec.handle.record(sample(i));
            i = i.wrapping_add(1);
        }
        std::thread::sleep(Duration::from_millis(2));
        assert!(i < 60_000, "the disk never filled: {}", rec.handle.status());
    }
    let failure = rec.handle.failed().unwrap();
    assert!(failure.contains("small-disk.mcap"), "{failure}");
    assert!(failure.contains("No space left on device"), "{failure}");
    // from now on an event is counted, not queued: the rig task never waits for a dead disk
    let before = rec.handle.status();
    for _ in 0..1000 {
        rec.handle.record(sample(i));
        i = i.wrapping_add(1);
    }
    let after = rec.handle.status();
    assert_eq!(after.unrecorded - before.unrecorded, 1000);
    assert_eq!(after.written, before.written, "{after}");
    assert!(after.to_string().contains("stopped"), "{after}");
    assert!(
        after.metrics_line().starts_with(
            "metrics: recording small-disk.mcap stopped: No space left on device (os error 28); "
        ),
        "{}",
        after.metrics_line()
    );
    // finish is a report, not an error
    let report = rec.finish();
    assert!(report.failed(), "{report}");
    assert!(report.written > 0 && report.unrecorded >= 1000, "{report}");
    assert_eq!(report.warn_on_failure(), report.written);
    let stopped = log_lines("recording to small-disk.mcap stopped");
    assert_eq!(stopped.len(), 1, "one line, not one per event: {stopped:?}");
    assert!(
        stopped[0].contains("No space left on device"),
        "{stopped:?}"
    );
    assert!(stopped[0].contains("ERROR"), "{stopped:?}");
    assert_eq!(
        log_lines("recording small-disk.mcap stopped").len(),
        1,
        "finish's warning"
    );

    // what reached the disk reads back as a recording cut short, every message true
    let bytes = disk.data.lock().unwrap().clone();
    assert!(bytes.len() <= 30_000);
    let r = session::read::parse("small-disk.mcap", &bytes).unwrap();
    assert!(r.health.cut_short.is_some(), "{:?}", r.health);
    assert!(r.health.damage.is_empty(), "{:?}", r.health.damage);
    assert!(!r.rx.is_empty() && (r.rx.len() as u64) <= report.written);
    for (k, (t, b)) in r.rx.iter().enumerate() {
        assert_eq!(*t, k as u64 * 1000);
        let Event::Rx { bytes, .. } = sample(k as u16) else {
            unreachable!()
        };
        assert_eq!(b, &bytes);
    }
}

#[test]
fn dev_full_at_the_start_is_a_failed_recording_not_an_error() {
    log();
    let rec = Recorder::start(
        std::path::Path::new("/dev/full"),
        &SessionInfo::default(),
        16,
    )
    .expect("the file opens; only its writes fail");
    wait_for("failure", || rec.handle.failed().is_some());
    rec.handle.record(sample(1));
    let r = rec.finish();
    assert!(r.failed());
    assert_eq!((r.written, r.unrecorded), (0, 1));
    assert_eq!(
        r.failure.as_deref(),
        Some("No space left on device (os error 28)")
    );
    assert_eq!(log_lines("recording to /dev/full stopped").len(), 1);
    // a file that cannot be created is still an error, with the path
    let e = Recorder::start(
        std::path::Path::new("/nonexistent/dir/s.mcap"),
        &SessionInfo::default(),
        16,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.starts_with("/nonexistent/dir/s.mcap: cannot create"),
        "{e}"
    );
}

#[test]
fn the_daemon_on_a_full_disk_answers_every_sample_and_exits_0_on_sigterm() {
    use std::os::unix::process::CommandExt;
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("endobridge.toml");
    std::fs::write(
        &config,
        format!(
            "[scene]\nsource = \"phantom\"\ncache = \"{0}/scene.ebscene\"\ntriangles = 10000\n\n\
             [rig]\ndevice = \"/dev/null-rig\"\nstale_after_ms = 2000\nreconnect_initial_ms = 20\n\n\
             [service]\nrecord_dir = \"{0}/sessions\"\nrender = false\n",
            dir.path().display()
        ),
    )
    .unwrap();
    // bake the cache first, with room on the disk
    let bake = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .args(["bake", "phantom", "--triangles", "10000", "--out"])
        .arg(dir.path().join("scene.ebscene"))
        .output()
        .unwrap();
    assert!(
        bake.status.success(),
        "{}",
        String::from_utf8_lossy(&bake.stderr)
    );
    let (master, pty) = endobridge_sim::pty::open_pair().unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_endobridge"));
    cmd.args(["run", "--config"])
        .arg(&config)
        .args(["--device", &pty])
        .env_remove("NOTIFY_SOCKET")
        .env_remove("JOURNAL_STREAM")
        .env_remove("RUST_BACKTRACE")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // SAFETY: between fork and exec only async-signal-safe calls: setrlimit and signal.
    // Every file the daemon writes may grow to 12 kB (pipes are not files): the recording's
    // start fits, its first chunks do not. SIGXFSZ is ignored so that the write fails with
    // EFBIG instead of killing the process.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: 12_000,
                rlim_max: 12_000,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    let mut child = Reaped(cmd.spawn().unwrap());
    let err_text = Arc::new(Mutex::new(String::new()));
    let e2 = err_text.clone();
    let mut stderr = child.0.stderr.take().unwrap();
    let err_thread = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = stderr.read(&mut buf) {
            if n == 0 {
                break;
            }
            e2.lock()
                .unwrap()
                .push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    });
    wait_for("the rig link opened", || {
        err_text.lock().unwrap().contains(&pty)
    });
    // read the answers while the samples go in
    endobridge_sim::pty::set_nonblocking(&master);
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (mut rd, s2) = (master.try_clone().unwrap(), stop.clone());
    let answers = std::thread::spawn(move || {
        let mut dec = Decoder::new();
        let mut n = 0usize;
        let mut buf = [0u8; 4096];
        while !s2.load(std::sync::atomic::Ordering::Relaxed) {
            match rd.read(&mut buf) {
                Ok(k) if k > 0 => dec.push_slice(&buf[..k], |r| {
                    if let Ok(Frame {
                        message: Message::Contact(_),
                        ..
                    }) = r
                    {
                        n += 1;
                    }
                }),
                _ => std::thread::sleep(Duration::from_micros(200)),
            }
        }
        n
    });
    let mut w = master.try_clone().unwrap();
    let mut send = |bytes: &[u8]| {
        let mut b = bytes;
        while !b.is_empty() {
            match w.write(b) {
                Ok(k) => b = &b[k..],
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_micros(200))
                }
                Err(e) => panic!("writing to the pty: {e}"),
            }
        }
    };
    send(&wire(
        0,
        &Message::Hello(Hello {
            device_id: 1,
            firmware_version: 0x010000,
            capabilities: 0,
            max_rate_hz: 1000,
            hello_nonce: 0,
        }),
    ));
    let samples = 3000u16;
    let t0 = Instant::now();
    for i in 1..=samples {
        let Event::Rx { bytes, .. } = sample(i) else {
            unreachable!()
        };
        send(&bytes);
        if let Some(wait) = Duration::from_micros(i as u64 * 500).checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    std::thread::sleep(Duration::from_millis(1500));
    let status = child.signal_and_wait("TERM", Duration::from_secs(20));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let answered = answers.join().unwrap();
    err_thread.join().unwrap();
    let err = err_text.lock().unwrap().clone();
    let out = child.stdout();
    assert!(status.success(), "exit {status:?}\n{out}\n{err}");
    let stopped: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("stopped: File too large"))
        .collect();
    assert_eq!(
        stopped.len(),
        2,
        "the failure's line and finish's report:\n{err}"
    );
    assert!(stopped[0].contains("sessions/session-"), "{err}");
    assert!(
        answered > samples as usize,
        "every sample answered (and the goodbye): {answered}\n{err}"
    );
}
