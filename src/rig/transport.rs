//! Transports behind one trait, and the async link runner that ties a transport, the
//! protocol decoder and the [`Supervisor`] together with reconnection.
//!
//! - [`SerialTransport`]: tokio-serial, any baud, opened exclusive; the tests open a real
//!   pseudo-terminal by its path with the same code that opens /dev/ttyUSB0.
//! - [`UdpTransport`]: one datagram per wire frame, for the haptics team's tools and tests.
//!
//! CAN and HID carry frame bodies in their own units; see [`super::can`] and [`super::hid`].
//!
//! With a key ([`LinkConfig::auth`], SPEC.md §9) [`LinkCore`] verifies every frame in its
//! decoder before the supervisor or the haptic callback sees it, signs every frame it sends,
//! and runs the host's half of the handshake: a session nonce per Hello, ended on disconnect.

use super::link::{Backoff, LinkConfig, LinkCounters, Supervisor};
use crate::session::{Event, RecorderHandle};
use endobridge_protocol::{
    Decoder, Frame, Hello, LinkAuth, MAX_FRAME, Message, Sequence, Side, encode,
};
use endobridge_stats::LatencyHistogram;
use std::io;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A byte stream or datagram link to a rig.
#[allow(async_fn_in_trait)]
pub trait Transport {
    /// Read what has arrived (at least one byte); `Ok(0)` means the device went away.
    async fn read(&mut self, buf: &mut [u8]) -> io::Result<usize>;
    /// Write one whole wire frame.
    async fn write_frame(&mut self, frame: &[u8]) -> io::Result<()>;
    /// For log lines: `/dev/ttyUSB0 @ 921600`, `udp 127.0.0.1:9000`.
    fn describe(&self) -> String;
    /// Bytes that have arrived and wait to be read (0 where the transport cannot tell): the
    /// runner looks before it declares a link stale, so that a daemon that was not scheduled
    /// for a while does not blame the device.
    fn pending(&self) -> usize {
        0
    }
    /// Bytes that had arrived before this transport was opened (a rig that streamed while
    /// nobody listened), thrown away by the open itself: answered, they would replay old
    /// poses as if they were now.
    fn stale_input_dropped(&self) -> usize {
        0
    }
}

/// FIONREAD on a descriptor: bytes waiting in a tty, the next datagram's size on a socket.
fn fionread(fd: std::os::fd::RawFd) -> usize {
    let mut n: libc::c_int = 0;
    // SAFETY: FIONREAD writes one c_int through the pointer, which lives on this frame
    let r = unsafe { libc::ioctl(fd, libc::FIONREAD, &mut n) };
    if r == 0 { n.max(0) as usize } else { 0 }
}

pub struct SerialTransport {
    port: tokio_serial::SerialStream,
    name: String,
    stale_input: usize,
}

impl SerialTransport {
    /// Open a serial device (8N1, no flow control) for exclusive use.
    pub fn open(path: &str, baud: u32) -> io::Result<Self> {
        use tokio_serial::SerialPortBuilderExt;
        let mut port = tokio_serial::new(path, baud)
            .data_bits(tokio_serial::DataBits::Eight)
            .parity(tokio_serial::Parity::None)
            .stop_bits(tokio_serial::StopBits::One)
            .flow_control(tokio_serial::FlowControl::None)
            .open_native_async()
            .map_err(|e| io::Error::other(format!("{path}: {e}")))?;
        port.set_exclusive(true)
            .map_err(|e| io::Error::other(format!("{path}: cannot open exclusively: {e}")))?;
        // what waits in the driver's buffer was sent before anyone listened: dropped here, at
        // once, so that everything read from this port arrived after the open (SPEC.md §8.1)
        use std::os::fd::AsRawFd;
        let fd = port.as_raw_fd();
        let stale_input = fionread(fd);
        // SAFETY: tcflush on the descriptor this port owns; TCIFLUSH drops received, unread
        // bytes (the line discipline's and the driver's buffers)
        unsafe { libc::tcflush(fd, libc::TCIFLUSH) };
        Ok(Self {
            port,
            name: format!("{path} @ {baud}"),
            stale_input,
        })
    }
}

impl Transport for SerialTransport {
    async fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self.port.read(buf).await {
            // a pty whose other side closed, or a USB adapter pulled out
            Err(e)
                if matches!(e.kind(), io::ErrorKind::BrokenPipe) || e.raw_os_error() == Some(5) =>
            {
                Ok(0)
            }
            r => r,
        }
    }
    async fn write_frame(&mut self, frame: &[u8]) -> io::Result<()> {
        self.port.write_all(frame).await
    }
    fn describe(&self) -> String {
        self.name.clone()
    }
    fn pending(&self) -> usize {
        use std::os::fd::AsRawFd;
        fionread(self.port.as_raw_fd())
    }
    fn stale_input_dropped(&self) -> usize {
        self.stale_input
    }
}

pub struct UdpTransport {
    socket: tokio::net::UdpSocket,
    peer: std::net::SocketAddr,
}

impl UdpTransport {
    /// Bind `local` and talk to `peer` (loopback for tools and tests).
    pub async fn connect(
        local: std::net::SocketAddr,
        peer: std::net::SocketAddr,
    ) -> io::Result<Self> {
        let socket = tokio::net::UdpSocket::bind(local).await?;
        socket.connect(peer).await?;
        Ok(Self { socket, peer })
    }
    pub fn local_addr(&self) -> io::Result<std::net::SocketAddr> {
        self.socket.local_addr()
    }
}

