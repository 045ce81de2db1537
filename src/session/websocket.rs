//! The session live (issue 24 §2): a Foxglove WebSocket server (the official SDK's, its
//! `foxglove.sdk.v1` protocol) that advertises the session's channels (`channels.rs`, the same
//! as the recording's) and streams what the recorder's thread hands it. It runs on a tokio
//! runtime of one thread of its own: nothing of it is on the rig thread, which only ever
//! queues events for the recorder (`try_send`, never waiting).
//!
//! A slow client cannot slow anything: the SDK queues each client's messages in a bounded
//! queue of `backlog` messages and drops the oldest when it is full; [`LiveServer::log`] never
//! waits. The lumen wall is sent once in a session, so it is latched: a client that
//! subscribes to `/scene/wall` later is sent the last one at once.

use super::channels::{self, Message};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

/// The running server and its channels.
pub struct LiveServer {
    /// The SDK's context: its server and channels hold it weakly, so it lives here.
    _context: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    latched: Arc<Latched>,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    addr: SocketAddr,
}

/// The channels whose last message a new subscriber is sent (the wall).
struct Latched {
    wall: usize,
    last: Mutex<Option<(u64, bytes::Bytes)>>,
    channel: Mutex<Option<Arc<RawChannel>>>,
}

impl ServerListener for Latched {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let Ok(ch) = self.channel.lock() else { return };
        let (Some(ch), Ok(last)) = (ch.as_ref(), self.last.lock()) else {
            return;
        };
        if channel.id() == ch.id()
            && let Some((ns, data)) = last.as_ref()
        {
            ch.log_with_meta_to_sink(
                data,
                PartialMetadata {
                    log_time: Some(*ns),
                },
                client.sink_id(),
            );
        }
    }
}

/// Why the server did not start.
#[derive(Debug, thiserror::Error)]
#[error("[foxglove] listen = {addr}: {msg}")]
pub struct LiveError {
    pub addr: String,
    pub msg: String,
}

impl LiveServer {
    /// Listen on `addr` (port 0: any free port), each client's queue `backlog` messages.
    pub fn start(addr: SocketAddr, backlog: usize) -> Result<Self, LiveError> {
        let err = |msg: String| LiveError {
            addr: addr.to_string(),
            msg,
        };
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("endobridge-ws")
            .enable_all()
            .build()
            .map_err(|e| err(format!("no runtime for the server: {e}")))?;
        let ctx = Context::new();
        let mut list = Vec::new();
        for c in channels::table() {
            let ch = ctx
                .channel_builder(c.topic)
                .message_encoding(c.encoding)
                .schema(c.schema)
                .build_raw()
                .map_err(|e| err(format!("channel {}: {e}", c.topic)))?;
            list.push(ch);
        }
        let wall = channels::FOXGLOVE_FIRST + super::foxglove::Topic::Wall as usize;
        let latched = Arc::new(Latched {
            wall,
            last: Mutex::new(None),
            channel: Mutex::new(Some(list[wall].clone())),
        });
        let server = runtime
            .block_on(
                WebSocketServer::new()
                    .name(format!("endobridge {}", env!("CARGO_PKG_VERSION")))
                    .bind(addr.ip().to_string(), addr.port())
                    .context(&ctx)
                    .message_backlog_size(backlog.max(1))
                    .listener(latched.clone())
                    .tokio_runtime(runtime.handle())
                    .start(),
            )
            .map_err(|e| err(describe(&e)))?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        Ok(Self {
            _context: ctx,
            channels: list,
            latched,
            server: Some(server),
            runtime: Some(runtime),
            addr,
        })
    }

    /// Stream one message to the clients subscribed to its channel; never waits.
    pub fn log(&self, m: &Message) {
        let ns = m.log_us.saturating_mul(1000);
        if m.channel == self.latched.wall
            && let Ok(mut last) = self.latched.last.lock()
        {
            *last = Some((ns, bytes::Bytes::copy_from_slice(&m.data)));
        }
        if let Some(ch) = self.channels.get(m.channel)
            && ch.has_sinks()
        {
            ch.log_with_meta(&m.data, PartialMetadata { log_time: Some(ns) });
        }
    }

    /// Where it listens (the port the OS gave, for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// One line for the daemon's metrics.
    pub fn metrics_line(&self) -> String {
        format!(
            "metrics: Foxglove live on ws://{}: {} client(s) connected",
            self.addr,
            self.clients()
        )
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        if let Ok(mut c) = self.latched.channel.lock() {
            c.take();
        }
        if let (Some(s), Some(rt)) = (self.server.take(), self.runtime.as_ref()) {
            let done = s.stop();
            let _ = rt.block_on(async {
                tokio::time::timeout(std::time::Duration::from_secs(2), done.wait()).await
            });
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_background();
        }
    }
}

/// The SDK's error as a user reads it (the OS's reason for a port in use is its source).
fn describe(e: &foxglove::FoxgloveError) -> String {
    let mut s = e.to_string();
    let mut src = std::error::Error::source(e);
    while let Some(x) = src {
        let t = x.to_string();
        if !s.contains(&t) {
            s = format!("{s}: {t}");
        }
        src = x.source();
    }
    s
}
