//! The daemon end to end: `endobridge run` as the cabinet starts it (a config file, a fake
//! systemd NOTIFY_SOCKET with a watchdog), a rig on a real pseudo-terminal played with the
//! simulator's code, and SIGTERM at the end.
//!
//! 1. A recorded session (tests/fixtures/wall_push.bin) comes back as the same contacts live,
//!    from an in-process replay of the same bytes, from the daemon's own MCAP recording
//!    replayed by `endobridge replay`, and as the golden digest in
//!    tests/fixtures/wall_push.contacts (`UPDATE_GOLDEN=1` rewrites it).
//! 2. The same session over a bad cable (every fault of the simulator, and stalls longer than
//!    the stale limit): nothing panics, the daemon's counters equal those of a replay of the
//!    bytes that were sent, every stall is a stale event answered with zero force, and force
//!    ramps in from zero after each.

mod common;
use common::Reaped;
use endobridge::load;
use endobridge::service::config::DaemonConfig;
use endobridge::service::{self, notify::Notifier, replay};
use endobridge_protocol::*;
use prost::Message as _;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One pty test at a time (pty numbers are reused as soon as they are freed).
static PTY_TESTS: Mutex<()> = Mutex::new(());

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

struct Daemon {
    child: Reaped,
    notes: common::Notes,
    dir: tempfile::TempDir,
    config: PathBuf,
    master: std::fs::File,
    pty: String,
}

fn config_text(dir: &Path, stale_ms: u64, render: bool) -> String {
    format!(
        "[scene]\nsource = \"phantom\"\ncache = \"{0}/scene.ebscene\"\ntriangles = 20000\n\n\
         [rig]\ndevice = \"/dev/null-rig\"\nstale_after_ms = {stale_ms}\nreconnect_initial_ms = 20\n\n\
         [service]\nframe_hz = 30.0\nrecord_dir = \"{0}/sessions\"\nrender = {render}\n\
         render_width = 160\nrender_height = 128\n",
        dir.display()
    )
}

impl Daemon {
    fn start(stale_ms: u64, render: bool) -> Daemon {
        Self::start_with(stale_ms, render, "")
    }

    /// With `more` appended to the configuration (further sections).
    fn start_with(stale_ms: u64, render: bool, more: &str) -> Daemon {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("endobridge.toml");
        std::fs::write(
            &config,
            config_text(dir.path(), stale_ms, render) + "\n" + more,
        )
        .unwrap();
        let notes = common::Notes::listen(&dir.path().join("notify.sock"));
        let (master, pty) = endobridge_sim::pty::open_pair().unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .args(["run", "--config"])
            .arg(&config)
            .args(["--device", &pty])
            .env("NOTIFY_SOCKET", notes.path())
            .env("WATCHDOG_USEC", "400000")
            .env_remove("WATCHDOG_PID")
            .env_remove("JOURNAL_STREAM")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(dir.path().join("stderr.log")).unwrap())
            .spawn()
            .unwrap();
        let d = Daemon {
            child: Reaped(child),
            notes,
            dir,
            config,
            master,
            pty,
        };
        // READY=1 once the scene is loaded; then the link opens the pty by its path
        d.wait_note(|n| n.contains("READY=1"), "READY=1");
        let pty = d.pty.clone();
        d.wait_note(
            move |n| n.contains(&format!("on {pty} @")),
            "a STATUS= naming the open pty",
        );
        d
    }

    /// SIGUSR1: the metrics on stdout now; 300 ms for them to be written.
    fn metrics_now(&self) {
        let pid = self.child.0.id().to_string();
        assert!(
            Command::new("kill")
                .args(["-USR1", &pid])
                .status()
                .unwrap()
                .success()
        );
        std::thread::sleep(Duration::from_millis(300));
    }

    fn wait_note(&self, f: impl Fn(&str) -> bool, what: &str) {
        if self.notes.wait_for(f, Duration::from_secs(120)).is_none() {
            panic!(
                "no {what} from the daemon; notes {:?}; stderr:\n{}",
                self.notes.all(),
                self.stderr()
            );
        }
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("stderr.log")).unwrap_or_default()
    }

    /// SIGTERM; the exit status and stdout.
    fn stop(
        mut self,
    ) -> (
        std::process::ExitStatus,
        String,
        Vec<String>,
        String,
        tempfile::TempDir,
        PathBuf,
    ) {
        let status = self.child.signal_and_wait("TERM", Duration::from_secs(20));
        let out = self.child.stdout();
        std::thread::sleep(Duration::from_millis(300));
        let notes = self.notes.all().into_iter().map(|(_, n)| n).collect();
        let err = self.stderr();
        (status, out, notes, err, self.dir, self.config)
    }
}