impl Transport for UdpTransport {
    async fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            match self.socket.recv(buf).await {
                // nobody listening on the other side yet: not a disconnect for UDP
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                r => return r,
            }
        }
    }
    async fn write_frame(&mut self, frame: &[u8]) -> io::Result<()> {
        match self.socket.send(frame).await {
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
            r => r.map(|_| ()),
        }
    }
    fn describe(&self) -> String {
        format!("udp {}", self.peer)
    }
    fn pending(&self) -> usize {
        use std::os::fd::AsRawFd;
        fionread(self.socket.as_raw_fd())
    }
}

/// What the runner gives the haptic path for each valid frame.
pub struct FrameContext<'a> {
    pub frame: &'a Frame,
    /// Host time of receipt, µs since the runner started.
    pub now_us: u64,
    /// False while the link is not up (handshake pending, stale): command zero force.
    pub force_allowed: bool,
    /// Changes whenever the link went stale or was lost: the force must ramp in again.
    pub epoch: u64,
}

/// How long a write may wait for the device before the link counts as lost.
pub const WRITE_TIMEOUT: Duration = Duration::from_millis(100);

/// What a link run measured.
#[derive(Clone, Debug, Default)]
pub struct LinkReport {
    pub counters: LinkCounters,
    /// Host-side added latency per answered frame: from the read that completed the frame
    /// returning to the answer's write starting, µs.
    pub host_latency: LatencyHistogram,
    /// TimePing → TimePong round trips, µs (the device's clock against the host's).
    pub time_round_trip: LatencyHistogram,
    /// The newest clock offset, device − host, µs.
    pub clock_offset_us: Option<i64>,
}

/// The synchronous heart of a link: bytes in, replies out, at a given host time. The async
/// runner drives it with the wall clock, replay with the recording's clock, so both run the
/// same decoder, supervisor and haptic callback.
pub struct LinkCore {
    pub decoder: Decoder,
    pub supervisor: Supervisor,
    pub host_latency: LatencyHistogram,
    /// TimePing → TimePong round trips (SPEC.md §4.6), µs.
    pub time_round_trip: LatencyHistogram,
    /// The newest clock offset, device − host, µs: `device_us − offset` is host time.
    pub clock_offset_us: Option<i64>,
    seq: Sequence,
    recorder: Option<RecorderHandle>,
    /// The last Contact sent: the unsolicited ones repeat its depth, normal and contact bit.
    last_contact: Option<endobridge_protocol::Contact>,
    last_tx_us: Option<u64>,
    time_ping: super::link::Every,
    counters_every: super::link::Every,
    replies: Vec<Message>,
    /// What the recorder is handed is cut from this buffer: a view, not a new allocation
    /// (a new block only when the recorder still holds the whole of the last one).
    arena: bytes::BytesMut,
}

/// The recorder's byte arena grows in blocks of this size.
const ARENA_BLOCK: usize = 64 * 1024;

/// The host sends a TimePing this often after the handshake, and a Heartbeat when it has
/// sent nothing else for `HEARTBEAT_US` (SPEC.md §4.5, §4.6).
pub const TIME_PING_US: u64 = 1_000_000;
pub const HEARTBEAT_US: u64 = 100_000;
/// The link's counters are recorded this often (`/rig/link`).
pub const COUNTERS_US: u64 = 1_000_000;

impl LinkCore {
    pub fn new(config: LinkConfig, recorder: Option<RecorderHandle>) -> Self {
        let mut decoder = Decoder::new();
        decoder.set_auth(config.auth.clone().map(|k| LinkAuth::new(k, Side::Host)));
        Self {
            decoder,
            supervisor: Supervisor::new(config),
            host_latency: LatencyHistogram::default(),
            time_round_trip: LatencyHistogram::default(),
            clock_offset_us: None,
            seq: Sequence::default(),
            recorder,
            last_contact: None,
            last_tx_us: None,
            time_ping: Default::default(),
            counters_every: Default::default(),
            replies: Vec::with_capacity(4),
            arena: bytes::BytesMut::new(),
        }
    }

    /// `bytes` as a view into the arena, for the recorder.
    fn own(&mut self, bytes: &[u8]) -> bytes::Bytes {
        if self.arena.capacity() - self.arena.len() < bytes.len() {
            self.arena.reserve(ARENA_BLOCK.max(bytes.len()));
        }
        self.arena.extend_from_slice(bytes);
        self.arena.split().freeze()
    }

    /// Encode `m` at host time `t_us` into `out` (signed on a keyed link), and record it.
    /// A frame that cannot be signed yet (no session) is not sent and takes no sequence number.
    fn emit(&mut self, t_us: u64, m: &Message, out: &mut [u8; MAX_FRAME]) -> Option<usize> {
        let mut seq = self.seq;
        let k = match self.decoder.auth() {
            Some(a) => {
                // SPEC.md §9.4: the device accepts a signed frame only if its time is after
                // the one before; two replies in the same microsecond must not collide
                let t = match self.last_tx_us {
                    Some(last) if t_us <= last => last + 1,
                    _ => t_us,
                };
                let k = a.encode(seq.next(), t, m, out).ok()?;
                self.last_tx_us = Some(t);
                k
            }
            None => {
                let k = encode(seq.next(), t_us, m, out).ok()?;
                self.last_tx_us = Some(t_us);
                k
            }
        };
        self.seq = seq;
        if self.recorder.is_some() {
            let bytes = self.own(&out[..k]);
            if let Some(r) = &self.recorder {
                r.record(Event::Tx {
                    host_us: t_us,
                    bytes,
                });
            }
        }
        Some(k)
    }

