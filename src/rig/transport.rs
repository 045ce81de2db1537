//! Transports behind one trait, and the async link runner that ties a transport, the
//! protocol decoder and the [`Supervisor`] together with reconnection.
//!
//! - [`SerialTransport`]: tokio-serial, any baud, opened exclusive; the tests open a real
//!   pseudo-terminal by its path with the same code that opens /dev/ttyUSB0.
//! - [`UdpTransport`]: one datagram per wire frame, for the haptics team's tools and tests.
//!
//! CAN and HID carry frame bodies in their own units; see [`super::can`] and [`super::hid`].

use super::link::{Backoff, LinkConfig, LinkCounters, Supervisor};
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

/// Runs a link until `shutdown` turns true: opens the transport (retrying with capped
/// exponential backoff), decodes, supervises, answers the handshake and version errors, and
/// hands every valid frame to `on_frame`, whose reply is encoded and written at once (no
/// await between decode and write other than the write itself). Returns the counters.
pub async fn run_link<T, O, Fut, H>(
    mut open: O,
    config: LinkConfig,
    mut backoff: Backoff,
    mut on_frame: H,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
) -> LinkReport
where
    T: Transport,
    O: FnMut() -> Fut,
    Fut: std::future::Future<Output = io::Result<T>>,
    H: FnMut(FrameContext) -> Option<Message>,
{
    let start = Instant::now();
    let now_us = || start.elapsed().as_micros() as u64;
    let mut sup = Supervisor::new(config);
    let mut seq = Sequence::default();
    let mut first = true;
    let mut host_latency = LatencyHistogram::default();
    while !*shutdown.borrow() {
        if !first {
            let delay = backoff.next_delay_ms();
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_millis(delay)) => {}
                _ = shutdown.changed() => break,
            }
        }
        first = false;
        let mut t = match open().await {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!("rig link: cannot open: {e}; retrying");
                continue;
            }
        };
        backoff.reset();
        tracing::info!("rig link open on {}", t.describe());
        let mut dec = Decoder::new();
        let mut buf = [0u8; 4096];
        let mut out = [0u8; MAX_FRAME];
        let mut replies: Vec<Message> = Vec::with_capacity(4);
        loop {
            tokio::select! {
                r = t.read(&mut buf) => {
                    let arrived = Instant::now();
                    let n = match r {
                        Ok(0) | Err(_) => {
                            tracing::warn!("rig link on {} lost; reconnecting", t.describe());
                            sup.on_disconnect();
                            break;
                        }
                        Ok(n) => n,
                    };
                    let mut write_failed = false;
                    for &b in &buf[..n] {
                        if write_failed {
                            break;
                        }
                        let Some(result) = dec.push(b) else { continue };
                        let now = now_us();
                        replies.clear();
                        match result {
                            Ok(frame) => {
                                let reaction = sup.on_frame(now, &frame);
                                if let Some(l) = reaction.log { tracing::info!("{l}"); }
                                replies.extend(reaction.reply);
                                let force_allowed = sup.force_allowed(now);
                                replies.extend(on_frame(FrameContext { frame: &frame, now_us: now, force_allowed }));
                            }
                            Err(e) => {
                                let reaction = sup.on_error(now, &e);
                                if let Some(l) = reaction.log { tracing::warn!("{l}"); }
                                replies.extend(reaction.reply);
                            }
                        }
                        for m in &replies {
                            if let Ok(k) = encode(seq.next(), now_us(), m, &mut out) {
                                if matches!(m, Message::Contact(_)) {
                                    host_latency.record(arrived.elapsed().as_micros() as u64);
                                }
                                // a device that stops taking bytes must not stall the haptic
                                // path: after WRITE_TIMEOUT the link counts as lost
                                match tokio::time::timeout(WRITE_TIMEOUT, t.write_frame(&out[..k])).await {
                                    Ok(Ok(())) => {}
                                    _ => {
                                        write_failed = true;
                                        break;
                                    }
                                }
                            }
                        }
                    }
                    if write_failed {
                        tracing::warn!("rig link on {}: the device stopped taking bytes; reconnecting", t.describe());
                        sup.on_disconnect();
                        break;
                    }
                }
                _ = tokio::time::sleep(Duration::from_millis(5)) => {
                    if let Some(l) = sup.tick(now_us()) { tracing::warn!("{l}"); }
                }
                _ = shutdown.changed() => break,
            }
        }
    }
    LinkReport {
        counters: sup.counters,
        host_latency,
    }
}
