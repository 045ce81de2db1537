//! `endobridge-sim`: play a scenario as a rig would, over a pseudo-terminal, a serial device
//! or UDP, with faults on request, and report the latency of the answers. On UDP with
//! `--key-file` it is a device of the authenticated mode (SPEC.md §9): it signs what it sends,
//! checks what the host sends, and streams only once a verified HelloAck gave it a session.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use endobridge_protocol::can;
use endobridge_protocol::*;
use endobridge_sim::{FaultConfig, FaultInjector, LatencyHistogram, Scenario, builtin, pty};
use std::io::{Read, Write};
use std::sync::atomic::{AtomicU64, Ordering::SeqCst};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "endobridge-sim",
    version,
    about = "Rig emulator for endobridge: scenarios, faults, latency"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// List the shipped scenarios.
    List,
    /// Write a scenario's byte stream (with its faults, without timing) to a file: a
    /// recorded mock-serial stream for tests.
    Record {
        scenario: String,
        #[arg(long)]
        out: std::path::PathBuf,
        /// Stop after this many samples.
        #[arg(long)]
        max_samples: Option<usize>,
    },
    /// Play a scenario (a shipped name or a .toml file), or a recorded session: an MCAP
    /// recording (its /rig/rx bytes at their recorded times) or a raw stream (.bin, frame by
    /// frame at the scenario rate).
    Play {
        scenario: String,
        /// Create a pseudo-terminal pair and print the path the daemon should open.
        #[arg(long, conflicts_with_all = ["serial", "udp"])]
        pty: bool,
        /// Keep a symlink here pointing at the current pty (stable across reconnects).
        #[arg(long, requires = "pty")]
        link: Option<std::path::PathBuf>,
        /// Write to an existing serial device.
        #[arg(long)]
        serial: Option<String>,
        /// Send datagrams to this address (e.g. 127.0.0.1:9000).
        #[arg(long)]
        udp: Option<String>,
        /// The local UDP address to send from (default 127.0.0.1 on any free port): the
        /// host's `--peer` or `[rig] udp_peer`.
        #[arg(long, requires = "udp")]
        udp_bind: Option<String>,
        /// Play on this CAN interface (e.g. vcan0): bodies in classic CAN frames, SPEC.md §6.
        #[arg(long)]
        can: Option<String>,
        /// Samples per second (overrides the scenario; 100 to 4000).
        #[arg(long)]
        rate: Option<u32>,
        /// Pace bytes as a serial line at this baud would (8N1).
        #[arg(long)]
        baud: Option<u32>,
        /// Wait this long before the first frame (lets the daemon open the port).
        #[arg(long, default_value_t = 500)]
        start_delay_ms: u64,
        /// With --pty: wait at most this long for a host to open the pty (and again after
        /// each simulated reconnect) before sending anything; 0 waits for ever. A host that
        /// never came is an error (exit 2); one that went away ends the play.
        #[arg(long, default_value_t = 120.0)]
        wait_host_s: f64,
        #[command(flatten)]
        faults: FaultFlags,
        /// Sign every frame and check the host's with this key (64 hex digits, the host's
        /// `[rig] udp_key_file`; SPEC.md §9). UDP only.
        #[arg(long)]
        key_file: Option<std::path::PathBuf>,
    },
}

// The faults `play` injects over the scenario's own `[faults]` (a plain comment: clap would
// take a doc comment for the subcommand's help)
#[derive(clap::Args)]
struct FaultFlags {
    #[arg(long)]
    bit_flip: Option<f64>,
    #[arg(long)]
    drop_byte: Option<f64>,
    #[arg(long)]
    garbage: Option<f64>,
    #[arg(long)]
    duplicate: Option<f64>,
    #[arg(long)]
    reorder: Option<f64>,
    #[arg(long)]
    wrong_version: Option<f64>,
    /// Stall for --stall-ms every this many seconds.
    #[arg(long)]
    stall_every_s: Option<f64>,
    #[arg(long)]
    stall_ms: Option<u64>,
    /// Disconnect at these seconds (pty and serial), reconnecting after --reconnect-ms.
    #[arg(long, value_delimiter = ',')]
    disconnect_at_s: Vec<f64>,
    #[arg(long)]
    reconnect_ms: Option<u64>,
    /// Fault RNG seed.
    #[arg(long)]
    seed: Option<u64>,
}

