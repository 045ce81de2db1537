//! The rig link over a real pseudo-terminal (the same code that opens /dev/ttyUSB0) and over
//! UDP on loopback: handshake, the haptic reply to every sample, garbage survived and
//! counted, and reconnection after the device disappears and comes back.

mod common;
use common::{number_after, sim_bin};
use endobridge::rig::link::{Backoff, LinkConfig};
use endobridge::rig::transport::{SerialTransport, UdpTransport, run_link};
use endobridge_protocol::*;
use std::io::{Read, Write};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The pty tests run one at a time: pty numbers are reused as soon as they are freed, and a
/// link retrying its old path must never meet another test's pty.
static PTY_TESTS: Mutex<()> = Mutex::new(());

/// A pty pair (the simulator's); the slave is closed again so the link opens it by path
/// like a real device.
fn pty() -> (std::fs::File, String) {
    endobridge_sim::pty::open_pair().expect("openpty")
}

fn wire(seq: u16, m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(seq, seq as u64 * 1000, m, &mut out).unwrap();
    out[..n].to_vec()
}

fn hello() -> Message {
    Message::Hello(Hello {
        device_id: 0xC0FFEE,
        firmware_version: 0x010000,
        capabilities: caps::SERIAL | caps::FORCE_FEEDBACK,
        max_rate_hz: 4000,
        hello_nonce: 0,
    })
}

fn sample(i: i32) -> Message {
    Message::RigSample(RigSample {
        insertion_counts: i * 10,
        ..Default::default()
    })
}

/// The haptic stand-in: answer each sample with a Contact naming its sequence number.
fn answer(ctx: endobridge::rig::transport::FrameContext) -> Option<Message> {
    match ctx.frame.message {
        Message::RigSample(_) => Some(Message::Contact(Contact {
            answers_seq: ctx.frame.header.seq,
            flags: if ctx.force_allowed {
                0
            } else {
                contact_flags::FORCE_INHIBITED
            },
            force_mn: if ctx.force_allowed { 1000 } else { 0 },
            ..Default::default()
        })),
        _ => None,
    }
}

/// Read frames from `src` until `want` have arrived or the deadline passes.
/// The answers a device gets, without the host's own housekeeping (TimePing every second,
/// Heartbeat after 100 ms of silence, SPEC.md §4.5-4.6), which a device answers or ignores.
fn collect(mut src: impl Read, want: usize, deadline: Duration) -> Vec<Frame> {
    let mut dec = Decoder::new();
    let mut frames = Vec::new();
    let t = Instant::now();
    let mut buf = [0u8; 512];
    while frames.len() < want && t.elapsed() < deadline {
        match src.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                dec.push_slice(&buf[..n], |r| {
                    frames.extend(r.ok().filter(|f| {
                        !matches!(f.message, Message::TimePing(_) | Message::Heartbeat(_))
                    }))
                })
            }
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(_) => break,
        }
    }
    frames
}

/// A serial link on `rt` answering with [`answer`], opening the pty that `path` names at each
/// try (none: the device is unplugged), retrying up to `retry_max_ms` apart; each open that
/// succeeded is told on the receiver.
fn serial_link(
    rt: &tokio::runtime::Runtime,
    path: impl Fn() -> Option<String> + Send + 'static,
    baud: u32,
    retry_max_ms: u64,
) -> (
    tokio::task::JoinHandle<endobridge::rig::transport::LinkReport>,
    tokio::sync::watch::Sender<bool>,
    std::sync::mpsc::Receiver<()>,
) {
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let (opened_tx, opened_rx) = std::sync::mpsc::channel();
    let link = rt.spawn(run_link(
        move || {
            let (path, tx) = (path(), opened_tx.clone());
            async move {
                let t = match path {
                    Some(p) => SerialTransport::open(&p, baud),
                    None => Err(std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "unplugged",
                    )),
                };
                if t.is_ok() {
                    let _ = tx.send(());
                }
                t
            }
        },
        LinkConfig::default(),
        Backoff::new(10, retry_max_ms),
        answer,
        stop_rx,
        None,
    ));
    (link, stop_tx, opened_rx)
}