    /// Advance time without bytes. When the link turns stale this returns a zero-force
    /// `Contact` to send at once: the motors must not hold their last push while no sample
    /// arrives to compute a new one.
    pub fn tick(&mut self, now_us: u64) -> Option<Vec<u8>> {
        let log = self.supervisor.tick(now_us)?;
        tracing::warn!(
            stale_after_ms = self.supervisor.config.stale_after_us / 1000,
            last_seq = self.supervisor.last_seq(),
            "{log}"
        );
        self.zero_force_frame(now_us)
    }

    /// What the host sends on its own once the handshake is done (live links only): a
    /// TimePing every second, and a Heartbeat after 100 ms with nothing else sent.
    pub fn housekeeping(&mut self, now_us: u64, mut send: impl FnMut(&[u8]) -> bool) {
        if self.supervisor.device.is_none()
            || self.supervisor.state == super::link::LinkState::WaitingForHello
        {
            return;
        }
        let mut out = [0u8; MAX_FRAME];
        let m = if self.time_ping.ready(now_us, TIME_PING_US) {
            Message::TimePing(endobridge_protocol::TimePing { host_t0_us: now_us })
        } else if self
            .last_tx_us
            .is_none_or(|t| now_us.saturating_sub(t) >= HEARTBEAT_US)
        {
            Message::Heartbeat(endobridge_protocol::Heartbeat {
                uptime_ms: (now_us / 1000) as u32,
            })
        } else {
            return;
        };
        if let Some(k) = self.emit(now_us, &m, &mut out) {
            send(&out[..k]);
        }
    }

    /// The link's counters when [`COUNTERS_US`] has passed since they were last taken: what
    /// the recording's `/rig/link` holds ([`Self::record_counters`]) and a replay reports.
    pub fn counters_due(&mut self, now_us: u64) -> Option<super::link::LinkCounters> {
        self.counters_every
            .ready(now_us, COUNTERS_US)
            .then_some(self.supervisor.counters)
    }

    /// The link's counters to the recording (`/rig/link`), at most every [`COUNTERS_US`].
    pub fn record_counters(&mut self, now_us: u64) {
        if let Some(c) = self.counters_due(now_us)
            && let Some(r) = &self.recorder
        {
            r.record(Event::Link {
                host_us: now_us,
                json: c.to_json(),
            });
        }
    }

    /// Zero force, inhibited, answering the last sample with the last answer's depth, normal
    /// and contact bit (SPEC.md §4.4): for a link gone stale and for the last word before the
    /// host stops.
    pub fn zero_force_frame(&mut self, now_us: u64) -> Option<Vec<u8>> {
        self.supervisor.device?;
        // the last answered sample's number (SPEC.md §4.4), not the last frame's: a
        // Heartbeat or TimePong since then is no sample (0 when none was answered yet)
        let last = self.last_contact.unwrap_or_default();
        let m = Message::Contact(endobridge_protocol::Contact {
            answers_seq: last.answers_seq,
            flags: (last.flags & endobridge_protocol::contact_flags::IN_CONTACT)
                | endobridge_protocol::contact_flags::FORCE_INHIBITED,
            force_mn: 0,
            ..last
        });
        let mut out = [0u8; MAX_FRAME];
        let k = self.emit(now_us, &m, &mut out)?;
        Some(out[..k].to_vec())
    }

    /// The device went away: a new decoder, and the handshake again (on a keyed link the
    /// session ends: only a new Hello's handshake brings one).
    pub fn reset(&mut self) {
        let auth = self.decoder.auth().cloned().map(|mut a| {
            a.end_session();
            a
        });
        self.decoder = Decoder::new();
        self.decoder.set_auth(auth);
        self.supervisor.on_disconnect();
        // a new connection answers nothing of the old one
        self.last_contact = None;
    }

    /// The host's half of a keyed handshake (SPEC.md §9.3), for a verified Hello: the
    /// HelloAck is signed with its `hello_nonce` and carries the session nonce returned here.
    /// A repeat of the Hello of the current session (its HelloAck lost or crossed) keeps that
    /// session and its replay guard: were the guard reset, a replayed Hello would let recorded
    /// frames of this session through again. Any other Hello starts a new session with a
    /// fresh random nonce (never 0). None on a link without a key.
    fn session_for_hello(&mut self, h: &Hello) -> Option<u64> {
        let a = self.decoder.auth_mut()?;
        if let Some(n) = a.session_nonce()
            && a.hello_nonce() == h.hello_nonce
        {
            return Some(n);
        }
        let n = loop {
            // ThreadRng: a CSPRNG seeded from the OS
            let n = rand::random::<u64>();
            if n != 0 {
                break n;
            }
        };
        a.set_hello_nonce(h.hello_nonce);
        a.start_session(n);
        Some(n)
    }

    /// The session nonce of a keyed link (None: no key, or no handshake yet).
    pub fn session_nonce(&self) -> Option<u64> {
        self.decoder.auth().and_then(|a| a.session_nonce())
    }