/// Frames from the pty master until `stop` is set (a pty master reads EIO until its slave is
/// open, and whenever it is closed again).
fn reader(
    master: std::fs::File,
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<Vec<Frame>> {
    endobridge_sim::pty::set_nonblocking(&master);
    std::thread::spawn(move || {
        let mut master = master;
        let mut dec = Decoder::new();
        let mut frames = Vec::new();
        let mut buf = [0u8; 4096];
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            match master.read(&mut buf) {
                Ok(n) if n > 0 => dec.push_slice(&buf[..n], |r| frames.extend(r.ok())),
                _ => std::thread::sleep(Duration::from_micros(200)),
            }
        }
        frames
    })
}

/// `write_all` on the master, whose file description the reader made non-blocking: a full
/// pty buffer (a daemon slowed down by a loaded machine) is waited out.
fn send(w: &mut std::fs::File, mut bytes: &[u8]) {
    let t = Instant::now();
    while !bytes.is_empty() {
        match w.write(bytes) {
            Ok(n) => bytes = &bytes[n..],
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    && t.elapsed() < Duration::from_secs(10) =>
            {
                std::thread::sleep(Duration::from_micros(200))
            }
            Err(e) => panic!("writing to the pty: {e}"),
        }
    }
}

/// A recorded stream's chunks on the pty at 2 kHz (one every 500 µs, as the simulator
/// recorded them), then 300 ms for the last answers.
fn play_2khz(w: &mut std::fs::File, chunks: &[(u64, Vec<u8>)]) {
    let t0 = Instant::now();
    for (k, (_, bytes)) in chunks.iter().enumerate() {
        send(w, bytes);
        let due = Duration::from_micros(k as u64 * 500);
        if let Some(wait) = due.checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    std::thread::sleep(Duration::from_millis(300));
}

fn contacts(frames: &[Frame]) -> Vec<Contact> {
    frames
        .iter()
        .filter_map(|f| match f.message {
            Message::Contact(c) => Some(c),
            _ => None,
        })
        .collect()
}

/// The number after `key` in a metrics line ("... 12 decode errors ..." → key "decode errors").
fn metric(out: &str, key: &str) -> u64 {
    for line in out.lines().filter(|l| l.starts_with("metrics:")) {
        let words: Vec<&str> = line
            .split([' ', ',', '(', ')', ';'])
            .filter(|w| !w.is_empty())
            .collect();
        let k: Vec<&str> = key.split(' ').collect();
        for i in 1..words.len() {
            if words[i..].starts_with(&k)
                && let Ok(v) = words[i - 1].parse()
            {
                return v;
            }
        }
    }
    panic!("no `{key}` in the metrics:\n{out}");
}

/// `chunks` replayed offline through the haptic path of the daemon's configuration `config`
/// (its scene as `load_scene` gives it, and how), a link stale after `stale_after_us`.
fn replayed(
    config: &Path,
    chunks: &[(u64, Vec<u8>)],
    stale_after_us: u64,
) -> (replay::ReplayReport, String) {
    let cfg = DaemonConfig::load(config).unwrap();
    let (baked, how) = load::load_scene(&cfg, &Notifier::default(), load::Drawn::No).unwrap();
    let mut h =
        service::haptic::haptic_path(&cfg, &baked, load::calibration_of(&cfg).unwrap()).unwrap();
    let link = endobridge::rig::link::LinkConfig {
        stale_after_us,
        ..Default::default()
    };
    (
        replay::replay(chunks, link, &mut |ctx| h.answer(&ctx), false),
        how,
    )
}

#[test]
fn a_recorded_session_gives_the_same_contacts_live_in_replay_and_from_the_recording() {
    let _one = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    // a generous stale limit: this test is about determinism, not about a loaded CI machine
    // rendering on (lavapipe in CI): the haptic answers must not depend on the frame loop
    let d = Daemon::start(2000, true);
    let chunks =
        endobridge_sim::recording::chunks(fixture("wall_push.bin").to_str().unwrap(), 1000)
            .unwrap();
    let samples = chunks.len() - 1; // a Hello, then one sample per chunk
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let rx = reader(d.master.try_clone().unwrap(), stop.clone());
    let mut w = d.master.try_clone().unwrap();
    // the simulator's recorded stream at 2 kHz
    play_2khz(&mut w, &chunks);
    // metrics on SIGUSR1 while running, and again at exit
    d.metrics_now();
    let (status, out, notes, err, dir, config) = d.stop();
    assert_eq!(out.matches("metrics: uptime").count(), 2, "{out}");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let frames = rx.join().unwrap();
    assert!(status.success(), "exit {status:?}\n{err}");
    assert!(!err.contains("panicked"), "{err}");

    let live = contacts(&frames);
    // every sample answered, then the zero-force goodbye of SIGTERM
    assert_eq!(live.len(), samples + 1, "{out}\n{err}");
    let bye = live.last().unwrap();
    assert_eq!(
        (bye.force_mn, bye.flags & contact_flags::FORCE_INHIBITED),
        (0, contact_flags::FORCE_INHIBITED)
    );
    let live = &live[..samples];
    let touching = live
        .iter()
        .filter(|c| c.flags & contact_flags::IN_CONTACT != 0)
        .count();
    assert!(
        touching > samples / 2,
        "the wall push touches the wall: {touching} of {samples}"
    );
    assert!(live.iter().any(|c| c.force_mn > 1000), "and pushes back");
    assert!(
        live.iter().all(|c| c.force_mn <= 3000),
        "never above max_force_n"
    );
    assert_eq!(metric(&out, "samples in contact") as usize, touching);
    // the frame loop rendered the poses (where there is an adapter) and timed them
    let frames_line = out
        .lines()
        .find(|l| l.starts_with("metrics: frames"))
        .unwrap();
    if std::env::var_os("ENDOBRIDGE_REQUIRE_GPU").is_some() {
        assert!(
            frames_line.contains("motion to photon") && !frames_line.contains("no frames"),
            "{frames_line}"
        );
        assert!(!frames_line.contains("on none"), "{frames_line}");
    }

    // the same bytes through the same code offline
    let (r, how) = replayed(&config, &chunks, 2_000_000);
    assert!(
        how.contains("loaded from"),
        "the daemon left its cache: {how}"
    );
    assert_eq!(
        r.contacts, live,
        "replay gives the contacts the live run gave"
    );

    // the daemon's own recording, replayed by the CLI, gives the same digest
    let digest = format!("{:08x}", replay::contact_digest(live));
    let session = std::fs::read_dir(dir.path().join("sessions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("the daemon recorded the session");
    let cli = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .arg("replay")
        .arg(&session)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&cli.stdout);
    assert!(
        cli.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&cli.stderr)
    );
    // every rendered frame is on the recording's /render/frame channel with the size its
    // tissue was drawn at: dynamic resolution (on by default) between a quarter of each side
    // (`min_render_scale` 0.25) and the full 160×128, and the metrics say the same
    if std::env::var_os("ENDOBRIDGE_REQUIRE_GPU").is_some() {
        let bytes = std::fs::read(&session).unwrap();
        let mut sizes = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == "/render/frame" {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let size = (v["width"].as_u64().unwrap(), v["height"].as_u64().unwrap());
                assert!(v["ms"].as_f64().unwrap() > 0.0, "{v}");
                assert!(v["motion_to_photon_us"].as_u64().unwrap() > 0, "{v}");
                assert!(v["cpu_us"].as_f64().unwrap() > 0.0, "{v}");
                sizes.push(size);
            }
        }
        let rendered = metric(&out, "rendered") as usize;
        assert!(
            rendered > 0 && sizes.len() == rendered,
            "{} of {rendered}",
            sizes.len()
        );
        assert!(
            sizes
                .iter()
                .all(|&(w, h)| (40..=160).contains(&w) && (32..=128).contains(&h)),
            "{sizes:?}"
        );
        let line = out
            .lines()
            .find(|l| l.starts_with("metrics: frame time"))
            .unwrap_or_else(|| panic!("{out}"));
        assert!(line.contains("dynamic resolution: now"), "{line}");
        assert!(
            out.lines()
                .any(|l| l.starts_with("metrics: frame CPU per frame") && l.contains("exposure")),
            "{out}"
        );
    }
    // the scope for Foxglove (issue 24): the tip, the tube and the force at 30 Hz on a thread
    // of their own while the poses change (the stream's 2.5 s of samples sent at 2 kHz: 1.25
    // s, about 38), and the wall once, in Foxglove's schemas
    {
        let bytes = std::fs::read(&session).unwrap();
        let mut n: std::collections::BTreeMap<String, (String, usize)> = Default::default();
        // the counters' log times (ns)
        let mut link_ns = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == "/rig/link" {
                link_ns.push(m.log_time);
            }
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            n.entry(m.channel.topic.clone()).or_insert((schema, 0)).1 += 1;
        }
        let count = |t: &str, schema: &str| match n.get(t) {
            Some((s, k)) if s == schema => *k,
            other => panic!("{t}: {other:?}"),
        };
        let tips = count("/scope/world_from_tip", "foxglove.FrameTransform");
        assert!(
            (25..=50).contains(&tips),
            "{tips} tips in about 1.25 s at 30 Hz"
        );
        assert_eq!(count("/scope/tube", "foxglove.SceneUpdate"), tips);
        assert_eq!(count("/contact/force", "foxglove.SceneUpdate"), tips);
        assert_eq!(count("/scope/state", "endobridge.ScopeState"), tips);
        assert_eq!(
            count("/scope/world_from_base", "foxglove.FrameTransform"),
            tips
        );
        // the link's counters once a second on the rig thread while the link is open (from
        // the daemon's start, while its renderer starts too: how many depends on how long
        // that took), never more often
        assert_eq!(count("/rig/link", "endobridge.LinkCounters"), link_ns.len());
        assert!(!link_ns.is_empty(), "{n:?}");
        assert!(
            link_ns.windows(2).all(|w| w[1] - w[0] >= 990_000_000),
            "the counters more often than once a second: {link_ns:?}"
        );
        assert_eq!(count("/scene/wall", "foxglove.SceneUpdate"), 1);
        assert!(
            !n.contains_key("/scope/camera"),
            "the camera is off by default"
        );
    }
    // the recording's replay also sends the goodbye-less answers: compare the answers' digest
    let want = format!("contacts {} sent", samples);
    assert!(text.contains(&want), "{text}");
    assert!(
        text.contains(&format!("contact digest {digest}")),
        "want {digest}:\n{text}"
    );

    // and the golden
    let golden = fixture("wall_push.contacts");
    let line = format!("samples={samples} in_contact={touching} digest={digest}\n");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&golden, &line).unwrap();
    }
    assert_eq!(
        std::fs::read_to_string(&golden).unwrap(),
        line,
        "the contacts changed: if on purpose, UPDATE_GOLDEN=1"
    );

    // the daemon wrote the session's report beside its recording when the session ended
    // (issue 14): every sample assessed, the push against the wall in it
    let report: endobridge::assess::Assessment = serde_json::from_slice(
        &std::fs::read(session.with_extension("json")).expect("the session's report"),
    )
    .unwrap();
    assert_eq!(
        report.sampling.samples as usize, samples,
        "{:?}",
        report.missing
    );
    assert!(report.time.contact_s > 0.0, "{:?}", report.time);
    assert!(report.forces.max_n > 1.0 && report.forces.max_n <= 3.0);
    assert!(session.with_extension("png").exists() && session.with_extension("html").exists());

    // systemd saw the whole life: status while baking, ready, fed watchdog, stopping
    let all = notes.join("\n");
    assert!(all.contains("STATUS=baking the scene"), "{all}");
    assert!(all.contains("READY=1"));
    assert!(all.contains("WATCHDOG=1"));
    assert!(all.contains("STOPPING=1"));
    let ready = notes.iter().position(|n| n.contains("READY=1")).unwrap();
    let baking = notes.iter().position(|n| n.contains("baking")).unwrap();
    assert!(baking < ready, "READY=1 only after the scene is loaded");
}