#[test]
fn serial_link_over_a_pty_answers_every_sample_and_survives_garbage() {
    let _one_at_a_time = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (master, path) = pty();
    let p = path.clone();
    let (link, stop_tx, opened_rx) = serial_link(&rt, move || Some(p.clone()), 921_600, 100);
    // a pty master reads EIO until the slave is open: wait for the link to open it
    opened_rx
        .recv_timeout(Duration::from_secs(10))
        .expect("the link opened the pty");
    let mut writer = master.try_clone().unwrap();
    // the master stays open here until the link has stopped: a freed pty number can be
    // handed to another test's pty, and a link still retrying its old path would open it
    let reader_side = master.try_clone().unwrap();
    let reader = std::thread::spawn(move || collect(reader_side, 101, Duration::from_secs(10)));
    writer.write_all(&wire(0, &hello())).unwrap();
    for i in 1..=100u16 {
        if i % 10 == 0 {
            writer.write_all(&[0x42, 0x13, 0xFF, 0x00]).unwrap(); // line noise, then a delimiter
        }
        writer.write_all(&wire(i, &sample(i as i32))).unwrap();
    }
    let frames = reader.join().unwrap();
    stop_tx.send(true).unwrap();
    let counters = rt.block_on(link).unwrap().counters;
    drop(master);
    assert_eq!(frames.len(), 101, "HelloAck and 100 Contacts over {path}");
    assert!(matches!(frames[0].message, Message::HelloAck(_)));
    for (i, f) in frames[1..].iter().enumerate() {
        let Message::Contact(c) = f.message else {
            panic!("{f:?}")
        };
        assert_eq!(c.answers_seq, i as u16 + 1);
        assert_eq!(c.force_mn, 1000);
    }
    assert_eq!(counters.samples, 100);
    assert_eq!(counters.decode_errors, 10, "ten bursts of noise");
    assert_eq!(counters.sequence_gaps, 0);
}

#[test]
fn udp_link_on_loopback() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let device = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    device
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let (host, stop_tx, link) =
        spawn_udp_host(&rt, device.local_addr().unwrap(), LinkConfig::default());
    device.connect(host).unwrap();
    device.send(&wire(0, &hello())).unwrap();
    for i in 1..=50u16 {
        device.send(&wire(i, &sample(i as i32))).unwrap();
    }
    // a frame of protocol 2 is answered with an Error that says what the host speaks
    let v2 = {
        // rebuild with major 2 and a correct CRC
        let mut body = [0u8; MAX_BODY];
        let n = encode_body(51, 0, &sample(51), &mut body).unwrap();
        body[0] = 2;
        let crc = CRC.checksum(&body[..n - 4]);
        body[n - 4..n].copy_from_slice(&crc.to_le_bytes());
        let mut out = vec![0u8; MAX_FRAME];
        let k = cobs::encode(&body[..n], &mut out);
        out[k] = 0;
        out[..=k].to_vec()
    };
    device.send(&v2).unwrap();
    struct Udp(std::net::UdpSocket);
    impl Read for Udp {
        fn read(&mut self, b: &mut [u8]) -> std::io::Result<usize> {
            self.0.recv(b)
        }
    }
    let frames = collect(Udp(device), 52, Duration::from_secs(10));
    stop_tx.send(true).unwrap();
    let counters = rt.block_on(link).unwrap().counters;
    assert_eq!(frames.len(), 52);
    let Message::Error(e) = frames[51].message else {
        panic!("{:?}", frames[51])
    };
    assert_eq!(e.text(), "protocol 2.1 not supported: host speaks 1.x");
    assert_eq!(counters.version_errors, 1);
    assert_eq!(counters.samples, 50);
}

