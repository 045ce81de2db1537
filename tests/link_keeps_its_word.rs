//! Issue 20 from outside, written from protocol/SPEC.md and the README: a rig on a real
//! pseudo-terminal whose frames this file builds itself (its own CRC-32C; 1.0 headers where a
//! 1.0 device is played), against the daemon's and `endobridge rig`'s binaries.
//!
//! - a 1.0 rig (deaf to HelloRequest) keeps streaming while the daemon restarts: the same
//!   device session gets force back within 1 s of the new daemon's first answer, a device
//!   that restarted meanwhile never does (until its Hello), HelloRequests are 100 ms apart,
//!   and the backlog the rig wrote while nobody listened is thrown away, not answered (§8.5);
//! - unknown ids and bad payloads in a lossless stream are no sequence gaps (§2, §3.1), and
//!   the stale Contact after a Heartbeat answers the last sample (§4.4);
//! - the link is answered while the renderer is still starting (READY=1 comes after it).

mod common;
use common::{Notes, Reaped};
use endobridge_protocol::{Decoder, Frame, Message, contact_flags};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

// ---- frames, from SPEC.md §2-§4 ----

fn crc32c(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0x82F6_3B78
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// `COBS(header | payload | crc32c) 0x00` with the header's minor as given.
fn wire(id: u8, minor: u8, seq: u16, time_us: u64, payload: &[u8]) -> Vec<u8> {
    let mut body = vec![1u8, minor, id, 0];
    body.extend(seq.to_le_bytes());
    body.extend((payload.len() as u16).to_le_bytes());
    body.extend(time_us.to_le_bytes());
    body.extend(payload);
    body.extend(crc32c(&body).to_le_bytes());
    let mut out = vec![0u8; body.len() + body.len() / 254 + 2];
    let n = cobs::encode(&body, &mut out);
    out.truncate(n);
    out.push(0);
    out
}

const HELLO: u8 = 0x01;
const SAMPLE: u8 = 0x10;
const HEARTBEAT: u8 = 0x30;
const ERROR: u8 = 0x7F;

fn hello_payload() -> Vec<u8> {
    let mut p = Vec::new();
    p.extend(0xC0FFEEu32.to_le_bytes()); // device_id
    p.extend(0x010000u32.to_le_bytes()); // firmware 1.0.0
    p.extend(0b1001u32.to_le_bytes()); // serial, force feedback
    p.extend(500u16.to_le_bytes()); // max_rate_hz
    p.extend(0u16.to_le_bytes());
    p
}

/// The wall-push scenario's deepest pose (insertion 13500, left/right 1745 counts): in
/// contact with the phantom's oesophagus.
fn sample_payload(insertion: i32, lr: i32) -> Vec<u8> {
    let mut p = Vec::new();
    for v in [insertion, 0, 0, lr] {
        p.extend(v.to_le_bytes());
    }
    p.extend([0u8; 4]);
    p
}

// ---- the rig: a pty master, a reader of everything the host sends ----

struct Rig {
    master: std::fs::File,
    path: String,
    /// Every frame the host sent, with its time of arrival.
    got: Arc<Mutex<Vec<(Instant, Frame)>>>,
    stop: Arc<AtomicBool>,
}

impl Rig {
    fn new() -> Rig {
        let (master, path) = endobridge_sim::pty::open_pair().unwrap();
        endobridge_sim::pty::set_nonblocking(&master);
        let got = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (mut r, g, s) = (master.try_clone().unwrap(), got.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut dec = Decoder::new();
            let mut buf = [0u8; 4096];
            while !s.load(Relaxed) {
                match r.read(&mut buf) {
                    Ok(n) if n > 0 => {
                        let t = Instant::now();
                        dec.push_slice(&buf[..n], |f| {
                            if let Ok(f) = f {
                                g.lock().unwrap().push((t, f));
                            }
                        })
                    }
                    // EAGAIN, or EIO while no host holds the slave
                    _ => std::thread::sleep(Duration::from_micros(300)),
                }
            }
        });
        Rig {
            master,
            path,
            got,
            stop,
        }
    }

    /// Write without waiting: a full pty (nobody reading) drops the frame, as a UART would.
    fn send(&self, bytes: &[u8]) -> bool {
        (&self.master).write(bytes).is_ok_and(|n| n == bytes.len())
    }

    fn host_present(&self) -> bool {
        endobridge_sim::pty::host_present(&self.master)
    }

    fn wait_host(&self, limit: Duration) -> Instant {
        assert!(
            endobridge_sim::pty::wait_for_host(&self.master, Some(limit)),
            "no host opened {} within {limit:?}",
            self.path
        );
        Instant::now()
    }

    fn frames_after(&self, t: Instant) -> Vec<(Instant, Frame)> {
        self.got
            .lock()
            .unwrap()
            .iter()
            .filter(|(at, _)| *at >= t)
            .cloned()
            .collect()
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
    }
}

