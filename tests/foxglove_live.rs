//! The session live in Foxglove (issue 24 §2), through the recorder's thread as the daemon
//! runs it, seen by a WebSocket client written from Foxglove's published protocol
//! (tests/common/ws.rs):
//! 1. every channel of a recording is advertised with its schema (the protobuf ones as
//!    descriptor sets that hold Foxglove's message), what a client subscribes to arrives with
//!    the recording's log time and bytes, what it does not is not sent, and the lumen wall,
//!    sent once before the client came, is sent to it when it subscribes;
//! 2. a client that stops reading is dropped from, never waited for: the recorder's thread
//!    goes through a flood at the speed it goes through it alone, and a second client gets
//!    the newest message at once.

mod common;
use common::ws::Client;
use endobridge::session::{self, Event, channels, foxglove as fox, websocket::LiveServer};
use endobridge_protocol::RigSample;
use prost::Message;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn info() -> session::SessionInfo {
    session::SessionInfo {
        calibration_toml: String::new(),
        scene_hash: "0".repeat(16),
    }
}

fn sample(host_us: u64, seq: u16) -> Event {
    Event::Sample {
        host_us,
        device_us: host_us + 5,
        seq,
        sample: RigSample {
            insertion_counts: seq as i32 * 10,
            ..Default::default()
        },
    }
}