impl FaultFlags {
    /// The scenario's faults with these flags' over them.
    fn apply(self, f: &mut FaultConfig) {
        macro_rules! set { ($($x:ident),*) => { $(if let Some(v) = self.$x { f.$x = v; })* } }
        set!(
            bit_flip,
            drop_byte,
            garbage,
            duplicate,
            reorder,
            wrong_version,
            stall_every_s,
            stall_ms,
            reconnect_ms,
            seed
        );
        if !self.disconnect_at_s.is_empty() {
            f.disconnect_at_s = self.disconnect_at_s;
        }
    }
}

enum Out {
    Pty {
        master: std::fs::File,
        link: Option<std::path::PathBuf>,
    },
    Serial(std::fs::File),
    Udp(std::net::UdpSocket),
    Can {
        socket: socketcan::CanSocket,
        iface: String,
    },
}

/// Send wire frames on CAN: each COBS frame becomes its body in segments; line noise has no
/// CAN equivalent and is not sent.
fn can_write(socket: &socketcan::CanSocket, bytes: &[u8]) -> std::io::Result<()> {
    use socketcan::{EmbeddedFrame, Socket};
    for wire in bytes.split(|b| *b == 0).filter(|w| !w.is_empty()) {
        let mut body = [0u8; MAX_FRAME];
        let Ok(r) = cobs::decode(wire, &mut body) else {
            continue;
        };
        for (d, n) in can::segments(&body[..r.frame_size()], can::CLASSIC_CHUNK) {
            let id = socketcan::StandardId::new(can::DEVICE_TO_HOST_ID as u16).expect("11-bit id");
            let f = socketcan::CanFrame::new(id, &d[..n]).expect("8 data bytes at most");
            socket.write_frame(&f)?;
        }
    }
    Ok(())
}

/// Contacts from CAN as COBS wire bytes, so the same reader measures their latency.
struct CanReader {
    socket: socketcan::CanSocket,
    re: can::Reassembler,
}

impl Read for CanReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        use socketcan::{EmbeddedFrame, Socket};
        loop {
            let f = match self.socket.read_frame_timeout(Duration::from_millis(1)) {
                Ok(f) => f,
                Err(e)
                    if e.kind() == std::io::ErrorKind::WouldBlock
                        || e.kind() == std::io::ErrorKind::TimedOut =>
                {
                    return Err(std::io::ErrorKind::WouldBlock.into());
                }
                Err(e) => return Err(e),
            };
            let id = match f.id() {
                socketcan::Id::Standard(s) => s.as_raw() as u32,
                socketcan::Id::Extended(e) => e.as_raw(),
            };
            if id != can::HOST_TO_DEVICE_ID || self.re.push(f.data()).is_none() {
                continue;
            }
            let body = self.re.last_body();
            let k = cobs::encode(body, buf);
            buf[k] = 0;
            return Ok(k + 1);
        }
    }
}