fn contact(f: &Frame) -> Option<endobridge_protocol::Contact> {
    match f.message {
        Message::Contact(c) => Some(c),
        _ => None,
    }
}

/// A 1.0 device that streams at 500 Hz on its own thread whether anyone listens or not, and
/// never answers a HelloRequest. While `hello_wanted` it sends a Hello every second (SPEC.md
/// §4.1: until a HelloAck; the test, which reads, clears it). `restart` plays a power cycle
/// whose Hello was lost: its clock and sequence start again from zero.
struct Streamer {
    hello_wanted: Arc<AtomicBool>,
    restart: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    /// When each sequence number was last written.
    sent: Arc<Mutex<Vec<Option<Instant>>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Streamer {
    fn start(rig: &Rig, minor: u8) -> Streamer {
        let master = rig.master.try_clone().unwrap();
        let (hello_wanted, restart, stop) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        let sent = Arc::new(Mutex::new(vec![None; 65536]));
        let (h, r, s, st) = (
            hello_wanted.clone(),
            restart.clone(),
            stop.clone(),
            sent.clone(),
        );
        let thread = std::thread::spawn(move || {
            let mut origin = Instant::now();
            let mut seq = 0u16;
            let mut next = Instant::now();
            let mut last_hello: Option<Instant> = None;
            let write = |b: &[u8]| (&master).write(b).is_ok_and(|n| n == b.len());
            while !s.load(Relaxed) {
                if r.swap(false, Relaxed) {
                    origin = Instant::now();
                    seq = 0;
                }
                // device time: its own clock from its power-up
                let t_us = origin.elapsed().as_micros() as u64 + 1;
                if !h.load(Relaxed) {
                    last_hello = None;
                } else if last_hello.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                    seq = seq.wrapping_add(1);
                    if write(&wire(HELLO, minor, seq, t_us, &hello_payload())) {
                        last_hello = Some(Instant::now());
                    }
                }
                seq = seq.wrapping_add(1);
                if write(&wire(
                    SAMPLE,
                    minor,
                    seq,
                    t_us,
                    &sample_payload(13500, 1745),
                )) {
                    st.lock().unwrap()[seq as usize] = Some(Instant::now());
                }
                next += Duration::from_millis(2);
                match next.checked_duration_since(Instant::now()) {
                    Some(d) => std::thread::sleep(d),
                    None => next = Instant::now(),
                }
            }
        });
        Streamer {
            hello_wanted,
            restart,
            stop,
            sent,
            thread: Some(thread),
        }
    }
}

