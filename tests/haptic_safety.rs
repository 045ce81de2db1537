//! The force path under the faults a cabinet meets, end to end against the release-shaped
//! daemon (`endobridge run`, a config file, a rig on a real pseudo-terminal). The rig here is
//! written from protocol/SPEC.md: it streams RigSamples at 1 kHz from its own clock, answers
//! HelloRequest with Hello and TimePing with TimePong, and keeps every Contact with the time
//! it arrived.
//!
//! 1. `kill -9` of the daemon while the rig streams (what `Restart=on-failure` answers): the
//!    restarted daemon asks for the Hello (protocol 1.1) and force comes back, ramped from
//!    zero, within 1 s of its start.
//! 2. A rig away for 4 s (longer than the backoff's cap) is answered within 1 s of its device
//!    node reappearing.

mod common;
use common::Reaped;
use endobridge_protocol::*;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const MAX_FORCE_N: f64 = 3.0;
const RAMP_MS: f64 = 300.0;

fn config(dir: &Path, device: &Path) -> PathBuf {
    let p = dir.join("endobridge.toml");
    std::fs::write(
        &p,
        format!(
            "[scene]\nsource = \"phantom\"\ncache = \"{0}/scene.ebscene\"\ntriangles = 20000\n\n\
             [rig]\ndevice = \"{1}\"\nstale_after_ms = 200\nreconnect_initial_ms = 50\n\
             reconnect_max_ms = 2000\n\n\
             [force]\nmax_force_n = {MAX_FORCE_N}\nramp_ms = {RAMP_MS}\n\n\
             [service]\nrender = false\n",
            dir.display(),
            device.display()
        ),
    )
    .unwrap();
    p
}

fn daemon(config: &Path, log: &Path) -> Reaped {
    Reaped(
        Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .args(["run", "--config"])
            .arg(config)
            .env_remove("NOTIFY_SOCKET")
            .env_remove("JOURNAL_STREAM")
            .env_remove("RUST_BACKTRACE")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    )
}

/// A Contact as the rig saw it: when it arrived, and the device time of the sample it
/// answers.
#[derive(Clone, Copy, Debug)]
struct Seen {
    at: Instant,
    sample_us: u64,
    contact: Contact,
}