impl Out {
    /// Write everything; the fds are non-blocking (so the reader thread can be stopped and
    /// the fd really closed on a simulated unplug), so a full buffer is waited out, for at
    /// most a second.
    fn write(&mut self, mut bytes: &[u8]) -> std::io::Result<()> {
        let t = Instant::now();
        while !bytes.is_empty() {
            let r = match self {
                Out::Pty { master, .. } => master.write(bytes),
                Out::Serial(f) => f.write(bytes),
                Out::Udp(s) => s.send(bytes),
                Out::Can { socket, .. } => can_write(socket, bytes).map(|_| bytes.len()),
            };
            match r {
                Ok(n) => bytes = &bytes[n..],
                Err(e)
                    if e.kind() == std::io::ErrorKind::WouldBlock
                        && t.elapsed() < Duration::from_secs(1) =>
                {
                    std::thread::sleep(Duration::from_micros(100))
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
    fn reader(&self) -> std::io::Result<Box<dyn Read + Send>> {
        Ok(match self {
            Out::Can { iface, .. } => {
                use socketcan::Socket;
                let socket = socketcan::CanSocket::open(iface)
                    .map_err(|e| std::io::Error::other(format!("CAN {iface}: {e}")))?;
                Box::new(CanReader {
                    socket,
                    re: can::Reassembler::new(),
                })
            }
            Out::Pty { master, .. } => {
                pty::set_nonblocking(master);
                Box::new(master.try_clone()?)
            }
            Out::Serial(f) => {
                pty::set_nonblocking(f);
                Box::new(f.try_clone()?)
            }
            Out::Udp(s) => {
                s.set_nonblocking(true)?;
                struct U(std::net::UdpSocket);
                impl Read for U {
                    fn read(&mut self, b: &mut [u8]) -> std::io::Result<usize> {
                        self.0.recv(b)
                    }
                }
                Box::new(U(s.try_clone()?))
            }
        })
    }
}

/// On a pty, wait for the host to open it (SPEC.md §4.1: a device on a cable that nobody
/// listens to yet); a host that never came is an error naming the path and the limit.
fn await_host(out: &Out, limit: Option<Duration>) {
    let Out::Pty { master, link } = out else {
        return;
    };
    if pty::host_present(master) {
        return;
    }
    let name = match link {
        Some(l) => l.display().to_string(),
        None => "the pty".into(),
    };
    eprintln!("endobridge-sim: waiting for a host to open {name}");
    if pty::wait_for_host(master, limit) {
        eprintln!("endobridge-sim: the host opened {name}");
        return;
    }
    if let Some(l) = link {
        let _ = std::fs::remove_file(l);
    }
    eprintln!(
        "endobridge-sim: no host opened {name} within {:.0} s (--wait-host-s); nothing was sent",
        limit.unwrap_or_default().as_secs_f64()
    );
    std::process::exit(2)
}

fn open_pty(link: Option<std::path::PathBuf>) -> Result<Out> {
    let (master, path) = pty::open_pair().context("cannot create a pseudo-terminal")?;
    if let Some(l) = &link {
        let _ = std::fs::remove_file(l);
        std::os::unix::fs::symlink(&path, l)
            .with_context(|| format!("{}: cannot create the link", l.display()))?;
        println!("pty: {path} (link {})", l.display());
    } else {
        println!("pty: {path}");
    }
    std::io::stdout().flush().ok();
    Ok(Out::Pty { master, link })
}

/// What the host told the simulated device (SPEC.md §4.1, §4.2, §4.6): the main loop reads it
/// between samples, as firmware would in its main loop.
#[derive(Default)]
struct DeviceState {
    /// A HelloAck arrived (until the next HelloRequest or reconnect).
    acked: std::sync::atomic::AtomicBool,
    /// A HelloRequest arrived: send a Hello now.
    hello_wanted: std::sync::atomic::AtomicBool,
    /// The rate HelloAck asked for (0: none yet).
    rate_hz: std::sync::atomic::AtomicU32,
    /// TimePings waiting for their TimePong, with when they arrived.
    pings: Mutex<Vec<(u64, Instant)>>,
    /// Authenticated mode (SPEC.md §9): the hello_nonce of the handshake under way (0: none
    /// drawn yet). The reader checks HelloAcks with it and draws the next one as soon as it
    /// has accepted one, so that a HelloAck replayed later fails.
    hello_nonce: AtomicU64,
    /// The session nonce of the last HelloAck accepted (0: none; a host never picks 0).
    session_nonce: AtomicU64,
    /// Frames from the host the reader refused for authentication.
    auth_refused: AtomicU64,
}

/// A fresh hello_nonce (SPEC.md §9.3: never used before with this key; 64 random bits from
/// the OS-seeded CSPRNG, never 0, which stands for none).
fn fresh_nonce() -> u64 {
    loop {
        let n = rand::random::<u64>();
        if n != 0 {
            return n;
        }
    }
}

/// Encodes what the main loop sends: plain frames, or signed ones with a strictly increasing
/// `time_us` (SPEC.md §9.4: the host refuses a signed frame whose time is not after the last
/// one's, and samples and TimePongs read different clocks).
struct Signer {
    auth: Option<LinkAuth>,
    last_us: Option<u64>,
}

impl Signer {
    fn encode(
        &mut self,
        seq: u16,
        time_us: u64,
        m: &Message,
        out: &mut [u8],
    ) -> Result<usize, EncodeError> {
        let Some(a) = &self.auth else {
            return encode(seq, time_us, m, out);
        };
        let t = match self.last_us {
            Some(last) if time_us <= last => last + 1,
            _ => time_us,
        };
        let n = a.encode(seq, t, m, out)?;
        self.last_us = Some(t);
        Ok(n)
    }

    /// The Hello to send now: on a keyed link it carries the current handshake's
    /// hello_nonce (drawn here for the first one).
    fn hello(&mut self, device: &DeviceState) -> Message {
        let mut m = hello();
        if let (Some(a), Message::Hello(h)) = (self.auth.as_mut(), &mut m) {
            let mut n = device.hello_nonce.load(SeqCst);
            if n == 0 {
                n = fresh_nonce();
                device.hello_nonce.store(n, SeqCst);
            }
            a.set_hello_nonce(n);
            h.hello_nonce = n;
        }
        m
    }

    /// On a keyed link: whether the handshake gave a session (taken into this signer's
    /// LinkAuth); samples wait until it has. Always true without a key.
    fn session_ready(&mut self, device: &DeviceState) -> bool {
        let Some(a) = self.auth.as_mut() else {
            return true;
        };
        let n = device.session_nonce.load(SeqCst);
        if n == 0 || !device.acked.load(SeqCst) {
            return false;
        }
        if a.session_nonce() != Some(n) {
            a.start_session(n);
        }
        true
    }
}

/// Read answers and record the latency of each Contact against its sample's send time; note
/// what the host asks of the device in `device`.
fn spawn_reader(
    mut r: Box<dyn Read + Send>,
    sent: Arc<Mutex<Vec<Option<Instant>>>>,
    hist: Arc<Mutex<LatencyHistogram>>,
    errors: Arc<Mutex<Vec<String>>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    device: Arc<DeviceState>,
    auth: Option<LinkAuth>,
) {
    std::thread::spawn(move || {
        let mut dec = Decoder::new();
        dec.set_auth(auth);
        let mut buf = [0u8; 1024];
        let mut idle_errors = 0;
        loop {
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                break;
            }
            let n = match r.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_micros(50));
                    continue;
                }
                // a pty master reads EIO until the daemon has opened the slave
                Err(_) if idle_errors < 2000 => {
                    idle_errors += 1;
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                Err(_) => break,
            };
            let now = Instant::now();
            for &b in &buf[..n] {
                // the HelloAck is checked against the hello_nonce the main loop last sent
                if let Some(a) = dec.auth_mut() {
                    a.set_hello_nonce(device.hello_nonce.load(SeqCst));
                }
                let Some(res) = dec.push(b) else { continue };
                if let Err(DecodeError::Auth(_)) = res {
                    device.auth_refused.fetch_add(1, SeqCst);
                }
                match res {
                    Ok(Frame {
                        message: Message::Contact(c),
                        ..
                    }) => {
                        if let Some(t) = sent.lock().unwrap()[c.answers_seq as usize].take() {
                            hist.lock()
                                .unwrap()
                                .record(now.duration_since(t).as_micros() as u64);
                        }
                    }
                    Ok(Frame {
                        message: Message::Error(e),
                        ..
                    }) => errors.lock().unwrap().push(e.text().to_string()),
                    Ok(Frame {
                        message: Message::HelloAck(a),
                        ..
                    }) => {
                        use std::sync::atomic::Ordering::Relaxed;
                        // verified (keyed): its session from now on, both ways; the next Hello
                        // gets a new hello_nonce, so this HelloAck cannot be accepted again
                        if let Some(auth) = dec.auth_mut() {
                            auth.start_session(a.session_nonce);
                            let next = fresh_nonce();
                            auth.set_hello_nonce(next);
                            device.hello_nonce.store(next, SeqCst);
                            device.session_nonce.store(a.session_nonce, SeqCst);
                        }
                        device.rate_hz.store(a.sample_rate_hz as u32, Relaxed);
                        device.acked.store(true, SeqCst);
                    }
                    Ok(Frame {
                        message: Message::HelloRequest,
                        ..
                    }) => {
                        use std::sync::atomic::Ordering::Relaxed;
                        device.acked.store(false, Relaxed);
                        device.hello_wanted.store(true, Relaxed);
                    }
                    Ok(Frame {
                        message: Message::TimePing(p),
                        ..
                    }) => device.pings.lock().unwrap().push((p.host_t0_us, now)),
                    _ => {}
                }
            }
        }
    });
}

/// The simulated rig introduces itself.
use endobridge_sim::hello;

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Cmd::Record {
        scenario,
        out,
        max_samples,
    } = &cli.command
    {
        let sc = builtin(scenario).map(Ok).unwrap_or_else(|| {
            std::fs::read_to_string(scenario)
                .map_err(anyhow::Error::from)
                .and_then(|t| Ok(Scenario::parse(scenario, &t)?))
        })?;
        let mut inj = FaultInjector::new(sc.faults.clone());
        let mut seq = Sequence::default();
        let mut buf = [0u8; MAX_FRAME];
        let mut bytes = Vec::new();
        let hello = hello();
        let n = encode(seq.next(), 0, &hello, &mut buf)?;
        bytes.extend_from_slice(&buf[..n]);
        let count = sc.sample_count().min(max_samples.unwrap_or(usize::MAX));
        for i in 0..count {
            let t = sc.time_of(i);
            let n = encode(
                seq.next(),
                (t * 1e6) as u64,
                &Message::RigSample(sc.sample_at(t)),
                &mut buf,
            )?;
            bytes.extend(inj.process(&buf[..n]));
        }
        bytes.extend(inj.flush());
        std::fs::write(out, &bytes).with_context(|| format!("{}: cannot write", out.display()))?;
        let c = inj.counters;
        println!(
            "{}: {count} samples, {} bytes; bit flips {}, dropped bytes {}, garbage {}, duplicates {}, reorders {}, wrong versions {}",
            out.display(),
            bytes.len(),
            c.bit_flips,
            c.dropped_bytes,
            c.garbage_bursts,
            c.duplicates,
            c.reorders,
            c.wrong_versions
        );
        return Ok(());
    }
    let Cmd::Play {
        scenario,
        pty: use_pty,
        link,
        serial,
        udp,
        can,
        rate,
        baud,
        start_delay_ms,
        faults,
        key_file,
        udp_bind,
        wait_host_s,
    } = cli.command
    else {
        for (name, text) in endobridge_sim::SCENARIOS {
            let s = Scenario::parse(name, text)?;
            println!(
                "{name:14} {:5.1} s at {} Hz  {}",
                s.duration_s(),
                s.rate_hz,
                s.description
            );
        }
        return Ok(());
    };
    let recorded = scenario.ends_with(".mcap") || scenario.ends_with(".bin");
    let key = match &key_file {
        None => None,
        Some(_) if udp.is_none() || can.is_some() => {
            bail!(
                "--key-file signs UDP links only (SPEC.md §9): play with --udp HOST:PORT, or drop --key-file"
            )
        }
        Some(_) if recorded => bail!(
            "--key-file plays scenarios, not recordings: a recording's frames are not signed for this session"
        ),
        Some(p) => {
            let text = std::fs::read(p)
                .with_context(|| format!("--key-file {}: cannot read", p.display()))?;
            let key = SigningKey::from_hex(&String::from_utf8_lossy(&text))
                .map_err(|e| anyhow::anyhow!("--key-file {}: {e}", p.display()))?;
            Some(key)
        }
    };
    let mut sc = match builtin(&scenario) {
        Some(s) => s,
        None if recorded => Scenario::parse(&scenario, "[[key]]\nt_s = 0\n")?,
        None => {
            let text = std::fs::read_to_string(&scenario).with_context(|| {
                format!("{scenario}: not a shipped scenario (see `list`) and not a readable file")
            })?;
            Scenario::parse(&scenario, &text)?
        }
    };
    if let Some(r) = rate {
        if !(100..=4000).contains(&r) {
            bail!("--rate {r}: must be in 100..4000");
        }
        sc.rate_hz = r;
    }
    let f: &mut FaultConfig = &mut sc.faults;
    faults.apply(f);
    f.validate().map_err(anyhow::Error::msg)?;
    let mut out = match (use_pty, serial, udp) {
        _ if can.is_some() => {
            use socketcan::Socket;
            let iface = can.clone().unwrap_or_default();
            let socket = socketcan::CanSocket::open(&iface).with_context(|| {
                format!("CAN {iface}: cannot open (is the interface up? vcan: modprobe vcan)")
            })?;
            Out::Can { socket, iface }
        }
        (true, _, _) => open_pty(link)?,
        (_, Some(p), _) => Out::Serial(
            std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .open(&p)
                .with_context(|| format!("{p}: cannot open"))?,
        ),
        (_, _, Some(a)) => {
            let bind = udp_bind.as_deref().unwrap_or("127.0.0.1:0");
            let s = std::net::UdpSocket::bind(bind)
                .with_context(|| format!("--udp-bind {bind}: cannot bind"))?;
            s.connect(&a)
                .with_context(|| format!("{a}: cannot reach"))?;
            Out::Udp(s)
        }
        _ => bail!("say where to play: --pty, --serial PATH, --udp HOST:PORT or --can IFACE"),
    };
    if !(wait_host_s.is_finite() && wait_host_s >= 0.0) {
        bail!("--wait-host-s {wait_host_s}: must be a number of seconds ≥ 0 (0: for ever)");
    }
    let wait_limit = (wait_host_s > 0.0).then(|| Duration::from_secs_f64(wait_host_s));
    await_host(&out, wait_limit);
    let sent = Arc::new(Mutex::new(vec![None; 65536]));
    let hist = Arc::new(Mutex::new(LatencyHistogram::default()));
    let errors = Arc::new(Mutex::new(Vec::new()));
    let mut stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let device = Arc::new(DeviceState::default());
    let reader_auth = || key.clone().map(|k| LinkAuth::new(k, Side::Device));
    // a reader of the host's answers on `out` until `stop`, into the shared tallies
    let read_answers = |out: &Out, stop: &Arc<std::sync::atomic::AtomicBool>| -> Result<()> {
        spawn_reader(
            out.reader()?,
            sent.clone(),
            hist.clone(),
            errors.clone(),
            stop.clone(),
            device.clone(),
            reader_auth(),
        );
        Ok(())
    };
    read_answers(&out, &stop)?;
    std::thread::sleep(Duration::from_millis(start_delay_ms));