    /// Feed received bytes; every reply (handshake, version error, the callback's answer) is
    /// encoded and handed to `send` at once, in order. `now_us` is the host time of receipt and
    /// `clock` gives the time when a reply is sent (the wall clock live, `now_us` in replay).
    pub fn on_bytes<H>(
        &mut self,
        now_us: u64,
        bytes: &[u8],
        on_frame: &mut H,
        clock: &dyn Fn() -> u64,
        mut send: impl FnMut(&[u8]) -> bool,
    ) where
        H: FnMut(FrameContext) -> Option<Message>,
    {
        if self.recorder.is_some() {
            let owned = self.own(bytes);
            if let Some(r) = &self.recorder {
                r.record(Event::Rx {
                    host_us: now_us,
                    bytes: owned,
                });
            }
        }
        let mut out = [0u8; MAX_FRAME];
        let mut replies = std::mem::take(&mut self.replies);
        for &b in bytes {
            let Some(result) = self.decoder.push(b) else {
                continue;
            };
            replies.clear();
            match result {
                Ok(frame) => {
                    let session = match &frame.message {
                        Message::Hello(h) => self.session_for_hello(h),
                        _ => None,
                    };
                    let mut reaction = self.supervisor.on_frame(now_us, &frame);
                    if let (Some(n), Some(Message::HelloAck(a))) = (session, &mut reaction.reply) {
                        a.session_nonce = n;
                    }
                    if let Some(l) = reaction.log {
                        tracing::info!(seq = frame.header.seq, "{l}");
                    }
                    replies.extend(reaction.reply);
                    if let Message::TimePong(p) = frame.message {
                        let (offset, rtt) = p.offset_and_round_trip(now_us);
                        if rtt >= 0 && p.host_t0_us <= now_us {
                            self.time_round_trip.record(rtt as u64);
                            self.clock_offset_us = Some(offset);
                            if let Some(r) = &self.recorder {
                                r.record(Event::Clock {
                                    host_us: now_us,
                                    offset_us: offset,
                                    round_trip_us: rtt as u64,
                                });
                            }
                        }
                    }
                    if !reaction.discard {
                        if let (Some(r), Message::RigSample(s)) = (&self.recorder, frame.message) {
                            r.record(Event::Sample {
                                host_us: now_us,
                                device_us: frame.header.time_us,
                                seq: frame.header.seq,
                                sample: s,
                            });
                        }
                        let force_allowed = self.supervisor.force_allowed(now_us);
                        let c = &self.supervisor.counters;
                        replies.extend(on_frame(FrameContext {
                            frame: &frame,
                            now_us,
                            force_allowed,
                            epoch: c.stale_events + c.reconnects,
                        }));
                    }
                }
                Err(e) => {
                    let reaction = self.supervisor.on_error(now_us, &e);
                    if let Some(l) = reaction.log {
                        tracing::warn!("{l}");
                    }
                    replies.extend(reaction.reply);
                }
            }
            for m in &replies {
                let t = clock();
                let Some(k) = self.emit(t, m, &mut out) else {
                    continue;
                };
                if let Message::Contact(c) = m {
                    self.last_contact = Some(*c);
                    self.host_latency.record(t.saturating_sub(now_us));
                    if let Some(r) = &self.recorder {
                        r.record(Event::Contact {
                            host_us: t,
                            contact: *c,
                        });
                    }
                }
                if !send(&out[..k]) {
                    self.replies = replies;
                    return;
                }
            }
        }
        self.replies = replies;
    }
}

/// What a running link shows the rest of the service (the watchdog, STATUS= lines, metrics on
/// SIGUSR1) without taking anything from the haptic path: atomics, and a snapshot of the
/// counters refreshed a few times a second.
#[derive(Default)]
pub struct LinkProbe {
    /// Turns of the runner's loop: advances at least every 5 ms while the rig task lives.
    pub ticks: std::sync::atomic::AtomicU64,
    /// The link is up (handshake done, not stale).
    pub up: std::sync::atomic::AtomicBool,
    /// Time spent connected but not up (stale or waiting for the handshake), µs.
    pub stale_us: std::sync::atomic::AtomicU64,
    pub snapshot: std::sync::Mutex<LinkReport>,
    /// Where the link is (or is trying to be), for people.
    pub describe: std::sync::Mutex<String>,
}

impl LinkProbe {
    fn publish(&self, core: &LinkCore) {
        if let Ok(mut s) = self.snapshot.try_lock() {
            s.counters = core.supervisor.counters;
            s.host_latency = core.host_latency.clone();
            s.time_round_trip = core.time_round_trip.clone();
            s.clock_offset_us = core.clock_offset_us;
        }
    }
}

/// How a link opens its transport, again after each loss: a closure that returns the opening
/// (`|| async { SerialTransport::open(..) }`).
pub trait Opener<T>: FnMut() -> Self::Opening {
    type Opening: std::future::Future<Output = io::Result<T>>;
}

impl<T, O, Fut> Opener<T> for O
where
    O: FnMut() -> Fut,
    Fut: std::future::Future<Output = io::Result<T>>,
{
    type Opening = Fut;
}