fn wall() -> Event {
    // a square of two triangles, 10 mm on a side
    let p = [
        [0.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [10.0, 10.0, 0.0],
        [0.0, 10.0, 0.0],
    ];
    fox::event(
        0,
        fox::Topic::Wall,
        &fox::wall(0, &p, &[0, 1, 2, 0, 2, 3], 100),
    )
}

/// The samples (subscription 0) `c` is sent, read until `n` came or 10 s passed.
fn samples_live(c: &mut Client, n: usize) -> usize {
    let mut got = 0;
    read_until(c, Duration::from_secs(10), |d| {
        got += (d.subscription == 0) as usize;
        got == n
    });
    got
}

/// The recording's report, which must say the disk was full.
fn full_disk(rec: session::Recorder) -> session::RecordingReport {
    let report = rec.finish();
    assert!(
        report
            .failure
            .as_deref()
            .is_some_and(|f| f.contains("No space left on device")),
        "{report:?}"
    );
    report
}

/// Read `c` for `wait` or until `done` says so.
fn read_until(c: &mut Client, wait: Duration, mut got: impl FnMut(common::ws::Data) -> bool) {
    let t = Instant::now();
    let mut done = false;
    while !done && t.elapsed() < wait {
        c.next(|d| done = got(d));
    }
}

#[test]
fn a_client_is_told_every_channel_and_gets_what_it_subscribed_to_live() {
    let live = Arc::new(LiveServer::start("127.0.0.1:0".parse().unwrap(), 1024).unwrap());
    let port = live.addr().port();
    let rec = session::Recorder::start_live(None, Some(live.clone()), &info(), 4096).unwrap();
    // the wall goes out once, before anyone is connected
    rec.handle.record(wall());
    std::thread::sleep(Duration::from_millis(200));

    let table = channels::table();
    let mut c = Client::connect(port, table.len(), Duration::from_secs(10));
    assert_eq!(c.server_info["op"], "serverInfo");
    assert!(
        c.server_info["name"]
            .as_str()
            .unwrap()
            .starts_with("endobridge "),
        "{}",
        c.server_info
    );
    // every channel of the recording, with its encoding and schema
    assert_eq!(c.channels.len(), table.len(), "{:?}", c.channels);
    for ch in &table {
        let a = c.channel(ch.topic);
        assert_eq!(a.encoding, ch.encoding, "{}", ch.topic);
        match &ch.schema {
            None => assert_eq!(a.schema_name, "", "{}", ch.topic),
            Some(s) => {
                assert_eq!(
                    (a.schema_name.as_str(), a.schema_encoding.as_str()),
                    (s.name.as_str(), s.encoding.as_str()),
                    "{}",
                    ch.topic
                );
                assert_eq!(a.schema, &*s.data, "{}: the schema's bytes", ch.topic);
            }
        }
    }
    // Foxglove's schemas as descriptor sets that name the message the panels look for
    for (topic, name) in fox::TOPICS {
        if name.starts_with("endobridge.") {
            continue;
        }
        let a = c.channel(topic);
        assert_eq!(a.schema_name, name);
        let set = prost_types::FileDescriptorSet::decode(&*a.schema).unwrap();
        let short = name.trim_start_matches("foxglove.");
        assert!(
            set.file
                .iter()
                .any(|f| f.package() == "foxglove"
                    && f.message_type.iter().any(|m| m.name() == short)),
            "{topic}: {name} in its descriptor set"
        );
    }

    c.subscribe(&["/rig/sample", "/scene/wall"]);
    // the latched wall arrives on subscribing, as it was sent
    let mut walls = Vec::new();
    read_until(&mut c, Duration::from_secs(5), |d| {
        if d.subscription == 1 {
            walls.push(d);
        }
        !walls.is_empty()
    });
    assert_eq!(walls.len(), 1, "the wall on subscribing");
    let Event::Foxglove { data, .. } = wall() else {
        unreachable!()
    };
    assert_eq!(walls[0].payload, &*data, "the wall's bytes, as recorded");
    let u = foxglove::schemas::SceneUpdate::decode(&*walls[0].payload).unwrap();
    assert_eq!(u.entities[0].id, "wall");

    // then the samples as they come, and nothing of the channels not subscribed to
    std::thread::sleep(Duration::from_millis(100));
    for k in 0..200u16 {
        rec.handle.record(sample(1_000_000 + k as u64 * 500, k));
        rec.handle.record(Event::Rx {
            host_us: 1_000_000 + k as u64 * 500,
            bytes: bytes::Bytes::from_static(b"\x00raw"),
        });
    }
    let mut samples = Vec::new();
    let mut others = 0;
    read_until(&mut c, Duration::from_secs(10), |d| {
        match d.subscription {
            0 => samples.push(d),
            _ => others += 1,
        }
        samples.len() == 200
    });
    assert_eq!(
        samples.len(),
        200,
        "every sample, none lost to a reader that keeps up"
    );
    assert_eq!(others, 0, "nothing of /rig/rx, which was not subscribed to");
    for (k, d) in samples.iter().enumerate() {
        // the recording's log time (host µs) in ns, and its JSON
        assert_eq!(d.log_time_ns, (1_000_000 + k as u64 * 500) * 1000);
        let v: serde_json::Value = serde_json::from_slice(&d.payload).unwrap();
        assert_eq!(
            (v["seq"].as_u64(), v["insertion_counts"].as_i64()),
            (Some(k as u64), Some(k as i64 * 10))
        );
    }
    assert_eq!(live.clients(), 1);
    assert!(
        live.metrics_line().contains("1 client(s) connected"),
        "{}",
        live.metrics_line()
    );
    rec.finish();
}

#[test]
fn a_client_that_stops_reading_is_dropped_from_and_never_waited_for() {
    const N: u64 = 20_000;
    let payload = bytes::Bytes::from(vec![7u8; 4096]);
    let flood = |rec: &session::Recorder| {
        let t = Instant::now();
        for k in 0..N {
            // waiting on the recorder's queue, so the time is the thread's own
            assert!(rec.handle.record_waiting(Event::Rx {
                host_us: k,
                bytes: payload.clone()
            }));
        }
        t
    };
    // the thread alone, with a client that reads nothing it is sent
    let live = Arc::new(LiveServer::start("127.0.0.1:0".parse().unwrap(), 64).unwrap());
    let port = live.addr().port();
    let n = channels::table().len();
    let rec = session::Recorder::start_live(None, Some(live.clone()), &info(), 1024).unwrap();
    let mut idle = Client::connect(port, n, Duration::from_secs(10));
    idle.subscribe(&["/rig/sample"]);
    let t = flood(&rec);
    rec.handle.record_waiting(sample(N, 1));
    read_until(&mut idle, Duration::from_secs(10), |d| d.subscription == 0);
    let alone = t.elapsed();

    // the same with a client subscribed to the flood that stops reading (80 MB of it)
    let mut stalled = Client::connect(port, n, Duration::from_secs(10));
    stalled.subscribe(&["/rig/rx"]);
    std::thread::sleep(Duration::from_millis(200));
    let t = flood(&rec);
    rec.handle.record_waiting(sample(2 * N, 2));
    let mut newest = None;
    read_until(&mut idle, Duration::from_secs(10), |d| {
        newest = Some(d.log_time_ns);
        d.subscription == 0
    });
    let with_stalled = t.elapsed();
    assert_eq!(
        newest,
        Some(2 * N * 1000),
        "the reading client gets the newest sample at once"
    );
    // the stalled client now reads what it was left: far less than it was sent (the SDK
    // dropped the oldest, or the client)
    let mut got = 0u64;
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(5) {
        match stalled.ws.read() {
            Ok(tungstenite::Message::Binary(_)) => got += 1,
            Ok(_) => {}
            Err(_) => break,
        }
    }
    eprintln!(
        "flood of {N}: {:.0} ms alone, {:.0} ms with a stalled client, which got {got} of them",
        alone.as_secs_f64() * 1e3,
        with_stalled.as_secs_f64() * 1e3
    );
    assert!(got < N / 2, "the stalled client was sent {got} of {N}");
    // never waited for: not more than 3× (and 2 s) slower than the thread alone
    assert!(
        with_stalled < alone * 3 + Duration::from_secs(2),
        "{with_stalled:?} against {alone:?}"
    );
    rec.finish();
}

#[test]
fn a_recording_that_fails_leaves_the_live_view_running() {
    let live = Arc::new(LiveServer::start("127.0.0.1:0".parse().unwrap(), 1024).unwrap());
    let port = live.addr().port();
    // /dev/full: created, and every write fails with "No space left on device"
    let rec = session::Recorder::start_live(
        Some(std::path::Path::new("/dev/full")),
        Some(live.clone()),
        &info(),
        1024,
    )
    .unwrap();
    let mut c = Client::connect(port, channels::COUNT, Duration::from_secs(10));
    c.subscribe(&["/rig/sample"]);
    std::thread::sleep(Duration::from_millis(200));
    for k in 0..50u16 {
        rec.handle.record(sample(k as u64, k));
    }
    assert_eq!(
        samples_live(&mut c, 50),
        50,
        "every sample live, though nothing reached the file"
    );
    let report = full_disk(rec);
    assert_eq!(report.unrecorded, 50, "{report:?}");
}

/// A disk that fills in the middle of the session: the file stops, every event is counted
/// (written before, not recorded since), and the live view never notices.
#[test]
fn a_disk_that_fills_mid_session_stops_the_file_not_the_live_view() {
    use std::sync::atomic::{AtomicBool, Ordering};
    struct Filling {
        inner: std::io::Cursor<Vec<u8>>,
        full: Arc<AtomicBool>,
    }
    impl std::io::Write for Filling {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.full.load(Ordering::Relaxed) {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            self.inner.write(b)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            if self.full.load(Ordering::Relaxed) {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            Ok(())
        }
    }
    impl std::io::Seek for Filling {
        fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(to)
        }
    }
    let live = Arc::new(LiveServer::start("127.0.0.1:0".parse().unwrap(), 4096).unwrap());
    let port = live.addr().port();
    let full = Arc::new(AtomicBool::new(false));
    let disk = Filling {
        inner: Default::default(),
        full: full.clone(),
    };
    let rec = session::Recorder::start_with_writer_live(disk, "disk.mcap", live, &info(), 4096);
    let mut c = Client::connect(port, channels::COUNT, Duration::from_secs(10));
    c.subscribe(&["/rig/sample"]);
    std::thread::sleep(Duration::from_millis(200));
    let mut k = 0u16;
    let mut batch = |n: u16| {
        for _ in 0..n {
            rec.handle.record(sample(k as u64 * 500, k));
            k += 1;
        }
        // past the writer's flush of a second
        std::thread::sleep(Duration::from_millis(1300));
    };
    batch(500);
    full.store(true, Ordering::Relaxed);
    batch(500);
    batch(500);
    assert_eq!(
        samples_live(&mut c, 1500),
        1500,
        "every sample live, before the disk filled and after"
    );
    let report = full_disk(rec);
    assert!(report.written >= 500, "{report:?}");
    assert_eq!(report.written + report.unrecorded, 1500, "{report:?}");
    assert_eq!(report.dropped, 0, "{report:?}");
}

#[test]
fn a_port_in_use_is_an_error_that_names_it() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let e = LiveServer::start(addr, 16)
        .err()
        .expect("the port is taken");
    let text = e.to_string();
    assert!(
        text.starts_with(&format!("[foxglove] listen = {addr}: ")),
        "{text}"
    );
    assert!(text.to_lowercase().contains("in use"), "{text}");
}
