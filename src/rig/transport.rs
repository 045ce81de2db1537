//! Transports behind one trait, and the async link runner that ties a transport, the
//! protocol decoder and the [`Supervisor`] together with reconnection.
//!
//! - [`SerialTransport`]: tokio-serial, any baud, opened exclusive; the tests open a real
//!   pseudo-terminal by its path with the same code that opens /dev/ttyUSB0.
//! - [`UdpTransport`]: one datagram per wire frame, for the haptics team's tools and tests.
//!
//! CAN and HID carry frame bodies in their own units; see [`super::can`] and [`super::hid`].

use super::link::{Backoff, LinkConfig, LinkCounters, Supervisor};
use crate::session::{Event, RecorderHandle};
use endobridge_protocol::{Decoder, Frame, MAX_FRAME, Message, Sequence, encode};
use endobridge_sim::LatencyHistogram;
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
}

pub struct SerialTransport {
    port: tokio_serial::SerialStream,
    name: String,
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
        Ok(Self {
            port,
            name: format!("{path} @ {baud}"),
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
}

/// The synchronous heart of a link: bytes in, replies out, at a given host time. The async
/// runner drives it with the wall clock, replay with the recording's clock, so both run the
/// same decoder, supervisor and haptic callback.
pub struct LinkCore {
    pub decoder: Decoder,
    pub supervisor: Supervisor,
    pub host_latency: LatencyHistogram,
    seq: Sequence,
    recorder: Option<RecorderHandle>,
}

impl LinkCore {
    pub fn new(config: LinkConfig, recorder: Option<RecorderHandle>) -> Self {
        Self {
            decoder: Decoder::new(),
            supervisor: Supervisor::new(config),
            host_latency: LatencyHistogram::default(),
            seq: Sequence::default(),
            recorder,
        }
    }

    /// Advance time without bytes. When the link turns stale this returns a zero-force
    /// `Contact` to send at once: the motors must not hold their last push while no sample
    /// arrives to compute a new one.
    pub fn tick(&mut self, now_us: u64) -> Option<Vec<u8>> {
        let log = self.supervisor.tick(now_us)?;
        tracing::warn!("{log}");
        self.zero_force_frame(now_us)
    }

    /// Zero force, inhibited, answering the last sample: for a link gone stale and for the
    /// last word before the host stops.
    pub fn zero_force_frame(&mut self, now_us: u64) -> Option<Vec<u8>> {
        self.supervisor.device?;
        let m = Message::Contact(endobridge_protocol::Contact {
            answers_seq: self.supervisor.last_seq().unwrap_or(0),
            flags: endobridge_protocol::contact_flags::FORCE_INHIBITED,
            ..Default::default()
        });
        let mut out = [0u8; MAX_FRAME];
        let k = encode(self.seq.next(), now_us, &m, &mut out).ok()?;
        if let Some(r) = &self.recorder {
            r.record(Event::Tx {
                host_us: now_us,
                bytes: out[..k].to_vec(),
            });
        }
        Some(out[..k].to_vec())
    }

    /// The device went away: a new decoder, and the handshake again.
    pub fn reset(&mut self) {
        self.decoder = Decoder::new();
        self.supervisor.on_disconnect();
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
        if let Some(r) = &self.recorder {
            r.record(Event::Rx {
                host_us: now_us,
                bytes: bytes.to_vec(),
            });
        }
        let mut out = [0u8; MAX_FRAME];
        let mut replies: Vec<Message> = Vec::with_capacity(4);
        for &b in bytes {
            let Some(result) = self.decoder.push(b) else {
                continue;
            };
            replies.clear();
            match result {
                Ok(frame) => {
                    let reaction = self.supervisor.on_frame(now_us, &frame);
                    if let Some(l) = reaction.log {
                        tracing::info!("{l}");
                    }
                    replies.extend(reaction.reply);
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
                let Ok(k) = encode(self.seq.next(), t, m, &mut out) else {
                    continue;
                };
                if let Message::Contact(c) = m {
                    self.host_latency.record(t.saturating_sub(now_us));
                    if let Some(r) = &self.recorder {
                        r.record(Event::Contact {
                            host_us: t,
                            contact: *c,
                        });
                    }
                }
                if let Some(r) = &self.recorder {
                    r.record(Event::Tx {
                        host_us: t,
                        bytes: out[..k].to_vec(),
                    });
                }
                if !send(&out[..k]) {
                    return;
                }
            }
        }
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
        }
    }
}

/// Runs a link until `shutdown` turns true: opens the transport (retrying with capped
/// exponential backoff), decodes, supervises, answers the handshake and version errors, and
/// hands every valid frame to `on_frame`, whose reply is encoded and written at once.
/// Everything it sees and sends goes to `recorder` when one is given. Returns what it measured.
pub async fn run_link<T, O, Fut, H>(
    open: O,
    config: LinkConfig,
    backoff: Backoff,
    on_frame: H,
    shutdown: tokio::sync::watch::Receiver<bool>,
    recorder: Option<RecorderHandle>,
) -> LinkReport
where
    T: Transport,
    O: FnMut() -> Fut,
    Fut: std::future::Future<Output = io::Result<T>>,
    H: FnMut(FrameContext) -> Option<Message>,
{
    let probe = std::sync::Arc::new(LinkProbe::default());
    run_link_probed(open, config, backoff, on_frame, shutdown, recorder, probe).await
}

/// [`run_link`] that also keeps `probe` current; on shutdown the device is told zero force.
pub async fn run_link_probed<T, O, Fut, H>(
    mut open: O,
    config: LinkConfig,
    mut backoff: Backoff,
    mut on_frame: H,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
    recorder: Option<RecorderHandle>,
    probe: std::sync::Arc<LinkProbe>,
) -> LinkReport
where
    T: Transport,
    O: FnMut() -> Fut,
    Fut: std::future::Future<Output = io::Result<T>>,
    H: FnMut(FrameContext) -> Option<Message>,
{
    use std::sync::atomic::Ordering::Relaxed;
    let start = Instant::now();
    let now_us = move || start.elapsed().as_micros() as u64;
    let mut core = LinkCore::new(config, recorder);
    let mut first = true;
    let mut last_publish = 0u64;
    'outer: while !*shutdown.borrow() {
        if !first {
            let delay = backoff.next_delay_ms();
            let until = tokio::time::Instant::now() + Duration::from_millis(delay);
            // keep ticking while waiting: a rig that is away is not a hung daemon
            loop {
                tokio::select! {
                    _ = tokio::time::sleep_until(until) => break,
                    _ = tokio::time::sleep(Duration::from_millis(5)) => { probe.ticks.fetch_add(1, Relaxed); }
                    _ = shutdown.changed() => break 'outer,
                }
            }
        }
        first = false;
        probe.up.store(false, Relaxed);
        let mut t = match open().await {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!("rig link: cannot open: {e}; retrying");
                if let Ok(mut d) = probe.describe.lock() {
                    *d = format!("waiting for the rig ({e})");
                }
                continue;
            }
        };
        backoff.reset();
        tracing::info!("rig link open on {}", t.describe());
        if let Ok(mut d) = probe.describe.lock() {
            *d = t.describe();
        }
        let mut buf = [0u8; 4096];
        let mut pending: Vec<Vec<u8>> = Vec::with_capacity(8);
        let mut last_tick = now_us();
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
            }
            tokio::select! {
                r = t.read(&mut buf) => {
                    let n = match r {
                        Ok(0) | Err(_) => {
                            tracing::warn!("rig link on {} lost; reconnecting", t.describe());
                            core.reset();
                            break;
                        }
                        Ok(n) => n,
                    };
                    pending.clear();
                    core.on_bytes(now_us(), &buf[..n], &mut on_frame, &now_us, |w| { pending.push(w.to_vec()); true });
                    // a device that stops taking bytes must not stall the haptic path: after
                    // WRITE_TIMEOUT the link counts as lost
                    let mut failed = false;
                    for w in &pending {
                        if !matches!(tokio::time::timeout(WRITE_TIMEOUT, t.write_frame(w)).await, Ok(Ok(()))) {
                            failed = true;
                            break;
                        }
                    }
                    if failed {
                        tracing::warn!("rig link on {}: the device stopped taking bytes; reconnecting", t.describe());
                        core.reset();
                        break;
                    }
                }
                _ = tokio::time::sleep(Duration::from_millis(5)) => {
                    if let Some(w) = core.tick(now_us()) {
                        let _ = tokio::time::timeout(WRITE_TIMEOUT, t.write_frame(&w)).await;
                    }
                }
                _ = shutdown.changed() => {
                    if let Some(w) = core.zero_force_frame(now_us()) {
                        let _ = tokio::time::timeout(WRITE_TIMEOUT, t.write_frame(&w)).await;
                        tracing::info!("rig link on {}: zero force commanded; closing", t.describe());
                    }
                    break 'outer;
                }
            }
        }
    }
    probe.up.store(false, Relaxed);
    probe.publish(&core);
    LinkReport {
        counters: core.supervisor.counters,
        host_latency: core.host_latency,
    }
}