impl Streamer {
    /// Hellos every second until the HelloAck arrives (at most `limit`).
    fn handshake(&self, rig: &Rig, since: Instant, limit: Duration) -> bool {
        self.hello_wanted.store(true, Relaxed);
        let t = Instant::now();
        let acked = loop {
            if rig
                .frames_after(since)
                .iter()
                .any(|(_, f)| matches!(f.message, Message::HelloAck(_)))
            {
                break true;
            }
            if t.elapsed() > limit {
                break false;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        self.hello_wanted.store(false, Relaxed);
        acked
    }
}

impl Drop for Streamer {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

// ---- the daemon ----

fn config(dir: &Path, render: bool) -> PathBuf {
    let p = dir.join("endobridge.toml");
    std::fs::write(
        &p,
        format!(
            "[scene]\nsource = \"phantom\"\ncache = \"{0}/scene.ebscene\"\ntriangles = 20000\n\n\
             [rig]\ndevice = \"/dev/null-rig\"\nstale_after_ms = 50\nreconnect_initial_ms = 20\n\n\
             [service]\nrender = {render}\nrender_width = 160\nrender_height = 128\n",
            dir.display()
        ),
    )
    .unwrap();
    p
}

/// The runtime directory systemd would give the daemon, `run` in a test's folder.
fn run_dir_in(dir: &tempfile::TempDir) -> PathBuf {
    let run_dir = dir.path().join("run");
    std::fs::create_dir(&run_dir).unwrap();
    run_dir
}

struct Daemon {
    child: Reaped,
    notes: Notes,
    stderr: PathBuf,
}

impl Daemon {
    /// `endobridge run` on the rig's pty, with a runtime directory as systemd gives one.
    fn start(dir: &Path, cfg: &Path, rig: &Rig, run_dir: &Path, name: &str) -> Daemon {
        let notes = Notes::listen(&dir.join(format!("{name}.sock")));
        let stderr = dir.join(format!("{name}.log"));
        let child = Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .args(["run", "--config"])
            .arg(cfg)
            .args(["--device", &rig.path])
            .env("NOTIFY_SOCKET", notes.path())
            .env("RUNTIME_DIRECTORY", run_dir)
            .env_remove("WATCHDOG_USEC")
            .env_remove("JOURNAL_STREAM")
            .env_remove("RUST_BACKTRACE")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .unwrap();
        Daemon {
            child: Reaped(child),
            notes,
            stderr,
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// SIGTERM; its stdout (the metrics) and its log.
    fn stop(mut self) -> (String, String) {
        let status = self.child.signal_and_wait("TERM", Duration::from_secs(30));
        assert!(status.success(), "{status:?}\n{}", self.log());
        (self.child.stdout(), self.log())
    }
}

/// The number before `key` in the daemon's metrics lines.
fn metric(out: &str, key: &str) -> u64 {
    for line in out.lines().filter(|l| l.starts_with("metrics:")) {
        if let Some(i) = line.find(key) {
            let before = line[..i].trim_end();
            let n = before.rsplit([' ', '(', ',', ';']).next().unwrap_or("");
            if let Ok(v) = n.parse() {
                return v;
            }
        }
    }
    panic!("no `{key}` in the metrics:\n{out}");
}

/// The first Contact at or after `t`, and the first one after it that commands a force.
fn first_answer_and_first_force(frames: &[(Instant, Frame)]) -> (Option<Instant>, Option<Instant>) {
    let contacts: Vec<(Instant, endobridge_protocol::Contact)> = frames
        .iter()
        .filter_map(|(t, f)| contact(f).map(|c| (*t, c)))
        .collect();
    let first = contacts.first().map(|(t, _)| *t);
    let force = contacts
        .iter()
        .find(|(_, c)| c.force_mn > 0 && c.flags & contact_flags::FORCE_INHIBITED == 0)
        .map(|(t, _)| *t);
    (first, force)
}

/// SPEC.md §8.5 (issue 20): a 1.0 rig through two daemon restarts. The first: the same device
/// session, so the force is back within 1 s of the new daemon's first answer, and nothing of
/// the backlog written while it was down is answered. The second: the device restarted
/// meanwhile (its clock and sequence from zero, its Hello lost), so never resumed: zero force,
/// HelloRequests at most every 100 ms, until its Hello.
#[test]
fn a_10_rig_gets_its_force_back_after_a_daemon_restart_and_a_restarted_rig_never_does() {
    let (_one, dir) = common::pty_test();
    let run_dir = run_dir_in(&dir);
    let cfg = config(dir.path(), false);
    let rig = Rig::new();
    let streamer = Streamer::start(&rig, 0);

    // the first daemon: a handshake (the 1.0 Hello), then force in contact
    let d1 = Daemon::start(dir.path(), &cfg, &rig, &run_dir, "d1");
    let open1 = rig.wait_host(Duration::from_secs(120));
    assert!(
        streamer.handshake(&rig, open1, Duration::from_secs(10)),
        "no HelloAck:\n{}",
        d1.log()
    );
    let t = Instant::now();
    while first_answer_and_first_force(&rig.frames_after(open1))
        .1
        .is_none()
    {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "no force from the first daemon:\n{}",
            d1.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let (_, log1) = d1.stop();
    let kept = run_dir.join("rig-link.json");
    assert!(
        kept.exists(),
        "the handshake is kept in the runtime directory:\n{log1}"
    );
    // the rig streams on into a pty nobody reads (a daemon update takes a while)
    let down = Instant::now();
    std::thread::sleep(Duration::from_millis(600));
    assert!(!rig.host_present());

    // the second daemon: the same device session
    let d2 = Daemon::start(dir.path(), &cfg, &rig, &run_dir, "d2");
    let open2 = rig.wait_host(Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(1500));
    // everything after the first daemon had gone (open2 is seen by polling, a few ms late:
    // the first answers may come before it)
    let frames2 = rig.frames_after(down);
    let (first, force) = first_answer_and_first_force(&frames2);
    let first =
        first.unwrap_or_else(|| panic!("no answer from the restarted daemon:\n{}", d2.log()));
    let force =
        force.unwrap_or_else(|| panic!("no force from the restarted daemon:\n{}", d2.log()));
    let back_ms = force.duration_since(first).as_secs_f64() * 1e3;
    println!("a 1.0 rig after a daemon restart: force back {back_ms:.1} ms after the first answer");
    assert!(back_ms < 1000.0, "force back after {back_ms:.0} ms");
    // nothing written while no daemon listened is answered (the pty held ~16 KB of it)
    let sent = streamer.sent.lock().unwrap().clone();
    let mut old = 0;
    for c in frames2.iter().filter_map(|(_, f)| contact(f)) {
        if sent[c.answers_seq as usize].is_some_and(|s| s + Duration::from_millis(50) < open2) {
            old += 1;
        }
    }
    assert_eq!(
        old, 0,
        "Contacts answering samples sent before the open (the backlog)"
    );
    // the envelope of the resumed force (safety first): zero before the resume, then from zero
    // up the 500 ms ramp to the 3 N clamp, never above it (device time = the samples' send
    // times, 2 ms of slack for the sampling)
    let answered: Vec<(Instant, u32, bool)> = frames2
        .iter()
        .filter_map(|(_, f)| contact(f))
        .filter_map(|c| {
            let allowed = c.flags & contact_flags::FORCE_INHIBITED == 0;
            sent[c.answers_seq as usize].map(|t| (t, c.force_mn, allowed))
        })
        .collect();
    assert!(
        answered
            .iter()
            .take_while(|(_, _, a)| !a)
            .all(|(_, f, _)| *f == 0),
        "no force before the resume"
    );
    // the ramp starts at the first sample answered with force allowed (its force is 0)
    let from = answered
        .iter()
        .find(|(_, _, a)| *a)
        .map(|(t, _, _)| *t)
        .unwrap();
    let answered: Vec<(Instant, u32)> = answered
        .into_iter()
        .filter(|(t, _, _)| *t >= from)
        .map(|(t, f, _)| (t, f))
        .collect();
    let mut full = false;
    for &(t, f) in &answered {
        let ramp = (t.saturating_duration_since(from).as_secs_f64() * 1e3 + 2.0) / 500.0;
        let cap = 3000.0 * ramp.min(1.0);
        assert!(
            f as f64 <= cap + 1.0,
            "{f} mN at {:?} into the ramp (cap {cap:.0})",
            t.saturating_duration_since(from)
        );
        full |= f == 3000;
    }
    assert!(
        full,
        "the ramp reaches the 3 N clamp within the 1.5 s watched"
    );
    let (out2, log2) = d2.stop();
    assert!(log2.contains("resumed without a Hello"), "{log2}");
    assert_eq!(metric(&out2, "links resumed"), 1, "{out2}");
    assert!(metric(&out2, "stale input bytes") > 1000, "{out2}");
    assert!(down.elapsed() > Duration::from_millis(600));

    // the device restarts meanwhile (and its Hello is lost): never resumed
    let down2 = Instant::now();
    streamer.restart.store(true, Relaxed);
    std::thread::sleep(Duration::from_millis(300));
    let d3 = Daemon::start(dir.path(), &cfg, &rig, &run_dir, "d3");
    rig.wait_host(Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(1500));
    let frames3 = rig.frames_after(down2);
    let forces: Vec<_> = frames3
        .iter()
        .filter_map(|(_, f)| contact(f))
        .filter(|c| c.force_mn > 0 || c.flags & contact_flags::FORCE_INHIBITED == 0)
        .collect();
    assert!(
        forces.is_empty(),
        "a restarted rig was resumed: {:?}\n{}",
        forces.first(),
        d3.log()
    );
    assert!(
        frames3.iter().any(|(_, f)| contact(f).is_some()),
        "answered, with zero force"
    );
    let requests: Vec<Instant> = frames3
        .iter()
        .filter(|(_, f)| matches!(f.message, Message::HelloRequest))
        .map(|(t, _)| *t)
        .collect();
    let gaps_ms: Vec<f64> = requests
        .windows(2)
        .map(|w| w[1].duration_since(w[0]).as_secs_f64() * 1e3)
        .collect();
    println!(
        "HelloRequests to the restarted 1.0 rig: {} in 1.5 s, gaps {gaps_ms:.0?} ms",
        requests.len()
    );
    assert!(requests.len() >= 5, "{gaps_ms:?}");
    // SPEC.md §4.8: at most once per 100 ms (as the device sees them: 10 ms of scheduling)
    assert!(gaps_ms.iter().all(|g| *g >= 90.0), "{gaps_ms:?}");
    // its Hello brings it back
    let hello_at = Instant::now();
    assert!(
        streamer.handshake(&rig, hello_at, Duration::from_secs(10)),
        "no HelloAck:\n{}",
        d3.log()
    );
    std::thread::sleep(Duration::from_millis(300));
    let (_, force) = first_answer_and_first_force(&rig.frames_after(hello_at));
    assert!(force.is_some(), "force after the Hello:\n{}", d3.log());
    let (out3, log3) = d3.stop();
    assert!(log3.contains("went back"), "{log3}");
    assert_eq!(metric(&out3, "links resumed"), 0, "{out3}");
    assert_eq!(metric(&out3, "kept handshakes refused"), 1, "{out3}");
    drop(streamer);
}

/// SPEC.md §2, §3.1, §4.4 against `endobridge rig`: frames of an unknown id (a newer device)
/// and with a bad payload in an otherwise lossless stream are counted as what they are and
/// are no gap; after a Heartbeat and silence the stale Contact answers the last RigSample.
#[test]
fn unknown_ids_are_no_gaps_and_the_stale_contact_answers_the_last_sample() {
    let (_one, _dir) = common::pty_test();
    let rig = Rig::new();
    let mut child = Reaped(
        Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .args(["rig", "--serial", &rig.path])
            .env_remove("RUST_BACKTRACE")
            .env_remove("RUNTIME_DIRECTORY")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    rig.wait_host(Duration::from_secs(60));
    let t0 = Instant::now();
    let now = || t0.elapsed().as_micros() as u64 + 1;
    let mut seq = 0u16;
    let mut next = || {
        seq += 1;
        seq
    };
    assert!(rig.send(&wire(HELLO, 1, next(), now(), &hello_payload())));
    let mut last_sample = 0;
    for i in 0..45 {
        let s = next();
        let f = match i % 3 {
            0 => {
                last_sample = s;
                wire(SAMPLE, 1, s, now(), &sample_payload(1000, 0))
            }
            1 => wire(0x55, 1, s, now(), &[1, 2, 3]),
            // an Error whose text_len (100) is over 64: a bad payload
            _ => wire(ERROR, 1, s, now(), &[0xff, 0xff, 100, 0, b'x']),
        };
        assert!(rig.send(&f));
        std::thread::sleep(Duration::from_millis(2));
    }
    let hb = next();
    assert!(rig.send(&wire(HEARTBEAT, 1, hb, now(), &[0; 4])));
    let heartbeat_at = Instant::now();
    std::thread::sleep(Duration::from_millis(400));
    let stale: Vec<_> = rig
        .frames_after(heartbeat_at)
        .iter()
        .filter_map(|(_, f)| contact(f))
        .collect();
    assert_eq!(
        stale.len(),
        1,
        "one unsolicited Contact when the link turned stale: {stale:?}"
    );
    assert_eq!(
        stale[0].answers_seq, last_sample,
        "it repeats the last answered sample's number, not the Heartbeat's ({hb})"
    );
    assert_eq!(stale[0].force_mn, 0);
    child.signal_and_wait("INT", Duration::from_secs(10));
    let out = child.stdout();
    assert!(out.contains("sequence gaps 0,"), "{out}");
    assert!(out.contains("unknown 15,"), "{out}");
    assert!(out.contains("bad payloads 15,"), "{out}");
}

/// The link is served before the renderer has started (issue 20): the rig's Hello is
/// answered before READY=1, which comes once the renderer is ready, and STATUS= says both.
#[test]
fn the_rig_is_answered_while_the_renderer_starts() {
    let (_one, dir) = common::pty_test();
    let run_dir = run_dir_in(&dir);
    let cfg = config(dir.path(), true);
    let rig = Rig::new();
    let d = Daemon::start(dir.path(), &cfg, &rig, &run_dir, "render");
    let open = rig.wait_host(Duration::from_secs(120));
    // a Hello every 10 ms until the HelloAck
    let mut acked = None;
    let mut seq = 0u16;
    while acked.is_none() && open.elapsed() < Duration::from_secs(30) {
        seq += 1;
        rig.send(&wire(HELLO, 1, seq, seq as u64 * 10_000, &hello_payload()));
        std::thread::sleep(Duration::from_millis(10));
        acked = rig
            .frames_after(open)
            .iter()
            .find(|(_, f)| matches!(f.message, Message::HelloAck(_)))
            .map(|(t, _)| *t);
    }
    let acked = acked.unwrap_or_else(|| panic!("no HelloAck:\n{}", d.log()));
    let ready = d
        .notes
        .wait_for(|n| n.contains("READY=1"), Duration::from_secs(120));
    let ready = ready.unwrap_or_else(|| panic!("no READY=1:\n{}", d.log()));
    let serving = d
        .notes
        .all()
        .iter()
        .any(|(_, n)| n.contains("rig link serving"));
    assert!(serving, "STATUS= says the link serves: {:?}", d.notes.all());
    let log = d.log();
    println!(
        "HelloAck {:.0} ms after the open, READY=1 {:.0} ms after it",
        acked.duration_since(open).as_secs_f64() * 1e3,
        ready.saturating_duration_since(open).as_secs_f64() * 1e3
    );
    // where a renderer took its time starting (lavapipe: seconds), the rig did not wait for it
    if log.contains("renderer on") {
        assert!(acked < ready, "the HelloAck came after READY=1:\n{log}");
    }
    let (_, log) = d.stop();
    assert!(log.contains("start: rig link serving from"), "{log}");
}

/// `check-config` from its help text: a file with three mistakes is named three times in one
/// run (issue 20), safety settings out of the range a rig can use are errors naming the range,
/// and a setting that switches force feedback off passes with a warning.
#[test]
fn check_config_lists_every_mistake_of_a_file_in_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = |text: &str| common::check_config(dir.path(), text);
    let (code, out) =
        run("[rig]\nstale_after_ms = 100000\nbaudrate = 9600\n[force]\nmax_force_n = 25.0\n");
    assert_eq!(code, Some(1), "{out}");
    let errors: Vec<&str> = out.lines().filter(|l| l.starts_with("error ")).collect();
    assert!(out.contains("3 error(s)"), "{out}");
    assert!(
        errors
            .iter()
            .any(|e| e.contains("stale_after_ms = 100000 must be between 5 and 5000")),
        "{out}"
    );
    assert!(out.contains("baudrate") && out.contains("line 3"), "{out}");
    assert!(
        errors.iter().any(|e| e.contains("max_force_n = 25")),
        "{out}"
    );
    let (code, out) = run("[force]\nstiffness_n_per_mm = 0\n[rig]\ndevice = \"/dev/null\"\n");
    assert_eq!(code, Some(0), "{out}");
    assert!(
        out.lines()
            .any(|l| l.starts_with("warning") && l.contains("never pushes back")),
        "{out}"
    );
}

/// The `link` vectors (protocol/vectors/vectors.json, written from SPEC.md by an independent
/// Python implementation): each stream fed to the host's link core as the runner feeds it,
/// the counters and answers as the vector says.
#[test]
fn the_link_vectors_hold() {
    use endobridge::rig::link::LinkConfig;
    use endobridge::rig::transport::{FrameContext, LinkCore};
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("protocol/vectors/vectors.json"),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let cases = v["link"].as_array().expect("a link section");
    assert!(cases.len() >= 3);
    let hex = |s: &str| -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
            .collect()
    };
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let e = &case["expect"];
        let mut core = LinkCore::new(LinkConfig::default(), None);
        let mut answered = Vec::new();
        let mut on_frame = |ctx: FrameContext| match ctx.frame.message {
            Message::RigSample(_) => Some(Message::Contact(endobridge_protocol::Contact {
                answers_seq: ctx.frame.header.seq,
                ..Default::default()
            })),
            _ => None,
        };
        for (k, f) in case["frames_hex"].as_array().unwrap().iter().enumerate() {
            let t = 1000 * (k as u64 + 1);
            core.on_bytes(t, &hex(f.as_str().unwrap()), &mut on_frame, &|| t, |w| {
                let mut d = Decoder::new();
                d.push_slice(w, |r| {
                    if let Ok(Frame {
                        message: Message::Contact(c),
                        ..
                    }) = r
                    {
                        answered.push(c.answers_seq as u64);
                    }
                });
                true
            });
        }
        let c = core.supervisor.counters;
        let got = [
            c.sequence_gaps,
            c.duplicates,
            c.unknown_messages,
            c.bad_payloads,
        ];
        let want: Vec<u64> = ["sequence_gaps", "duplicates", "unknown", "bad_payload"]
            .iter()
            .map(|k| e[k].as_u64().unwrap())
            .collect();
        assert_eq!(
            got.to_vec(),
            want,
            "{name}: gaps, duplicates, unknown, bad payloads"
        );
        let want: Vec<u64> = e["answered"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect();
        assert_eq!(answered, want, "{name}: the samples answered");
        if let Some(seq) = e.get("stale_contact_answers_seq") {
            let w = core
                .tick(1_000_000)
                .expect("stale after a second of silence");
            let mut d = Decoder::new();
            let mut stale = None;
            d.push_slice(&w, |r| stale = r.ok().and_then(|f| contact(&f)));
            let s = stale.expect("a Contact");
            assert_eq!(s.answers_seq as u64, seq.as_u64().unwrap(), "{name}");
            assert_eq!(s.force_mn, 0, "{name}");
            assert_ne!(s.flags & contact_flags::FORCE_INHIBITED, 0, "{name}");
        }
    }
}