/// Runs a link until `shutdown` turns true: opens the transport (retrying with capped
/// exponential backoff), decodes, supervises, answers the handshake and version errors, and
/// hands every valid frame to `on_frame`, whose reply is encoded and written at once.
/// Everything it sees and sends goes to `recorder` when one is given. Returns what it measured.
pub async fn run_link<T: Transport>(
    open: impl Opener<T>,
    config: LinkConfig,
    backoff: Backoff,
    on_frame: impl FnMut(FrameContext) -> Option<Message>,
    shutdown: tokio::sync::watch::Receiver<bool>,
    recorder: Option<RecorderHandle>,
) -> LinkReport {
    let probe = std::sync::Arc::new(LinkProbe::default());
    run_link_probed(
        open, config, backoff, on_frame, shutdown, recorder, probe, None,
    )
    .await
}

/// Where a device node may appear: the backoff is cut short when it does.
#[derive(Clone, Debug)]
pub struct PathWatch {
    path: std::path::PathBuf,
    seen: Option<(u64, u64)>,
}

impl PathWatch {
    pub fn new(path: impl Into<std::path::PathBuf>) -> Self {
        let path = path.into();
        let seen = Self::identity(&path);
        Self { path, seen }
    }
    fn identity(path: &std::path::Path) -> Option<(u64, u64)> {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
    }
    /// Remember what is there now (after a failed open).
    pub fn mark(&mut self) {
        self.seen = Self::identity(&self.path);
    }
    /// True when a node appeared, or another one replaced it, since [`Self::mark`].
    pub fn changed(&mut self) -> bool {
        let now = Self::identity(&self.path);
        let changed = now.is_some() && now != self.seen;
        self.seen = now;
        changed
    }
}

/// One turn of the runner's loop.
enum Turn {
    Read(io::Result<usize>),
    Tick,
    Stop,
}

/// A write queue reused for every sample: no allocation per frame after warm-up.
#[derive(Default)]
struct TxQueue {
    bytes: Vec<u8>,
    ends: Vec<usize>,
}

impl TxQueue {
    fn clear(&mut self) {
        self.bytes.clear();
        self.ends.clear();
    }
    fn push(&mut self, frame: &[u8]) -> bool {
        self.bytes.extend_from_slice(frame);
        self.ends.push(self.bytes.len());
        true
    }
    fn frames(&self) -> impl Iterator<Item = &[u8]> {
        let mut start = 0;
        self.ends.iter().map(move |&e| {
            let f = &self.bytes[start..e];
            start = e;
            f
        })
    }
}

/// Write what the queue holds; false when the device stopped taking bytes.
async fn flush<T: Transport>(t: &mut T, q: &TxQueue) -> bool {
    for w in q.frames() {
        if !matches!(
            tokio::time::timeout(WRITE_TIMEOUT, t.write_frame(w)).await,
            Ok(Ok(()))
        ) {
            return false;
        }
    }
    true
}