#[test]
fn serial_link_reconnects_when_the_device_comes_back() {
    let _one_at_a_time = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let current: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let (m1, p1) = pty();
    *current.lock().unwrap() = Some(p1);
    let c2 = current.clone();
    let (link, stop_tx, opened_rx) =
        serial_link(&rt, move || c2.lock().unwrap().clone(), 115_200, 80);
    // once the link has opened the device's pty, a Hello and one sample, and what came back
    let serve = |which: &str, master: &std::fs::File, i: i32| {
        opened_rx
            .recv_timeout(Duration::from_secs(10))
            .unwrap_or_else(|_| panic!("the link opened the {which} pty"));
        let mut w = master.try_clone().unwrap();
        w.write_all(&wire(0, &hello())).unwrap();
        w.write_all(&wire(1, &sample(i))).unwrap();
        collect(master.try_clone().unwrap(), 2, Duration::from_secs(5))
    };
    let got1 = serve("first", &m1, 1);
    assert_eq!(got1.len(), 2);
    // unplug: the path goes first, then the pty disappears with its master
    *current.lock().unwrap() = None;
    drop(m1);
    std::thread::sleep(Duration::from_millis(300));
    // plug back in, under another name
    let (m2, p2) = pty();
    *current.lock().unwrap() = Some(p2);
    let got2 = serve("second", &m2, 2);
    stop_tx.send(true).unwrap();
    let counters = rt.block_on(link).unwrap().counters;
    drop(m2);
    assert_eq!(got2.len(), 2, "the second device is served");
    assert!(matches!(got2[0].message, Message::HelloAck(_)));
    assert_eq!(counters.reconnects, 1);
}

// ---- the authenticated mode (SPEC.md §9) over UDP ----

const KEY: [u8; 32] = [0x5a; 32];
const OTHER_KEY: [u8; 32] = [0xa5; 32];

fn keyed_config(key: [u8; 32]) -> LinkConfig {
    LinkConfig {
        auth: Some(SigningKey::from_bytes(key)),
        ..LinkConfig::default()
    }
}

/// A host link on loopback talking to `dev`; returns its address once it is bound.
fn spawn_udp_host(
    rt: &tokio::runtime::Runtime,
    dev: std::net::SocketAddr,
    config: LinkConfig,
) -> (
    std::net::SocketAddr,
    tokio::sync::watch::Sender<bool>,
    tokio::task::JoinHandle<endobridge::rig::transport::LinkReport>,
) {
    let (addr_tx, addr_rx) = std::sync::mpsc::channel();
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let link = rt.spawn(run_link(
        move || {
            let addr_tx = addr_tx.clone();
            async move {
                let t = UdpTransport::connect("127.0.0.1:0".parse().unwrap(), dev).await?;
                addr_tx.send(t.local_addr()?).ok();
                Ok::<_, std::io::Error>(t)
            }
        },
        config,
        Backoff::new(10, 100),
        answer,
        stop_rx,
        None,
    ));
    let host = addr_rx.recv_timeout(Duration::from_secs(5)).unwrap();
    (host, stop_tx, link)
}

/// Datagrams from the host through `dec` (keyed or not) until `done` says so or the deadline
/// passes: every decoded frame and every refusal.
fn receive(
    dev: &std::net::UdpSocket,
    dec: &mut Decoder,
    deadline: Duration,
    mut done: impl FnMut(&[Result<Frame, DecodeError>]) -> bool,
) -> Vec<Result<Frame, DecodeError>> {
    let mut got = Vec::new();
    let t = Instant::now();
    let mut buf = [0u8; 512];
    while !done(&got) && t.elapsed() < deadline {
        if let Ok(n) = dev.recv(&mut buf) {
            dec.push_slice(&buf[..n], |r| got.push(r));
        }
    }
    got
}

fn contacts(got: &[Result<Frame, DecodeError>]) -> Vec<Contact> {
    got.iter()
        .filter_map(|r| match r {
            Ok(Frame {
                message: Message::Contact(c),
                ..
            }) => Some(*c),
            _ => None,
        })
        .collect()
}

fn signed(auth: &LinkAuth, seq: u16, time_us: u64, m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = auth.encode(seq, time_us, m, &mut out).unwrap();
    out[..n].to_vec()
}

fn udp_device() -> std::net::UdpSocket {
    let d = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    d.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    d
}