/// Issue 24 §2: the session live in Foxglove while the rig runs. A client (tests/common/ws.rs,
/// from the published protocol) subscribed to the samples, the contacts, the tip and the wall
/// gets every sample the rig sent, as the recording holds it, and the wall; a second client
/// subscribed to everything never reads (this short session may fit in the sockets' buffers:
/// tests/foxglove_live.rs floods a stalled client until its queue drops); the rig is
/// answered for every sample, nothing goes stale, and the metrics count both clients.
#[test]
fn the_session_is_live_in_foxglove_and_a_stalled_client_never_holds_up_the_rig() {
    let _one = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    // a stale limit a loaded machine keeps (and the 300 ms after the stream within it); each
    // client's queue the default's 1024 messages (at 64, on a loaded machine, the reading
    // client lost the first samples while the wall's half megabyte went out)
    let d = Daemon::start_with(1000, false, &format!("[foxglove]\nlisten = \"{port}\"\n"));
    let wait = Duration::from_secs(20);
    let mut stalled = common::ws::Client::connect(port, endobridge::session::channels::COUNT, wait);
    let all: Vec<String> = stalled.channels.iter().map(|c| c.topic.clone()).collect();
    stalled.subscribe(&all.iter().map(|t| t.as_str()).collect::<Vec<_>>());
    let mut c = common::ws::Client::connect(port, endobridge::session::channels::COUNT, wait);
    let topics = [
        "/rig/sample",
        "/rig/contact",
        "/scope/world_from_tip",
        "/scene/wall",
    ];
    c.subscribe(&topics);
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let wall_seen = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watcher = {
        let (stop, wall_seen) = (stop.clone(), wall_seen.clone());
        std::thread::spawn(move || {
            let mut got: Vec<Vec<common::ws::Data>> = vec![Vec::new(); 4];
            while !stop.load(std::sync::atomic::Ordering::Relaxed) && !c.closed {
                c.next(|d| got[d.subscription as usize].push(d));
                if !got[3].is_empty() {
                    wall_seen.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
            got
        })
    };
    // the rig streams once the reading client holds the wall (sent when it subscribed)
    let t = std::time::Instant::now();
    while !wall_seen.load(std::sync::atomic::Ordering::Relaxed) && t.elapsed() < wait {
        std::thread::sleep(Duration::from_millis(10));
    }
    let chunks =
        endobridge_sim::recording::chunks(fixture("wall_push.bin").to_str().unwrap(), 1000)
            .unwrap();
    let samples = chunks.len() - 1;
    let rx = reader(d.master.try_clone().unwrap(), stop.clone());
    let mut w = d.master.try_clone().unwrap();
    play_2khz(&mut w, &chunks);
    d.metrics_now();
    let (status, out, _notes, err, dir, _config) = d.stop();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let got = watcher.join().unwrap();
    let frames = rx.join().unwrap();
    drop(stalled);
    assert!(status.success(), "exit {status:?}\n{err}");
    assert!(
        out.contains(&format!(
            "metrics: Foxglove live on ws://127.0.0.1:{port}: 2 client(s) connected"
        )),
        "{out}"
    );
    // the rig answered for every sample, never stale for a client that does not read
    assert_eq!(contacts(&frames).len(), samples + 1, "{out}\n{err}");
    assert_eq!(metric(&out, "stale events"), 0, "{out}");
    // every sample live, as the recording holds it (bytes and log time)
    let session = std::fs::read_dir(dir.path().join("sessions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("the daemon recorded the session too");
    let bytes = std::fs::read(&session).unwrap();
    let recorded: Vec<(u64, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/rig/sample")
        .map(|m| (m.log_time, m.data.to_vec()))
        .collect();
    assert_eq!(recorded.len(), samples);
    let live: Vec<(u64, Vec<u8>)> = got[0]
        .iter()
        .map(|d| (d.log_time_ns, d.payload.clone()))
        .collect();
    assert_eq!(live, recorded, "the live samples are the recording's");
    assert_eq!(got[1].len(), samples, "a contact for every sample");
    assert!(
        got[2].len() >= 10,
        "the tip at 30 Hz over the session: {}",
        got[2].len()
    );
    assert_eq!(got[3].len(), 1, "the wall, once");
    let tip = foxglove::schemas::FrameTransform::decode(&*got[2][0].payload).unwrap();
    assert_eq!(
        (tip.parent_frame_id.as_str(), tip.child_frame_id.as_str()),
        ("world", "tip")
    );
}

/// A `[foxglove] listen` port that is taken: an error in the log and in the metrics, and the
/// session goes on (the rig is served, the daemon stops cleanly).
#[test]
fn a_live_port_in_use_is_said_and_the_session_goes_on() {
    let _one = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let d = Daemon::start_with(1000, false, &format!("[foxglove]\nlisten = {port}\n"));
    d.metrics_now();
    let (status, out, _notes, err, ..) = d.stop();
    assert!(status.success(), "exit {status:?}\n{err}");
    let said = format!("[foxglove] listen = 127.0.0.1:{port}: Failed to bind port");
    assert!(
        err.contains(&said) && err.contains("the session goes on without the live view"),
        "{err}"
    );
    assert!(
        out.contains(&format!("metrics: Foxglove live off: {said}")),
        "{out}"
    );
    drop(taken);
}

#[test]
fn a_rough_session_counts_every_fault_and_commands_zero_force_while_stale() {
    let _one = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    let d = Daemon::start(50, false);
    let sc = endobridge_sim::builtin("wall-push").unwrap();
    let mut inj = endobridge_sim::FaultInjector::new(endobridge_sim::FaultConfig {
        seed: 7,
        bit_flip: 0.01,
        drop_byte: 0.005,
        garbage: 0.01,
        duplicate: 0.005,
        reorder: 0.005,
        wrong_version: 0.004,
        ..Default::default()
    });
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let rx = reader(d.master.try_clone().unwrap(), stop.clone());
    let mut w = d.master.try_clone().unwrap();
    let mut seq = Sequence::default();
    let mut buf = [0u8; MAX_FRAME];
    let mut sent: Vec<(u64, Vec<u8>)> = Vec::new();
    let t0 = Instant::now();
    let hello = Message::Hello(Hello {
        device_id: 7,
        firmware_version: 0x010000,
        capabilities: caps::SERIAL | caps::FORCE_FEEDBACK,
        max_rate_hz: 1000,
        hello_nonce: 0,
    });
    let n = encode(seq.next(), 0, &hello, &mut buf).unwrap();
    send(&mut w, &buf[..n]);
    sent.push((0, buf[..n].to_vec()));
    // three stalls of 150 ms (the stale limit is 50 ms); remember the sample after each
    let stall_before = [800usize, 1600, 2400];
    let mut after_stall_seq = Vec::new();
    let mut offset = Duration::ZERO;
    for i in 0..3000usize {
        if stall_before.contains(&i) {
            std::thread::sleep(Duration::from_millis(150));
            offset += Duration::from_millis(150);
        }
        let t = sc.time_of(i);
        let s = seq.next();
        if stall_before.contains(&i) {
            after_stall_seq.push(s);
        }
        let n = encode(
            s,
            (t * 1e6) as u64 + offset.as_micros() as u64,
            &Message::RigSample(sc.sample_at(t)),
            &mut buf,
        )
        .unwrap();
        let bytes = inj.process(&buf[..n]);
        send(&mut w, &bytes);
        sent.push((t0.elapsed().as_micros() as u64, bytes));
        let due = Duration::from_millis(i as u64) + offset;
        if let Some(wait) = due.checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    let tail = inj.flush();
    send(&mut w, &tail);
    sent.push((t0.elapsed().as_micros() as u64, tail));
    std::thread::sleep(Duration::from_millis(300));
    let (status, out, _notes, err, _dir, config) = d.stop();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let frames = rx.join().unwrap();
    assert!(status.success(), "exit {status:?}\n{err}");
    assert!(!err.contains("panicked"), "{err}");

    // the daemon counted what a replay of the sent bytes counts, and the faults were real
    let (r, _) = replayed(&config, &sent, 50_000);
    let c = inj.counters;
    assert!(
        c.bit_flips + c.dropped_bytes + c.garbage_bursts > 20 && c.wrong_versions > 0,
        "{c:?}"
    );
    for (key, want) in [
        ("frames", r.counters.frames),
        ("decode errors", r.counters.decode_errors),
        ("CRC", r.counters.crc_errors),
        ("version errors", r.counters.version_errors),
    ] {
        assert_eq!(
            metric(&out, key),
            want,
            "{key}: daemon against replay\n{out}"
        );
    }
    assert!(r.counters.version_errors <= c.wrong_versions && r.counters.version_errors > 0);
    assert!(
        r.counters.decode_errors >= c.garbage_bursts / 2,
        "{:?} vs {c:?}",
        r.counters
    );
    // every stall went stale, and so did the end of the session before SIGTERM; a loaded
    // machine that starves the daemon for 50 ms adds more, never fewer
    let stale = metric(&out, "stale events");
    assert!(stale >= 4, "stale events {stale}\n{out}");
    // zero force while stale: for each stall a zero-force frame answering the last sample
    // before it, and the first answer after it ramps in from zero
    let live = contacts(&frames);
    let inhibited_zero: Vec<&Contact> = live
        .iter()
        .filter(|c| c.flags & contact_flags::FORCE_INHIBITED != 0)
        .collect();
    assert!(
        inhibited_zero.iter().all(|c| c.force_mn == 0),
        "inhibited answers carry no force"
    );
    for s in &after_stall_seq {
        if let Some(c) = live.iter().find(|c| c.answers_seq == *s) {
            assert_eq!(
                c.force_mn, 0,
                "the first answer after a stall ramps in from zero: {c:?}"
            );
        }
        let before = s.wrapping_sub(2);
        assert!(
            live.iter()
                .any(|c| c.flags & contact_flags::FORCE_INHIBITED != 0
                    && c.answers_seq.wrapping_sub(before) < 3),
            "a zero-force frame was sent during the stall before seq {s}"
        );
    }
    assert!(
        live.iter().any(|c| c.force_mn > 500),
        "force does come back after the stalls"
    );
}

#[test]
fn check_config_names_every_problem_and_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let run = |text: &str| common::check_config(dir.path(), text);
    // the shipped example is valid (its device and cache are absent here: warnings only)
    let example = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("systemd/endobridge.toml"),
    )
    .unwrap();
    let (code, out) = run(&example);
    assert_eq!(code, Some(0), "{out}");
    assert!(
        out.contains("warning  rig: /dev/endobridge-rig does not exist now"),
        "{out}"
    );
    // two problems at once: both are named, and the exit status says so
    let (code, out) =
        run("[scene]\nsource = \"missing.off\"\n[rig]\ncalibration = \"nope.toml\"\n");
    assert_eq!(code, Some(1), "{out}");
    assert!(
        out.contains("missing.off") && out.contains("no such file"),
        "{out}"
    );
    assert!(out.contains("nope.toml"), "{out}");
    assert!(out.contains("2 error(s)"), "{out}");
    // a typo is an error with its line
    let (code, out) = run("[force]\nmax_forse_n = 2.0\n");
    assert_eq!(code, Some(1));
    assert!(
        out.contains("max_forse_n") && out.contains("line 2"),
        "{out}"
    );
    // a calibration that is there but wrong
    std::fs::write(dir.path().join("cal.toml"), "rig = \"x\"\n").unwrap();
    let (code, out) = run("[rig]\ncalibration = \"cal.toml\"\n");
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("cal.toml"), "{out}");
    // values that would make the daemon spin, wait for ever or fail in a restart loop: each
    // refused, naming its key
    for (text, key) in [
        ("[rig]\nreconnect_initial_ms = 0\n", "reconnect_initial_ms"),
        ("[rig]\nreconnect_max_ms = 0\n", "reconnect_max_ms"),
        ("[rig]\ndevice = \"\"\n", "device"),
        ("[rig]\nrealtime_priority = 120\n", "realtime_priority"),
    ] {
        let (code, out) = run(text);
        assert_eq!(code, Some(1), "{text}: {out}");
        assert!(out.contains(&format!("[rig] {key}")), "{text}: {out}");
    }
    std::fs::write(dir.path().join("a-file"), "").unwrap();
    let (code, out) = run("[service]\nrecord_dir = \"a-file\"\n");
    assert_eq!(code, Some(1), "{out}");
    assert!(
        out.contains("record_dir") && out.contains("not a directory"),
        "{out}"
    );
    let (code, out) = run("[service]\nrecord_dir = \"a-file/sessions\"\n");
    assert_eq!(code, Some(1), "{out}");
    assert!(
        out.contains("record_dir") && out.contains("is a file"),
        "{out}"
    );
}

/// `run` with a record_dir that is a file fails at once, naming the key (no restart loop of
/// an error that does not say where to look).
#[test]
fn run_refuses_a_record_dir_that_is_a_file_and_names_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a-file"), "").unwrap();
    let p = dir.path().join("c.toml");
    std::fs::write(
        &p,
        "[scene]\nsource = \"phantom\"\ntriangles = 20000\n[service]\nrender = false\nrecord_dir = \"a-file\"\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .args(["run", "--config"])
        .arg(&p)
        .args(["--seconds", "1"])
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("record_dir"), "{err}");
}

/// The CPUs a thread of a process may run on, as `/proc` lists them, per thread name.
fn threads_cpus(pid: u32) -> Vec<(String, String)> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    tasks
        .filter_map(|t| {
            let t = t.ok()?.path();
            let name = std::fs::read_to_string(t.join("comm")).ok()?;
            let status = std::fs::read_to_string(t.join("status")).ok()?;
            let cpus = status
                .lines()
                .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))?
                .trim()
                .to_string();
            Some((name.trim().to_string(), cpus))
        })
        .collect()
}

