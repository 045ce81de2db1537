//! The rig link over a real pseudo-terminal (the same code that opens /dev/ttyUSB0) and over
//! UDP on loopback: handshake, the haptic reply to every sample, garbage survived and
//! counted, and reconnection after the device disappears and comes back.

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
fn collect(mut src: impl Read, want: usize, deadline: Duration) -> Vec<Frame> {
    let mut dec = Decoder::new();
    let mut frames = Vec::new();
    let t = Instant::now();
    let mut buf = [0u8; 512];
    while frames.len() < want && t.elapsed() < deadline {
        match src.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => dec.push_slice(&buf[..n], |r| frames.extend(r.ok())),
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(_) => break,
        }
    }
    frames
}

#[test]
fn serial_link_over_a_pty_answers_every_sample_and_survives_garbage() {
    let _one_at_a_time = PTY_TESTS.lock().unwrap_or_else(|e| e.into_inner());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (master, path) = pty();
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let p = path.clone();
    let (opened_tx, opened_rx) = std::sync::mpsc::channel();
    let link = rt.spawn(run_link(
        move || {
            let (p, tx) = (p.clone(), opened_tx.clone());
            async move {
                let t = SerialTransport::open(&p, 921_600);
                if t.is_ok() {
                    let _ = tx.send(());
                }
                t
            }
        },
        LinkConfig::default(),
        Backoff::new(10, 100),
        answer,
        stop_rx,
        None,
    ));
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
    let dev_addr = device.local_addr().unwrap();
    let (addr_tx, addr_rx) = std::sync::mpsc::channel();
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let link = rt.spawn(run_link(
        move || {
            let addr_tx = addr_tx.clone();
            async move {
                let t = UdpTransport::connect("127.0.0.1:0".parse().unwrap(), dev_addr).await?;
                addr_tx.send(t.local_addr()?).ok();
                Ok::<_, std::io::Error>(t)
            }
        },
        LinkConfig::default(),
        Backoff::new(10, 100),
        answer,
        stop_rx,
        None,
    ));
    let host = addr_rx.recv_timeout(Duration::from_secs(5)).unwrap();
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
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let c2 = current.clone();
    let (opened_tx, opened_rx) = std::sync::mpsc::channel();
    let link = rt.spawn(run_link(
        move || {
            let path = c2.lock().unwrap().clone();
            let tx = opened_tx.clone();
            async move {
                let t = match path {
                    Some(p) => SerialTransport::open(&p, 115_200),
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
        Backoff::new(10, 80),
        answer,
        stop_rx,
        None,
    ));
    opened_rx
        .recv_timeout(Duration::from_secs(10))
        .expect("the link opened the first pty");
    let mut w1 = m1.try_clone().unwrap();
    w1.write_all(&wire(0, &hello())).unwrap();
    w1.write_all(&wire(1, &sample(1))).unwrap();
    let got1 = collect(m1.try_clone().unwrap(), 2, Duration::from_secs(5));
    assert_eq!(got1.len(), 2);
    // unplug: the path goes first, then the pty disappears with its master
    *current.lock().unwrap() = None;
    drop(w1);
    drop(m1);
    std::thread::sleep(Duration::from_millis(300));
    // plug back in, under another name
    let (m2, p2) = pty();
    *current.lock().unwrap() = Some(p2);
    opened_rx
        .recv_timeout(Duration::from_secs(10))
        .expect("the link opened the second pty");
    let mut w2 = m2.try_clone().unwrap();
    w2.write_all(&wire(0, &hello())).unwrap();
    w2.write_all(&wire(1, &sample(2))).unwrap();
    let got2 = collect(m2.try_clone().unwrap(), 2, Duration::from_secs(5));
    stop_tx.send(true).unwrap();
    let counters = rt.block_on(link).unwrap().counters;
    drop(m2);
    assert_eq!(got2.len(), 2, "the second device is served");
    assert!(matches!(got2[0].message, Message::HelloAck(_)));
    assert_eq!(counters.reconnects, 1);
}