/// [`run_link`] that also keeps `probe` current; on shutdown the device is told zero force.
/// `watch` names the device node of a serial rig: while the runner waits to reconnect, a node
/// that appears there is opened at once instead of after the backoff.
#[allow(clippy::too_many_arguments)]
pub async fn run_link_probed<T: Transport>(
    mut open: impl Opener<T>,
    config: LinkConfig,
    mut backoff: Backoff,
    mut on_frame: impl FnMut(FrameContext) -> Option<Message>,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
    recorder: Option<RecorderHandle>,
    probe: std::sync::Arc<LinkProbe>,
    mut watch: Option<PathWatch>,
) -> LinkReport {
    use std::sync::atomic::Ordering::Relaxed;
    let start = Instant::now();
    let now_us = move || start.elapsed().as_micros() as u64;
    let keep_file = config.handshake_file.clone();
    let mut core = LinkCore::new(config, recorder);
    core.supervisor
        .set_boot_base(super::keep::boottime_us().saturating_sub(now_us()));
    // what an earlier run kept of its handshake (SPEC.md §8.5): offered, taken once
    let mut keeper = keep_file.map(|path| {
        match super::keep::take(&path) {
            Ok(Some(saved)) => {
                tracing::info!(
                    "rig {:#010x} on {}: a handshake kept by the last run; resumed if the rig's \
                     frames prove the same session",
                    saved.device_id,
                    saved.transport
                );
                core.supervisor.offer_resume(saved);
            }
            Ok(None) => {}
            Err(e) => {
                tracing::warn!("{e}");
                core.supervisor.counters.resume_refused += 1;
            }
        }
        super::keep::Keeper::start(path)
    });
    let mut first = true;
    let mut last_publish = 0u64;
    let mut queue = TxQueue::default();
    'outer: while !*shutdown.borrow() {
        if !first {
            let delay = backoff.next_delay_ms();
            let until = tokio::time::Instant::now() + Duration::from_millis(delay);
            if let Some(w) = watch.as_mut() {
                w.mark();
            }
            // keep ticking while waiting: a rig that is away is not a hung daemon; and a
            // device node that appears ends the wait (a replugged rig is back within ms)
            loop {
                tokio::select! {
                    _ = tokio::time::sleep_until(until) => break,
                    _ = tokio::time::sleep(Duration::from_millis(5)) => {
                        probe.ticks.fetch_add(1, Relaxed);
                        if watch.as_mut().is_some_and(|w| w.changed()) {
                            tracing::info!("the rig's device node appeared: opening it now");
                            break;
                        }
                    }
                    _ = shutdown.changed() => break 'outer,
                }
            }
        }
        first = false;
        probe.up.store(false, Relaxed);
        let mut t = match open().await {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!(error = %e, "rig link: cannot open: {e}; retrying");
                if let Ok(mut d) = probe.describe.lock() {
                    *d = format!("waiting for the rig ({e})");
                }
                continue;
            }
        };
        backoff.reset();
        tracing::info!(link = %t.describe(), "rig link open on {}", t.describe());
        core.supervisor.set_transport(&t.describe());
        // bytes sent while nobody listened are old poses: never answered as if now
        let stale = t.stale_input_dropped();
        if stale > 0 {
            core.supervisor.counters.stale_input_bytes += stale as u64;
            tracing::info!(
                bytes = stale,
                "rig link on {}: {stale} bytes that waited from before the open thrown away",
                t.describe()
            );
        }
        if let Ok(mut d) = probe.describe.lock() {
            *d = t.describe();
        }
        let mut buf = [0u8; 4096];
        let mut last_tick = now_us();
        // when the runner first saw bytes waiting at a moment the link was due to turn stale
        let mut deferred_since: Option<u64> = None;
        loop {
            let now = now_us();
            probe.ticks.fetch_add(1, Relaxed);
            let up = core.supervisor.state == super::link::LinkState::Up;
            probe.up.store(up, Relaxed);
            if !up {
                probe
                    .stale_us
                    .fetch_add(now.saturating_sub(last_tick), Relaxed);
            }
            last_tick = now;
            if now.saturating_sub(last_publish) > 200_000 {
                probe.publish(&core);
                last_publish = now;
                if let (Some(k), Some(s)) = (keeper.as_mut(), core.supervisor.saved()) {
                    k.offer(s, now);
                }
            }
            // bytes first: a late wake-up must read what waits before it judges the device
            let mut turn = tokio::select! {
                biased;
                _ = shutdown.changed() => Turn::Stop,
                r = t.read(&mut buf) => Turn::Read(r),
                _ = tokio::time::sleep(Duration::from_millis(5)) => Turn::Tick,
            };
            if matches!(turn, Turn::Tick) && core.supervisor.stale_due(now_us()) && t.pending() > 0
            {
                // the device spoke; this task was late. Read it (a bounded number of times:
                // bytes that never make a valid frame do not keep a link up)
                let since = *deferred_since.get_or_insert(now_us());
                if now_us().saturating_sub(since) < core.supervisor.config.stale_after_us
                    && let Ok(r) =
                        tokio::time::timeout(Duration::from_millis(1), t.read(&mut buf)).await
                {
                    turn = Turn::Read(r);
                }
            }
            match turn {
                Turn::Read(r) => {
                    let n = match r {
                        Ok(0) | Err(_) => {
                            tracing::warn!(link = %t.describe(), "rig link on {} lost; reconnecting", t.describe());
                            core.reset();
                            break;
                        }
                        Ok(n) => n,
                    };
                    deferred_since = None;
                    queue.clear();
                    core.on_bytes(now_us(), &buf[..n], &mut on_frame, &now_us, |w| {
                        queue.push(w)
                    });
                    // a TimePing every second while the rig streams, too (the tick branch
                    // runs only when nothing arrived for 5 ms)
                    core.housekeeping(now_us(), |w| queue.push(w));
                    // a device that stops taking bytes must not stall the haptic path: after
                    // WRITE_TIMEOUT the link counts as lost
                    if !flush(&mut t, &queue).await {
                        tracing::warn!(link = %t.describe(), "rig link on {}: the device stopped taking bytes; reconnecting", t.describe());
                        core.reset();
                        break;
                    }
                    // after the answer is on its way
                    core.record_counters(now_us());
                }
                Turn::Tick => {
                    let now = now_us();
                    queue.clear();
                    if let Some(w) = core.tick(now) {
                        queue.push(&w);
                    }
                    core.housekeeping(now, |w| queue.push(w));
                    let _ = flush(&mut t, &queue).await;
                    core.record_counters(now);
                }
                Turn::Stop => {
                    if let Some(w) = core.zero_force_frame(now_us()) {
                        let _ = tokio::time::timeout(WRITE_TIMEOUT, t.write_frame(&w)).await;
                        tracing::info!(link = %t.describe(), "rig link on {}: zero force commanded; closing", t.describe());
                    }
                    break 'outer;
                }
            }
        }
    }
    probe.up.store(false, Relaxed);
    probe.publish(&core);
    if let Some(k) = keeper {
        // the newest sample's pair, for the next run; a link that never came up keeps
        // nothing (and an offered handshake not taken is not handed on)
        k.finish(core.supervisor.saved());
    }
    LinkReport {
        counters: core.supervisor.counters,
        host_latency: core.host_latency,
        time_round_trip: core.time_round_trip,
        clock_offset_us: core.clock_offset_us,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use endobridge_protocol::{Contact, RigSample, SigningKey};

    const KEY: [u8; 32] = [3; 32];

    fn keyed_core() -> LinkCore {
        LinkCore::new(
            LinkConfig {
                auth: Some(SigningKey::from_bytes(KEY)),
                ..LinkConfig::default()
            },
            None,
        )
    }

    fn device() -> LinkAuth {
        LinkAuth::new(SigningKey::from_bytes(KEY), Side::Device)
    }

    fn hello(nonce: u64) -> Message {
        Message::Hello(Hello {
            device_id: 1,
            firmware_version: 0x010000,
            capabilities: 0,
            max_rate_hz: 1000,
            hello_nonce: nonce,
        })
    }

    fn signed(a: &LinkAuth, seq: u16, time_us: u64, m: &Message) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = a.encode(seq, time_us, m, &mut out).unwrap();
        out[..n].to_vec()
    }

    /// Feed `bytes` at `now_us` (replies sent at that same time, as in replay) and decode the
    /// replies with `dev` (which checks them as the device would).
    fn feed(core: &mut LinkCore, now_us: u64, bytes: &[u8], dev: &mut LinkAuth) -> Vec<Message> {
        let mut on_frame = |ctx: FrameContext| match ctx.frame.message {
            Message::RigSample(_) => Some(Message::Contact(Contact {
                answers_seq: ctx.frame.header.seq,
                ..Default::default()
            })),
            _ => None,
        };
        let mut sent = Vec::new();
        core.on_bytes(now_us, bytes, &mut on_frame, &|| now_us, |w| {
            sent.push(w.to_vec());
            true
        });
        let mut dec = Decoder::new();
        dec.set_auth(Some(dev.clone()));
        let mut out = Vec::new();
        for w in &sent {
            dec.push_slice(w, |r| {
                out.push(r.expect("every host frame verifies").message)
            });
        }
        *dev = dec.auth().cloned().unwrap();
        out
    }

    /// The session a signed Hello (its seq, time and hello_nonce) opens at `now_us`.
    fn hello_session(
        core: &mut LinkCore,
        now_us: u64,
        dev: &mut LinkAuth,
        (seq, time_us, nonce): (u16, u64, u64),
    ) -> u64 {
        let h = signed(dev, seq, time_us, &hello(nonce));
        session_of(&feed(core, now_us, &h, dev))
    }

    fn session_of(replies: &[Message]) -> u64 {
        match replies {
            [Message::HelloAck(a)] => a.session_nonce,
            r => panic!("one HelloAck: {r:?}"),
        }
    }

    #[test]
    fn a_keyed_core_runs_the_hosts_half_of_the_handshake_and_signs_every_answer() {
        let mut core = keyed_core();
        let mut dev = device();
        dev.set_hello_nonce(11);
        let s1 = hello_session(&mut core, 10, &mut dev, (0, 1, 11));
        assert_ne!(s1, 0);
        assert_eq!(core.session_nonce(), Some(s1));
        // the same Hello again (its HelloAck lost): the same session
        let again = hello_session(&mut core, 20, &mut dev, (1, 2, 11));
        assert_eq!(again, s1);
        dev.start_session(s1);
        // two samples in one read, answered within the same microsecond: both answers verify
        // (the second's time is moved on by 1 µs, or the device would take it for a replay)
        let mut two = signed(&dev, 2, 1000, &Message::RigSample(RigSample::default()));
        two.extend(signed(
            &dev,
            3,
            2000,
            &Message::RigSample(RigSample::default()),
        ));
        let r = feed(&mut core, 3000, &two, &mut dev);
        assert!(
            matches!(r[..], [Message::Contact(a), Message::Contact(b)] if a.answers_seq == 2 && b.answers_seq == 3),
            "{r:?}"
        );
        // a replayed Hello of this session keeps the session and its replay guard: the
        // samples recorded after it stay refused
        let again = hello_session(&mut core, 3500, &mut dev, (1, 2, 11));
        assert_eq!(again, s1);
        assert_eq!(
            feed(&mut core, 3600, &two, &mut dev),
            [],
            "replayed samples: no Contact"
        );
        assert_eq!(core.supervisor.counters.auth_failures, 2);
        // a new hello_nonce: a new session; a sample of the old one is refused
        dev.set_hello_nonce(12);
        let s2 = hello_session(&mut core, 4000, &mut dev, (0, 3, 12));
        assert_ne!(s2, s1);
        let old = signed(&dev, 1, 5000, &Message::RigSample(RigSample::default()));
        assert_eq!(feed(&mut core, 5000, &old, &mut dev), []);
        assert_eq!(core.supervisor.counters.auth_failures, 3);
        // disconnect: the session ends; the same Hello then gets a new one
        dev.start_session(s2);
        core.reset();
        assert_eq!(core.session_nonce(), None);
        let late = signed(&dev, 2, 6000, &Message::RigSample(RigSample::default()));
        assert_eq!(
            feed(&mut core, 6000, &late, &mut dev),
            [Message::HelloRequest],
            "no session: the device is asked for its Hello, and no Contact"
        );
        let s3 = hello_session(&mut core, 7000, &mut dev, (0, 4, 12));
        assert!(s3 != s2 && s3 != 0);
        assert_eq!(core.supervisor.counters.samples, 2);
        assert_eq!(core.supervisor.counters.auth_failures, 4);
    }

    #[test]
    fn a_core_without_a_key_refuses_signed_frames_as_unexpected() {
        let mut core = LinkCore::new(LinkConfig::default(), None);
        let mut dev = device();
        assert_eq!(
            feed(&mut core, 10, &signed(&dev, 0, 1, &hello(5)), &mut dev),
            []
        );
        let c = core.supervisor.counters;
        assert_eq!((c.auth_failures, c.auth_unexpected, c.frames), (1, 1, 0));
        assert_eq!(
            core.supervisor.device, None,
            "a signed Hello does not connect it"
        );
    }

    fn wire(seq: u16, t: u64, m: &Message) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(seq, t, m, &mut out).unwrap();
        out[..n].to_vec()
    }

    fn decode_all(frames: &[Vec<u8>]) -> Vec<Message> {
        let mut d = Decoder::new();
        let mut out = vec![];
        for f in frames {
            d.push_slice(f, |r| out.extend(r.ok().map(|f| f.message)));
        }
        out
    }

    #[test]
    fn time_pings_every_second_heartbeats_after_100_ms_and_the_pong_gives_offset_and_round_trip() {
        let mut core = LinkCore::new(LinkConfig::default(), None);
        let mut sent = vec![];
        let mut no_answer = |_: FrameContext| None;
        // nothing before the handshake
        core.housekeeping(0, |w| {
            sent.push(w.to_vec());
            true
        });
        assert!(sent.is_empty());
        core.on_bytes(
            1_000,
            &wire(0, 10, &hello(0)),
            &mut no_answer,
            &|| 1_000,
            |w| {
                sent.push(w.to_vec());
                true
            },
        );
        for t in [2_000u64, 50_000, 160_000, 1_001_000, 1_050_000] {
            core.housekeeping(t, |w| {
                sent.push(w.to_vec());
                true
            });
        }
        let kinds: Vec<u8> = decode_all(&sent).iter().map(|m| m.id()).collect();
        use endobridge_protocol::{ID_HEARTBEAT, ID_HELLO_ACK, ID_TIME_PING};
        assert_eq!(
            kinds,
            [
                ID_HELLO_ACK,
                ID_TIME_PING,
                ID_HEARTBEAT,
                ID_HEARTBEAT,
                ID_TIME_PING
            ],
            "a ping at once, a heartbeat after 100 ms of silence (twice), a ping a second later"
        );
        // the device's clock runs 5 s ahead; 300 µs each way, 40 µs inside the device
        let pong = Message::TimePong(endobridge_protocol::TimePong {
            host_t0_us: 1_050_000,
            device_rx_us: 5_050_300,
            device_tx_us: 5_050_340,
        });
        core.on_bytes(
            1_050_640,
            &wire(1, 5_050_340, &pong),
            &mut no_answer,
            &|| 0,
            |_| true,
        );
        assert_eq!(core.clock_offset_us, Some(4_000_000));
        assert_eq!(core.time_round_trip.quantile(1.0), Some(600));
    }

    #[test]
    fn the_unsolicited_zero_force_contact_repeats_the_last_depth_normal_and_contact_bit() {
        let mut core = LinkCore::new(LinkConfig::default(), None);
        let last = Contact {
            answers_seq: 1,
            flags: endobridge_protocol::contact_flags::IN_CONTACT,
            depth_um: 15_000,
            normal_q15: [-32767, 0, 0],
            force_mn: 3000,
        };
        let mut answer = |ctx: FrameContext| {
            matches!(ctx.frame.message, Message::RigSample(_)).then_some(Message::Contact(last))
        };
        let mut bytes = wire(0, 0, &hello(0));
        bytes.extend(wire(1, 1000, &Message::RigSample(RigSample::default())));
        core.on_bytes(1_000, &bytes, &mut answer, &|| 1_000, |_| true);
        let stale = core.tick(100_000).expect("stale: a zero-force Contact");
        let Message::Contact(c) = decode_all(&[stale])[0] else {
            panic!()
        };
        assert_eq!(c.force_mn, 0);
        assert_eq!(
            c.flags,
            endobridge_protocol::contact_flags::IN_CONTACT
                | endobridge_protocol::contact_flags::FORCE_INHIBITED
        );
        assert_eq!(
            (c.depth_um, c.normal_q15, c.answers_seq),
            (15_000, [-32767, 0, 0], 1)
        );
    }

    /// SPEC.md §4.4: "repeats the last answered sample's answers_seq", whatever came after it
    /// (a Heartbeat, a TimePong: frames, not samples).
    #[test]
    fn after_a_heartbeat_the_stale_contact_still_answers_the_last_sample() {
        let mut core = LinkCore::new(LinkConfig::default(), None);
        let mut answer = |ctx: FrameContext| match ctx.frame.message {
            Message::RigSample(_) => Some(Message::Contact(Contact {
                answers_seq: ctx.frame.header.seq,
                ..Default::default()
            })),
            _ => None,
        };
        let mut bytes = wire(0, 0, &hello(0));
        bytes.extend(wire(1, 1000, &Message::RigSample(RigSample::default())));
        bytes.extend(wire(2, 2000, &Message::RigSample(RigSample::default())));
        bytes.extend(wire(3, 3000, &Message::Heartbeat(Default::default())));
        core.on_bytes(3_000, &bytes, &mut answer, &|| 3_000, |_| true);
        let stale = core.tick(100_000).expect("stale: a zero-force Contact");
        let Message::Contact(c) = decode_all(&[stale])[0] else {
            panic!()
        };
        assert_eq!(
            c.answers_seq, 2,
            "the last RigSample answered, not the Heartbeat (3)"
        );
        let last = core.zero_force_frame(200_000).unwrap();
        let Message::Contact(c) = decode_all(&[last])[0] else {
            panic!()
        };
        assert_eq!(c.answers_seq, 2, "and so does the last word before closing");
    }
}