#[test]
fn signed_udp_session_answers_signed_samples_and_refuses_unsigned_forged_replayed_and_damaged_ones()
{
    let rt = tokio::runtime::Runtime::new().unwrap();
    let device = udp_device();
    let (host, stop_tx, link) =
        spawn_udp_host(&rt, device.local_addr().unwrap(), keyed_config(KEY));
    device.connect(host).unwrap();

    // the device's half of the handshake, written with the protocol crate alone
    let mut auth = LinkAuth::new(SigningKey::from_bytes(KEY), Side::Device);
    let hello_nonce = 0x0123_4567_89ab_cdef;
    auth.set_hello_nonce(hello_nonce);
    let Message::Hello(mut h) = hello() else {
        unreachable!()
    };
    h.hello_nonce = hello_nonce;
    device
        .send(&signed(&auth, 0, 1, &Message::Hello(h)))
        .unwrap();
    let mut dec = Decoder::new();
    dec.set_auth(Some(auth.clone()));
    let got = receive(&device, &mut dec, Duration::from_secs(5), |g| !g.is_empty());
    let Some(Ok(Frame {
        message: Message::HelloAck(ack),
        ..
    })) = got.first()
    else {
        panic!("a HelloAck that verifies with this Hello's nonce: {got:?}")
    };
    assert_ne!(ack.session_nonce, 0, "the host picks a session nonce");
    auth.start_session(ack.session_nonce);
    dec.auth_mut().unwrap().start_session(ack.session_nonce);

    // signed samples are answered, and the answers verify (signed by the host, this session)
    let mut sent = Vec::new();
    for i in 1..=20u16 {
        let w = signed(&auth, i, i as u64 * 1000, &sample(i as i32));
        device.send(&w).unwrap();
        sent.push(w);
    }
    let got = receive(&device, &mut dec, Duration::from_secs(5), |g| {
        contacts(g).len() >= 20
    });
    assert_eq!(
        contacts(&got)
            .iter()
            .map(|c| c.answers_seq)
            .collect::<Vec<_>>(),
        (1..=20).collect::<Vec<u16>>(),
        "{got:?}"
    );
    assert!(
        got.iter().all(|r| r.is_ok()),
        "every host frame verifies: {got:?}"
    );

    // (a) unsigned
    device.send(&wire(21, &sample(21))).unwrap();
    // (b) signed with another key, same session nonce
    let mut other = LinkAuth::new(SigningKey::from_bytes(OTHER_KEY), Side::Device);
    other.start_session(ack.session_nonce);
    device
        .send(&signed(&other, 22, 22_000, &sample(22)))
        .unwrap();
    // (c) an earlier signed sample again (its seq 5 and time 5 ms are in the past)
    device.send(&sent[4]).unwrap();
    // (d) a valid signed sample with one payload bit flipped after signing, CRC recomputed
    let flipped = {
        let w = signed(&auth, 24, 24_000, &sample(24));
        let mut body = [0u8; MAX_BODY];
        let n = cobs::decode(&w[..w.len() - 1], &mut body)
            .unwrap()
            .frame_size();
        body[HEADER_LEN] ^= 0x01;
        let crc_at = n - TAG_LEN - 4;
        let crc = CRC.checksum(&body[..crc_at]);
        body[crc_at..crc_at + 4].copy_from_slice(&crc.to_le_bytes());
        let mut out = vec![0u8; MAX_FRAME];
        let k = cobs::encode(&body[..n], &mut out);
        out[k] = 0;
        out.truncate(k + 1);
        out
    };
    device.send(&flipped).unwrap();
    // and a good one after them: its answer says the host has read everything before it
    device
        .send(&signed(&auth, 25, 25_000, &sample(25)))
        .unwrap();
    let got = receive(&device, &mut dec, Duration::from_secs(5), |g| {
        contacts(g).iter().any(|c| c.answers_seq == 25)
    });
    stop_tx.send(true).unwrap();
    let counters = rt.block_on(link).unwrap().counters;
    let answered: Vec<u16> = contacts(&got).iter().map(|c| c.answers_seq).collect();
    assert_eq!(
        answered,
        [25],
        "none of the four refused samples is answered: {got:?}"
    );
    assert_eq!(counters.auth_failures, 4);
    assert_eq!(counters.auth_unexpected, 0);
    assert_eq!(counters.samples, 21);
}