    let mut inj = FaultInjector::new(sc.faults.clone());
    let mut seq = Sequence::default();
    let start = Instant::now();
    let mut buf = [0u8; MAX_FRAME];
    let mut signer = Signer {
        auth: reader_auth(),
        last_us: None,
    };
    let hello = signer.hello(&device);
    let n = signer.encode(seq.next(), 0, &hello, &mut buf)?;
    out.write(&buf[..n])?;
    if recorded {
        let chunks = endobridge_sim::recording::chunks(&scenario, sc.rate_hz)?;
        let mut d = Decoder::new();
        for (t_us, bytes) in &chunks {
            let due = start + Duration::from_micros(*t_us);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            let now = Instant::now();
            d.push_slice(bytes, |r| {
                if let Ok(f) = r {
                    sent.lock().unwrap()[f.header.seq as usize] = Some(now);
                }
            });
            let bytes = inj.process_raw(bytes);
            if out.write(&bytes).is_err() {
                eprintln!("endobridge-sim: the other side went away");
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(300));
        println!(
            "played the recording {} ({} chunks in {:.2} s)",
            scenario,
            chunks.len(),
            start.elapsed().as_secs_f64()
        );
        println!("latency {}", hist.lock().unwrap().summary());
        return Ok(());
    }
    let mut next_stall = if sc.faults.stall_every_s > 0.0 {
        sc.faults.stall_every_s
    } else {
        f64::INFINITY
    };
    let mut disconnects: Vec<f64> = sc.faults.disconnect_at_s.clone();
    disconnects.sort_by(|a, b| a.total_cmp(b));
    let mut stall_offset = Duration::ZERO;
    let mut last_hello = Instant::now();
    let mut total = 0usize;
    let mut held_back = 0usize;
    let mut t = 0.0f64;
    let end_s = sc.duration_s();
    let mut announced_rate = 0u32;
    while t <= end_s + 1e-9 {
        use std::sync::atomic::Ordering::Relaxed;
        // §4.1: Hello again on a HelloRequest, and every second until a HelloAck
        if device.hello_wanted.swap(false, Relaxed)
            || (!device.acked.load(Relaxed) && last_hello.elapsed() >= Duration::from_secs(1))
        {
            let hello = signer.hello(&device);
            let n = signer.encode(seq.next(), (t * 1e6) as u64, &hello, &mut buf)?;
            if out.write(&buf[..n]).is_err() {
                eprintln!("endobridge-sim: the other side went away at {t:.3} s");
                break;
            }
            last_hello = Instant::now();
        }
        // §4.6: each TimePing answered with the device's clock at receipt and at send (the
        // device clock is the samples' time_us: scenario time, stalls excluded)
        let pings: Vec<(u64, Instant)> = std::mem::take(&mut *device.pings.lock().unwrap());
        for (host_t0_us, rx) in pings {
            let device_us = |at: Instant| {
                at.saturating_duration_since(start + stall_offset)
                    .as_micros() as u64
            };
            let m = Message::TimePong(TimePong {
                host_t0_us,
                device_rx_us: device_us(rx),
                device_tx_us: device_us(Instant::now()),
            });
            // signed: only within a session (a ping comes after the HelloAck)
            if let Ok(n) = signer.encode(seq.next(), device_us(Instant::now()), &m, &mut buf) {
                let _ = out.write(&buf[..n]);
            }
        }
        // §4.2: the rate HelloAck asked for (never above what this device announced)
        let asked = device.rate_hz.load(Relaxed);
        let rate = if asked > 0 {
            asked.min(4000)
        } else {
            sc.rate_hz
        };
        if asked > 0 && asked != announced_rate && asked != sc.rate_hz {
            eprintln!("endobridge-sim: the host asks for {asked} samples/s");
        }
        announced_rate = asked;
        let period = 1.0 / rate.max(1) as f64;
        total += 1;
        if t >= next_stall {
            inj.counters.stalls += 1;
            std::thread::sleep(Duration::from_millis(sc.faults.stall_ms));
            stall_offset += Duration::from_millis(sc.faults.stall_ms);
            next_stall += sc.faults.stall_every_s;
        }
        if disconnects.first().is_some_and(|d| t >= *d) {
            disconnects.remove(0);
            inj.counters.disconnects += 1;
            if let Out::Pty { link, .. } = &out {
                let link = link.clone();
                // unplug: stop the reader so that every fd of the master closes
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                drop(std::mem::replace(
                    &mut out,
                    Out::Udp(std::net::UdpSocket::bind("127.0.0.1:0")?),
                ));
                std::thread::sleep(Duration::from_millis(sc.faults.reconnect_ms));
                stall_offset += Duration::from_millis(sc.faults.reconnect_ms);
                out = open_pty(link)?;
                await_host(&out, wait_limit);
                stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
                device
                    .acked
                    .store(false, std::sync::atomic::Ordering::Relaxed);
                read_answers(&out, &stop)?;
                let hello = signer.hello(&device);
                let n = signer.encode(seq.next(), (t * 1e6) as u64, &hello, &mut buf)?;
                out.write(&buf[..n])?;
                last_hello = Instant::now();
            }
        }
        // absolute schedule: no drift however long a write took
        let due = start + stall_offset + Duration::from_secs_f64(t);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        // SPEC.md §9.3: a keyed device sends only Hellos until a HelloAck gives it a session
        if !signer.session_ready(&device) {
            held_back += 1;
            t += period;
            continue;
        }
        let s = seq.next();
        let n = signer.encode(
            s,
            (t * 1e6) as u64,
            &Message::RigSample(sc.sample_at(t)),
            &mut buf,
        )?;
        let bytes = inj.process(&buf[..n]);
        sent.lock().unwrap()[s as usize] = Some(Instant::now());
        if out.write(&bytes).is_err() {
            eprintln!("endobridge-sim: the other side went away at {t:.3} s");
            break;
        }
        if let Some(b) = baud {
            std::thread::sleep(Duration::from_secs_f64(
                bytes.len() as f64 * 10.0 / b as f64,
            ));
        }
        t += period;
    }
    let tail = inj.flush();
    if !tail.is_empty() {
        out.write(&tail).ok();
    }
    std::thread::sleep(Duration::from_millis(300));
    let c = inj.counters;
    let asked = device.rate_hz.load(std::sync::atomic::Ordering::Relaxed);
    println!(
        "played {} ({} samples at {} Hz in {:.2} s)",
        sc.name,
        total,
        if asked > 0 {
            asked.min(4000)
        } else {
            sc.rate_hz
        },
        start.elapsed().as_secs_f64()
    );
    println!("latency {}", hist.lock().unwrap().summary());
    if sc.faults.any() {
        println!(
            "faults  bit flips {}, dropped bytes {}, garbage bursts {}, duplicates {}, reorders {}, wrong versions {}, stalls {}, disconnects {}",
            c.bit_flips,
            c.dropped_bytes,
            c.garbage_bursts,
            c.duplicates,
            c.reorders,
            c.wrong_versions,
            c.stalls,
            c.disconnects
        );
    }
    let refused = device.auth_refused.load(SeqCst);
    if signer.auth.is_some() || refused > 0 {
        println!(
            "auth    {refused} frames from the host refused for authentication, {held_back} samples held back until a HelloAck{}",
            if signer.auth.is_some() {
                ""
            } else {
                " (the host signs: give this simulator its key with --key-file)"
            }
        );
    }
    for e in errors.lock().unwrap().iter().take(3) {
        println!("host said: {e}");
    }
    if let Out::Pty { link: Some(l), .. } = &out {
        let _ = std::fs::remove_file(l);
    }
    Ok(())
}