/// The rig: a pty pair (a symlink at `link` points at the slave), a writer thread streaming
/// the wall-push scenario's deepest pose at 1 kHz, and the answers it got.
struct Rig {
    seen: Arc<Mutex<Vec<Seen>>>,
    hello_requests: Arc<Mutex<u32>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Rig {
    fn start(link: &Path, device_start: Instant) -> Rig {
        let (master, slave) = endobridge_sim::pty::open_pair().unwrap();
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&slave, link).unwrap();
        endobridge_sim::pty::set_nonblocking(&master);
        let seen = Arc::new(Mutex::new(Vec::new()));
        let hello_requests = Arc::new(Mutex::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (s2, h2, st2) = (seen.clone(), hello_requests.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let mut m = master;
            let sc = endobridge_sim::builtin("wall-push").unwrap();
            let sample = sc.sample_at(5.0); // pressed into the oesophageal wall
            let now_us = || device_start.elapsed().as_micros() as u64;
            let mut seq = Sequence::default();
            let mut out = [0u8; MAX_FRAME];
            let mut sent_at = vec![0u64; 65536];
            let mut dec = Decoder::new();
            let mut buf = [0u8; 4096];
            let mut write = |m: &mut std::fs::File, msg: &Message, seq: u16, t: u64| {
                let n = encode(seq, t, msg, &mut out).unwrap();
                // a pty whose slave is closed takes nothing: that is the daemon being away
                let _ = m.write(&out[..n]);
            };
            write(&mut m, &endobridge_sim::hello(), seq.next(), now_us());
            let mut next = Instant::now();
            while !st2.load(Relaxed) {
                let t = now_us();
                let s = seq.next();
                sent_at[s as usize] = t;
                write(&mut m, &Message::RigSample(sample), s, t);
                // read the answers (SPEC.md §4.1: HelloRequest → Hello; §4.6: TimePong)
                while let Ok(n) = m.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    let at = Instant::now();
                    let mut replies = Vec::new();
                    dec.push_slice(&buf[..n], |r| match r {
                        Ok(Frame {
                            message: Message::Contact(c),
                            ..
                        }) => s2.lock().unwrap().push(Seen {
                            at,
                            sample_us: sent_at[c.answers_seq as usize],
                            contact: c,
                        }),
                        Ok(Frame {
                            message: Message::HelloRequest,
                            ..
                        }) => {
                            *h2.lock().unwrap() += 1;
                            replies.push(endobridge_sim::hello());
                        }
                        Ok(Frame {
                            message: Message::TimePing(p),
                            ..
                        }) => replies.push(Message::TimePong(TimePong {
                            host_t0_us: p.host_t0_us,
                            device_rx_us: now_us(),
                            device_tx_us: now_us(),
                        })),
                        _ => {}
                    });
                    for r in replies {
                        write(&mut m, &r, seq.next(), now_us());
                    }
                }
                next += Duration::from_millis(1);
                if let Some(w) = next.checked_duration_since(Instant::now()) {
                    std::thread::sleep(w);
                } else {
                    next = Instant::now();
                }
            }
        });
        Rig {
            seen,
            hello_requests,
            stop,
            thread: Some(thread),
        }
    }

    /// The first Contact after `since` commanding a force.
    fn first_force_after(&self, since: Instant) -> Option<Seen> {
        let seen = self.seen.lock().unwrap();
        seen.iter().copied().find(|s| {
            s.at >= since
                && s.contact.force_mn > 0
                && s.contact.flags & contact_flags::FORCE_INHIBITED == 0
        })
    }

    fn wait_force_after(&self, since: Instant, limit: Duration, what: &str, log: &Path) -> Seen {
        let t = Instant::now();
        while t.elapsed() < limit + Duration::from_secs(20) {
            if let Some(s) = self.first_force_after(since) {
                return s;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!(
            "no force {what}; stderr:\n{}",
            std::fs::read_to_string(log).unwrap_or_default()
        )
    }

    /// Unplug: the writer stops and the master closes (the daemon reads EIO).
    fn unplug(mut self) -> Vec<Seen> {
        self.stop.store(true, Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
        self.seen.lock().unwrap().clone()
    }
}

/// Every Contact that arrived after `since` lies inside the ramp's envelope: force ≤ max ×
/// (t − t0) / ramp, t the device time of the answered sample and t0 that of the first sample
/// answered without the inhibit flag (where the ramp starts, at 0 N).
fn assert_ramped(seen: &[Seen], since: Instant) {
    let after: Vec<&Seen> = seen
        .iter()
        .filter(|s| s.at >= since && s.contact.flags & contact_flags::FORCE_INHIBITED == 0)
        .collect();
    assert!(after.len() > 50, "too few answers to judge the ramp");
    let t0 = after[0].sample_us;
    assert_eq!(after[0].contact.force_mn, 0, "the ramp starts from zero");
    let mut reached = 0.0f64;
    for s in &after {
        let frac = (s.sample_us.saturating_sub(t0) as f64 / (RAMP_MS * 1e3)).min(1.0);
        let f = s.contact.force_mn as f64 / 1000.0;
        assert!(
            f <= frac * MAX_FORCE_N + 0.002,
            "{f} N {} µs into the ramp: over the envelope ({} N)",
            s.sample_us - t0,
            frac * MAX_FORCE_N
        );
        reached = reached.max(f);
    }
    assert!(reached > 0.5, "the force came back ({reached} N at most)");
}

#[test]
fn a_daemon_killed_and_restarted_while_the_rig_streams_gets_force_back_ramped_within_1_s() {
    let (_one, dir) = common::pty_test();
    let link = dir.path().join("rig");
    let cfg = config(dir.path(), &link);
    let rig = Rig::start(&link, Instant::now());
    let log1 = dir.path().join("first.log");
    let mut first = daemon(&cfg, &log1);
    // the first start bakes the 20k phantom and writes the cache
    rig.wait_force_after(
        Instant::now(),
        Duration::from_secs(120),
        "from the first daemon",
        &log1,
    );
    first.0.kill().unwrap(); // SIGKILL: no zero-force goodbye, no port closed politely
    first.0.wait().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let log2 = dir.path().join("second.log");
    let started = Instant::now();
    let second = daemon(&cfg, &log2);
    let back = rig.wait_force_after(started, Duration::from_secs(1), "after the restart", &log2);
    let took = back.at.duration_since(started);
    let requests = *rig.hello_requests.lock().unwrap();
    println!(
        "restart: first force {} ms after the daemon was started ({requests} HelloRequests answered)",
        took.as_millis()
    );
    // the whole ramp, and some
    std::thread::sleep(Duration::from_millis(RAMP_MS as u64 + 300));
    drop(second);
    let seen = rig.unplug();
    assert!(requests >= 1, "the restarted daemon asked for the Hello");
    assert!(
        took < Duration::from_secs(1),
        "force came back {} ms after the restart; stderr:\n{}",
        took.as_millis(),
        std::fs::read_to_string(&log2).unwrap_or_default()
    );
    assert_ramped(&seen, started);
}

#[test]
fn a_rig_away_for_4_s_is_answered_within_1_s_of_coming_back() {
    let (_one, dir) = common::pty_test();
    let link = dir.path().join("rig");
    let cfg = config(dir.path(), &link);
    let device_start = Instant::now();
    let rig = Rig::start(&link, device_start);
    let log = dir.path().join("daemon.log");
    let _d = daemon(&cfg, &log);
    rig.wait_force_after(Instant::now(), Duration::from_secs(120), "at first", &log);
    let seen_before = rig.unplug().len();
    assert!(seen_before > 0);
    // away long enough for the backoff to reach its 2 s cap
    let _ = std::fs::remove_file(&link);
    std::thread::sleep(Duration::from_secs(4));
    let back = Instant::now();
    let rig = Rig::start(&link, device_start);
    let first = {
        let t = Instant::now();
        loop {
            if let Some(s) = rig.seen.lock().unwrap().first().copied() {
                break s;
            }
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "no Contact after the rig came back; stderr:\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    let took = first.at.duration_since(back);
    println!(
        "replug after 4 s away: first Contact {} ms after the device node reappeared",
        took.as_millis()
    );
    let force = rig.wait_force_after(back, Duration::from_secs(2), "after the replug", &log);
    std::thread::sleep(Duration::from_millis(RAMP_MS as u64 + 300));
    let seen = rig.unplug();
    assert!(
        took < Duration::from_secs(1),
        "first Contact {} ms after the rig came back",
        took.as_millis()
    );
    assert!(force.at.duration_since(back) < Duration::from_secs(1));
    assert_ramped(&seen, back);
}

/// `endobridge rig --seconds N` stopped by Ctrl-C (SIGINT) before N: a clean stop, as without
/// `--seconds`: a zero-force Contact to the rig, the counters printed, exit 0 (it used to die
/// of the signal, with neither).
#[test]
fn rig_with_seconds_stops_cleanly_on_sigint_with_a_zero_force_goodbye_and_its_counters() {
    let (_one, dir) = common::pty_test();
    let link = dir.path().join("rig");
    let rig = Rig::start(&link, Instant::now());
    let child = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .args(["rig", "--serial"])
        .arg(&link)
        .args(["--seconds", "30"])
        .env_remove("RUST_BACKTRACE")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut child = Reaped(child);
    let t = Instant::now();
    while rig.seen.lock().unwrap().len() < 200 {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "no answers from `endobridge rig`"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let answered = rig.seen.lock().unwrap().len();
    let status = child.signal_and_wait("INT", Duration::from_secs(10));
    let out = child.stdout();
    std::thread::sleep(Duration::from_millis(100));
    let seen = rig.unplug();
    assert_eq!(
        status.code(),
        Some(0),
        "killed by the signal? {status:?}\n{out}"
    );
    assert!(
        out.contains("frames ") && out.contains("stale events"),
        "{out}"
    );
    let last = seen.last().unwrap().contact;
    assert!(seen.len() > answered);
    assert_eq!(last.force_mn, 0);
    assert_ne!(
        last.flags & contact_flags::FORCE_INHIBITED,
        0,
        "the goodbye is inhibited"
    );
}