#[test]
fn a_keyed_host_never_answers_a_device_without_the_key() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let device = udp_device();
    let (host, stop_tx, link) =
        spawn_udp_host(&rt, device.local_addr().unwrap(), keyed_config(KEY));
    device.connect(host).unwrap();
    device.send(&wire(0, &hello())).unwrap();
    for i in 1..=50u16 {
        device.send(&wire(i, &sample(i as i32))).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    // an unkeyed device's decoder: whatever the host sends, it is signed, so refused here
    let mut dec = Decoder::new();
    let got = receive(&device, &mut dec, Duration::from_millis(500), |_| false);
    stop_tx.send(true).unwrap();
    let counters = rt.block_on(link).unwrap().counters;
    assert!(
        contacts(&got).is_empty(),
        "no Contact, so no force: {got:?}"
    );
    assert!(
        got.iter()
            .all(|r| *r == Err(DecodeError::Auth(AuthError::Unexpected))),
        "the host sends only signed frames (HelloRequests): {got:?}"
    );
    assert!(
        !got.is_empty(),
        "the host asks the sessionless device for its Hello"
    );
    assert_eq!(counters.auth_failures, 51);
    assert_eq!(counters.samples, 0);
    assert_eq!(counters.frames, 0);
}

// ---- the binaries end to end: endobridge-sim with --key-file against endobridge rig ----

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn key_file(dir: &std::path::Path, name: &str, key: [u8; 32]) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(&p, format!("{hex}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
    p
}

/// Two seconds of the wall-push scenario's start (the shipped one lasts 6 s): the simulator
/// finishes and prints its summary while the rig still runs.
const SHORT_PUSH: &str = "name = \"short-push\"\nrate_hz = 1000\ninterpolation = \"linear\"\n\
    [[key]]\nt_s = 0.0\ninsertion_counts = 12000\n\
    [[key]]\nt_s = 2.0\ninsertion_counts = 12000\nknob_lr_counts = 1500\n";

/// `endobridge rig --udp … --key-file host_key --seconds 4` and `endobridge-sim play
/// scenario --udp … --key-file sim_key`: both outputs, stdout and stderr.
fn rig_and_sim(
    sim: &std::path::Path,
    scenario: &std::path::Path,
    host_key: &std::path::Path,
    sim_key: &std::path::Path,
) -> (String, String) {
    use std::process::{Command, Stdio};
    let (host_port, sim_port) = (free_udp_port(), free_udp_port());
    let host_addr = format!("127.0.0.1:{host_port}");
    let sim_addr = format!("127.0.0.1:{sim_port}");
    // started as a user starts it (no RUST_BACKTRACE), both outputs kept
    let spawn = |c: &mut Command| {
        c.env_remove("RUST_BACKTRACE")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let rig = spawn(
        Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .args(["rig", "--udp", &host_addr, "--peer", &sim_addr])
            .args(["--seconds", "4", "--key-file"])
            .arg(host_key),
    );
    // the simulator's Hello must not meet a port nobody listens on yet (an ICMP refusal
    // would end it): wait until the rig holds its port
    let t = Instant::now();
    while std::net::UdpSocket::bind(&host_addr).is_ok() && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let sim = spawn(
        Command::new(sim)
            .arg("play")
            .arg(scenario)
            .args(["--udp", &host_addr, "--udp-bind", &sim_addr, "--key-file"])
            .arg(sim_key),
    );
    let sim = sim.wait_with_output().unwrap();
    let rig = rig.wait_with_output().unwrap();
    let text = |o: &std::process::Output| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    };
    assert!(rig.status.success(), "{}", text(&rig));
    assert!(sim.status.success(), "{}", text(&sim));
    (text(&rig), text(&sim))
}

#[test]
fn the_simulator_and_the_rig_command_run_a_signed_udp_session_and_refuse_another_key() {
    let sim = sim_bin();
    let dir = tempfile::tempdir().unwrap();
    let k1 = key_file(dir.path(), "rig.key", KEY);
    let k2 = key_file(dir.path(), "other.key", OTHER_KEY);
    let scenario = dir.path().join("short_push.toml");
    std::fs::write(&scenario, SHORT_PUSH).unwrap();

    let (rig, sim_out) = rig_and_sim(&sim, &scenario, &k1, &k1);
    let both = format!("rig:\n{rig}\nsimulator:\n{sim_out}");
    assert!(
        number_after(&rig, "(samples") > 1500,
        "2 s at 1 kHz answered: {both}"
    );
    assert_eq!(number_after(&rig, "auth failures"), 0, "{both}");
    // the simulator's Contacts verified with the key and matched its samples
    assert!(number_after(&sim_out, "latency") > 1500, "{both}");
    assert_eq!(number_after(&sim_out, "\nauth"), 0, "{both}");

    let (rig, sim_out) = rig_and_sim(&sim, &scenario, &k1, &k2);
    let both = format!("rig:\n{rig}\nsimulator:\n{sim_out}");
    assert_eq!(
        number_after(&rig, "(samples"),
        0,
        "another key: no sample taken: {both}"
    );
    assert!(
        number_after(&rig, "auth failures") > 0,
        "its Hellos are refused: {both}"
    );
    assert!(sim_out.contains("latency no answers"), "{both}");
    assert!(
        number_after(&sim_out, "\nauth") > 0,
        "the host's HelloRequests are refused: {both}"
    );
}

#[test]
fn udp_key_file_is_read_by_the_loader_and_checked_by_check_config() {
    use endobridge::service::{check_config, config::DaemonConfig};
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("endobridge.toml");
    let key = key_file(dir.path(), "rig.key", KEY);
    let key_hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
    let check = |text: &str| {
        std::fs::write(&cfg, text).unwrap();
        check_config(&cfg)
    };
    let udp = "[rig]\ntransport = \"udp\"\n";

    // relative to the configuration's folder; loaded, and never written back out
    let text = format!("{udp}udp_key_file = \"rig.key\"\n");
    let r = check(&text);
    assert!(r.errors.is_empty() && r.warnings.is_empty(), "{r:?}");
    assert!(
        r.ok.iter()
            .any(|l| l.contains("udp") && l.contains("signed")),
        "{r:?}"
    );
    let loaded = DaemonConfig::load(&cfg).unwrap();
    assert_eq!(loaded.file.rig.udp_key, Some(SigningKey::from_bytes(KEY)));
    let written = toml::to_string(&loaded.file).unwrap();
    assert!(
        !written.contains(&key_hex) && !written.contains("udp_key ="),
        "{written}"
    );

    // readable by others: a warning that says how to fix it
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let r = check(&text);
    assert!(r.errors.is_empty(), "{r:?}");
    assert!(
        r.warnings.iter().any(|w| w.contains("[rig] udp_key_file")
            && w.contains(&key.display().to_string())
            && w.contains("group and others")
            && w.contains("chmod 600")),
        "{r:?}"
    );
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();

    // absent, or not 64 hex digits: an error naming the key and the file, in check-config
    // and in the loader the daemon uses
    let missing = dir.path().join("missing.key");
    let bad = dir.path().join("bad.key");
    std::fs::write(&bad, format!("{}g\n", &key_hex[..63])).unwrap();
    for (file, why) in [
        (&missing, "cannot read"),
        (&bad, "character 63 of the signing key is not a hex digit"),
    ] {
        let text = format!("{udp}udp_key_file = \"{}\"\n", file.display());
        let r = check(&text);
        assert_eq!(r.errors.len(), 1, "{r:?}");
        let e = &r.errors[0];
        assert!(
            e.contains("[rig] udp_key_file")
                && e.contains(&file.display().to_string())
                && e.contains(why),
            "{e}"
        );
        let e = DaemonConfig::load(&cfg).unwrap_err().to_string();
        assert!(e.contains("[rig] udp_key_file") && e.contains(why), "{e}");
    }

    // a rig on a network without a key: anyone there can move the motors
    let open = format!("{udp}udp_bind = \"0.0.0.0:9000\"\n");
    let r = check(&open);
    assert!(
        r.warnings
            .iter()
            .any(|w| w.contains("udp_bind") && w.contains("move the motors")),
        "{r:?}"
    );
    let r = check(&format!("{open}udp_key_file = \"rig.key\"\n"));
    assert!(r.warnings.is_empty(), "with a key, no warning: {r:?}");
    let r = check(udp);
    assert!(
        r.warnings.is_empty(),
        "loopback without a key is fine: {r:?}"
    );
    // a key on a link that is not UDP is not used: said so
    let r = check("[rig]\ntransport = \"can\"\nudp_key_file = \"rig.key\"\n");
    assert!(
        r.warnings
            .iter()
            .any(|w| w.contains("unused") && w.contains("can")),
        "{r:?}"
    );
}