/// Issue 12: by default nothing renders headless (no window: nobody sees the frames), and
/// the rig thread has a CPU of its own: every other thread of the daemon, the renderer's
/// workers included when it renders, runs on the others. Seen from outside, in /proc.
#[test]
fn by_default_no_frame_is_drawn_unseen_and_the_rig_thread_has_a_cpu_to_itself() {
    let allowed = endobridge::service::cpus::allowed();
    for render in ["", "render = true\n"] {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("endobridge.toml");
        std::fs::write(
            &config,
            format!(
                "[scene]\nsource = \"phantom\"\ncache = \"{}/scene.ebscene\"\ntriangles = 20000\n\
                 [rig]\ndevice = \"/dev/null-rig\"\nrealtime_priority = 0\n\
                 [service]\nframe_hz = 30.0\n{render}render_width = 160\nrender_height = 128\n",
                dir.path().display()
            ),
        )
        .unwrap();
        let (master, pty) = endobridge_sim::pty::open_pair().unwrap();
        // with a runtime directory, as systemd gives one: the handshake's keeper thread (the
        // rig thread starts it) must leave the rig's CPU too
        let run_dir = dir.path().join("run");
        std::fs::create_dir(&run_dir).unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .args(["run", "--seconds", "4", "--config"])
            .arg(&config)
            .args(["--device", &pty])
            .env("RUNTIME_DIRECTORY", &run_dir)
            .env_remove("NOTIFY_SOCKET")
            .env_remove("JOURNAL_STREAM")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(dir.path().join("stderr.log")).unwrap())
            .spawn()
            .unwrap();
        // (it stops by itself after 4 s: nothing to reap if the test fails)
        let pid = child.id();
        // the rig thread serves from before the renderer starts (issue 20); the daemon's
        // threads are all placed once its `start:` line says the renderer is made
        let log = || std::fs::read_to_string(dir.path().join("stderr.log")).unwrap_or_default();
        let t = Instant::now();
        let mut seen = Vec::new();
        while t.elapsed() < Duration::from_secs(120) {
            if log().contains("start: rig link serving") {
                seen = threads_cpus(pid);
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(500));
        let seen = threads_cpus(pid)
            .into_iter()
            .chain(seen)
            .collect::<Vec<_>>();
        let out = child.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = log();
        drop(master);
        assert!(out.status.success(), "{stderr}");
        let frames = stdout
            .lines()
            .find(|l| l.starts_with("metrics: frames"))
            .unwrap_or_default();
        if render.is_empty() {
            assert!(
                frames.contains("frames 0 rendered") && frames.contains("nothing shows the frames"),
                "{frames}"
            );
        }
        if allowed.len() >= 2 {
            let rig_cpu = allowed.last().unwrap().to_string();
            let rig: Vec<_> = seen.iter().filter(|(n, _)| n == "endobridge-rig").collect();
            assert!(!rig.is_empty(), "no rig thread seen: {seen:?}");
            assert!(
                seen.iter().any(|(n, _)| n == "endobridge-keep"),
                "the handshake's keeper thread: {seen:?}"
            );
            assert!(rig.iter().all(|(_, c)| *c == rig_cpu), "{rig:?}");
            // every other thread (lavapipe's llvmpipe-N included) off the rig's CPU
            let others: Vec<_> = seen
                .iter()
                .filter(|(n, _)| n != "endobridge-rig")
                .filter(|(_, c)| c.split([',', '-']).any(|x| *x == rig_cpu) || c.is_empty())
                .collect();
            assert!(others.is_empty(), "on the rig's CPU {rig_cpu}: {others:?}");
            assert!(
                stderr.contains(&format!("rig thread on CPU {rig_cpu} of its own")),
                "{stderr}"
            );
        }
    }
}
