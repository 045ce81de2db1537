//! Recording and replay of rig sessions (MCAP). In the data flow this sits beside the haptic
//! path, never in it: the rig task hands events to a bounded queue with `try_send`, a
//! writer thread turns them into MCAP, and a full queue drops the event and counts it.
//!
//! The channels, once, in `channels.rs` (the writer adds them in its order; the live server,
//! `websocket.rs`, advertises the same, and the writer's thread feeds both from one queue):
//! - `/rig/rx`, `/rig/tx`: raw bytes in each direction (`application/octet-stream`), with the
//!   host receive/send time as log time; replay feeds `/rig/rx` to the real decoder.
//! - `/rig/sample`: decoded RigSamples with the device time as publish time.
//! - `/rig/contact`: the Contacts sent.
//! - `/rig/clock`: the device clock's offset and round trip (TimePong).
//! - `/case/state`: the case's state (buttons, distension, the lens's smear, its time), with
//!   the device time as publish time; only a scene with insufflation, a lens or peristalsis
//!   writes it. Replay recomputes it from `/rig/rx` (the same samples give the same state).
//! - `/render/frame`: each rendered frame's size, time and motion to photon.
//! - `/rig/link`: the link's counters, once a second.
//! - Foxglove's (`foxglove.rs`, issue 24): the tip, the tube, the force, the wall, the camera
//!   in Foxglove's well-known schemas, and `/scope/state` for the plots.
//!
//! A metadata record `endobridge` holds the protocol version, the calibration (TOML), the
//! scene hash and the channel table (`channels`: `1=/rig/rx,2=/rig/tx,...`); the header
//! record's library field starts with `endobridge`. `/rig/rx` is channel [`RX_CHANNEL`]. The
//! writer finishes a chunk at least once a second (and every 64 KiB), so a recording cut
//! short by `kill -9` keeps all but its last second.
//!
//! A write that fails (a full disk, a device gone) stops the recording, not the session: the
//! writer thread logs one line with the file and the error, later events are counted as not
//! recorded, [`RecorderHandle::status`] and [`Recorder::finish`] report it, and the file keeps
//! what reached it (it reads back as a recording cut short).
//!
//! Reading back ([`read_recording`], [`read::parse`]) survives damage: see [`read`]. Raw
//! `.bin` streams are read by [`raw`].

pub mod channels;
pub mod foxglove;
pub mod raw;
pub mod read;
pub mod source;
pub mod websocket;

pub use read::{Damage, Health, Recording};
pub use source::Source;

use endobridge_protocol::{Contact, RigSample};
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

/// The channel id of `/rig/rx` in endobridge's recordings (the first channel the writer
/// adds): what a reader falls back to when every channel record of a recording is lost.
pub const RX_CHANNEL: u16 = 1;

/// `endobridge replay`'s exit status for a recording replayed with damaged parts skipped.
pub const EXIT_DAMAGED: i32 = 3;
/// `endobridge replay`'s exit status for a recording cut short (its end missing, nothing
/// inside it damaged), replayed up to its last complete chunk.
pub const EXIT_CUT_SHORT: i32 = 4;

/// What the rig task records.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// Received bytes as one read delivered them. `Bytes`, so that the link can hand them
    /// over as views into one reused buffer (no allocation per sample).
    Rx {
        host_us: u64,
        bytes: bytes::Bytes,
    },
    Tx {
        host_us: u64,
        bytes: bytes::Bytes,
    },
    Sample {
        host_us: u64,
        device_us: u64,
        seq: u16,
        sample: RigSample,
    },
    Contact {
        host_us: u64,
        contact: Contact,
    },
    /// A TimePong's verdict (SPEC.md §4.6): the device's clock against the host's.
    Clock {
        host_us: u64,
        offset_us: i64,
        round_trip_us: u64,
    },
    /// The case's state (issue 13: the buttons, the distension, the lens), at most ten times
    /// a second and whenever a button changes; only for a scene whose case has any.
    Case {
        host_us: u64,
        state: crate::case::CaseState,
    },
    /// A frame the daemon rendered (issue 23 §2): the size its tissue was drawn at (dynamic
    /// resolution), its own time and its motion to photon; timed at its completion, on the
    /// host clock of the sample it drew (`device_us` that sample's).
    Frame {
        host_us: u64,
        device_us: u64,
        width: u32,
        height: u32,
        ms: f64,
        motion_to_photon_us: u64,
        /// The frame thread's own CPU time for it (`render::CpuSteps::total`), µs.
        cpu_us: f64,
        redout: bool,
    },
    /// The link's counters (`rig::link::LinkCounters`, as its JSON), once a second on the rig
    /// thread's clock: what the engineer's layout shows beside the plots (issue 24).
    Link {
        host_us: u64,
        json: bytes::Bytes,
    },
    /// A message in one of Foxglove's well-known schemas (issue 24, `foxglove.rs`): the tip,
    /// the tube, the force, the wall, the camera; timed on the host clock.
    Foxglove {
        host_us: u64,
        topic: foxglove::Topic,
        data: bytes::Bytes,
    },
}

/// Written once at the start of a recording.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SessionInfo {
    pub calibration_toml: String,
    pub scene_hash: String,
}

/// What the writer thread and the handles share.
#[derive(Default)]
struct Shared {
    /// Events dropped because the queue was full.
    dropped: AtomicU64,
    /// Events not recorded because the recording had stopped on an error.
    unrecorded: AtomicU64,
    /// Events handed to the MCAP writer.
    written: AtomicU64,
    failed: AtomicBool,
    failure: OnceLock<String>,
    /// `finish` was called: drain the queue and end the file even if handles are alive.
    stop: AtomicBool,
    /// The events are streamed live too (`websocket.rs`): they go on reaching the thread after
    /// the file has failed.
    live: bool,
}

/// The rig task's end of the recorder: never blocks.
#[derive(Clone)]
pub struct RecorderHandle {
    tx: std::sync::mpsc::SyncSender<Event>,
    shared: Arc<Shared>,
    file: Arc<str>,
}

impl RecorderHandle {
    /// Queue an event; if the queue is full the event is dropped and counted, and once the
    /// recording has failed it is only counted.
    pub fn record(&self, e: Event) {
        if self.shared.failed.load(Ordering::Relaxed) && !self.shared.live {
            self.shared.unrecorded.fetch_add(1, Ordering::Relaxed);
            return;
        }
        match self.tx.try_send(e) {
            Ok(()) => {}
            Err(std::sync::mpsc::TrySendError::Full(_)) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {
                self.shared.unrecorded.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
    /// Queue an event, waiting while the queue is full: for a writer that must lose nothing
    /// and may wait (an export), never for the rig thread. False once the recording stopped.
    pub fn record_waiting(&self, e: Event) -> bool {
        if self.shared.failed.load(Ordering::Relaxed) {
            self.shared.unrecorded.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        let sent = self.tx.send(e).is_ok();
        if !sent {
            self.shared.unrecorded.fetch_add(1, Ordering::Relaxed);
        }
        sent
    }

    /// Events dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
    /// Why the recording stopped (the file and the error), once a write has failed.
    pub fn failed(&self) -> Option<String> {
        self.shared
            .failure
            .get()
            .map(|e| format!("{}: {e}", self.file))
    }
    /// The recording's state now: what the daemon shows in its metrics and STATUS=.
    pub fn status(&self) -> RecordingReport {
        RecordingReport {
            file: self.file.to_string(),
            written: self.shared.written.load(Ordering::Relaxed),
            dropped: self.shared.dropped.load(Ordering::Relaxed),
            unrecorded: self.shared.unrecorded.load(Ordering::Relaxed),
            failure: self.shared.failure.get().cloned(),
        }
    }
}

/// How a recording went: live from [`RecorderHandle::status`], final from
/// [`Recorder::finish`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecordingReport {
    pub file: String,
    /// Events handed to the MCAP writer (after a failure, those of its last unfinished chunk
    /// may not be in the file).
    pub written: u64,
    /// Dropped because the queue was full (the writer could not keep up).
    pub dropped: u64,
    /// Not recorded because the recording had stopped on an error.
    pub unrecorded: u64,
    /// The error that stopped the recording (the OS's words: "No space left on device (os
    /// error 28)").
    pub failure: Option<String>,
}

impl RecordingReport {
    pub fn failed(&self) -> bool {
        self.failure.is_some()
    }
    /// Log a failed recording's report (one warning line) and return the events written:
    /// where a caller logged the count before, it can go on doing so.
    pub fn warn_on_failure(&self) -> u64 {
        if self.failed() {
            tracing::warn!("{self}");
        }
        self.written
    }
    /// One line for the daemon's metrics.
    pub fn metrics_line(&self) -> String {
        format!("metrics: {self}")
    }
}

impl std::fmt::Display for RecordingReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.failure {
            None => write!(
                f,
                "recording {}: {} events written, {} dropped (queue full)",
                self.file, self.written, self.dropped
            ),
            Some(e) => write!(
                f,
                "recording {} stopped: {e}; {} events written before, {} not recorded since, {} dropped (queue full); the file keeps what reached it and replays as a recording cut short",
                self.file, self.written, self.unrecorded, self.dropped
            ),
        }
    }
}

/// The writer thread; `finish` (or dropping every handle) ends the file properly.
pub struct Recorder {
    pub handle: RecorderHandle,
    thread: Option<std::thread::JoinHandle<()>>,
}

#[derive(Debug, thiserror::Error)]
#[error("{file}: {msg}")]
pub struct SessionError {
    pub file: String,
    pub msg: String,
}

/// An error with its sources, the way a user reads it (the mcap crate's I/O error says only
/// "I/O error from writing": the OS's reason is its source).
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(x) = src {
        s = format!("{s}: {x}");
        src = x.source();
    }
    s
}

fn describe(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => chain(other),
    }
}

impl Recorder {
    /// Start recording to `path` with a queue of `capacity` events. Fails only when the file
    /// cannot be created; a write that fails later (even the first) stops the recording and
    /// is reported, the caller goes on.
    pub fn start(path: &Path, info: &SessionInfo, capacity: usize) -> Result<Self, SessionError> {
        Self::start_live(Some(path), None, info, capacity)
    }

    /// Record into any seekable writer; `file` names it in the log and the reports.
    pub fn start_with_writer<W: Write + Seek + Send + 'static>(
        w: W,
        file: &str,
        info: &SessionInfo,
        capacity: usize,
    ) -> Self {
        Self::start_to(Some(w), file, None, info, capacity)
    }

    /// [`Self::start_with_writer`], streaming live too.
    pub fn start_with_writer_live<W: Write + Seek + Send + 'static>(
        w: W,
        file: &str,
        live: Arc<websocket::LiveServer>,
        info: &SessionInfo,
        capacity: usize,
    ) -> Self {
        Self::start_to(Some(w), file, Some(live), info, capacity)
    }

    /// Record to `path` (when given) and stream live (when given): one thread, one queue,
    /// the same messages (`channels.rs`). `file` names the output in the reports.
    pub fn start_live(
        path: Option<&Path>,
        live: Option<Arc<websocket::LiveServer>>,
        info: &SessionInfo,
        capacity: usize,
    ) -> Result<Self, SessionError> {
        let Some(path) = path else {
            let name = live
                .as_ref()
                .map_or("nothing".into(), |l| format!("live on {}", l.addr()));
            return Ok(Self::start_to(
                None::<std::io::Cursor<Vec<u8>>>,
                &name,
                live,
                info,
                capacity,
            ));
        };
        let file = path.display().to_string();
        let f = std::fs::File::create(path).map_err(|e| SessionError {
            file: file.clone(),
            msg: format!("cannot create the recording: {e}"),
        })?;
        Ok(Self::start_to(
            Some(std::io::BufWriter::new(f)),
            &file,
            live,
            info,
            capacity,
        ))
    }

    fn start_to<W: Write + Seek + Send + 'static>(
        w: Option<W>,
        file: &str,
        live: Option<Arc<websocket::LiveServer>>,
        info: &SessionInfo,
        capacity: usize,
    ) -> Self {
        let capacity = capacity.max(1);
        let (tx, rx_q) = std::sync::mpsc::sync_channel::<Event>(capacity);
        let shared = Arc::new(Shared {
            live: live.is_some(),
            ..Shared::default()
        });
        let s2 = shared.clone();
        let info = info.clone();
        let name = file.to_string();
        let thread = std::thread::Builder::new()
            .name("endobridge-recorder".into())
            .spawn(move || {
                if let Err(e) = write_session(w, &name, live, &info, &rx_q, capacity, &s2) {
                    let e = describe(&e);
                    tracing::error!(
                        "recording to {name} stopped: {e}; the session goes on without recording"
                    );
                    // handles count from now on; what was queued will not be written either
                    s2.failed.store(true, Ordering::Relaxed);
                    let mut n = 0u64;
                    while rx_q.try_recv().is_ok() {
                        n += 1;
                    }
                    s2.unrecorded.fetch_add(n, Ordering::Relaxed);
                    let _ = s2.failure.set(e);
                }
            })
            .expect("a thread for the recorder");
        Self {
            handle: RecorderHandle {
                tx,
                shared,
                file: file.into(),
            },
            thread: Some(thread),
        }
    }

    /// Close the queue, write the summary and footer; the report says how it went (a failed
    /// recording is a report, not an error: the session it recorded went well).
    pub fn finish(mut self) -> RecordingReport {
        self.handle.shared.stop.store(true, Ordering::Relaxed);
        let (dummy, _) = std::sync::mpsc::sync_channel(1);
        drop(std::mem::replace(&mut self.handle.tx, dummy));
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            self.handle.shared.failed.store(true, Ordering::Relaxed);
            let _ = self
                .handle
                .shared
                .failure
                .set("the recorder thread panicked".into());
        }
        self.handle.status()
    }
}

fn write_session<W: Write + Seek>(
    w: Option<W>,
    name: &str,
    live: Option<Arc<websocket::LiveServer>>,
    info: &SessionInfo,
    rx_q: &std::sync::mpsc::Receiver<Event>,
    capacity: usize,
    shared: &Shared,
) -> Result<(), mcap::McapError> {
    let table = channels::table();
    let (mut w, ids) = match w.map(|w| start_file(w, info, &table)) {
        Some(Ok((w, ids))) => (Some(w), ids),
        // the live clients are served even when the file cannot be started
        Some(Err(e)) if live.is_some() => {
            fail(shared, name, &e);
            (None, Vec::new())
        }
        Some(Err(e)) => return Err(e),
        None => (None, Vec::new()),
    };
    let mut seq = [0u32; channels::COUNT];
    let mut last_flush = Instant::now();
    // after `finish`, what is queued is written (at most a queue's worth, in case a handle
    // still records) and the file is ended
    let mut after_stop = 0usize;
    loop {
        let ev = if shared.stop.load(Ordering::Relaxed) {
            after_stop += 1;
            match rx_q.try_recv() {
                Ok(e) if after_stop <= capacity => Some(e),
                _ => break,
            }
        } else {
            match rx_q.recv_timeout(Duration::from_millis(200)) {
                Ok(e) => Some(e),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => None,
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
            }
        };
        if let Some(ev) = ev {
            let m = channels::message(&ev);
            if let Some(l) = &live {
                l.log(&m);
            }
            seq[m.channel] += 1;
            let written = w.as_mut().map(|w| {
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: ids[m.channel],
                        sequence: seq[m.channel],
                        log_time: m.log_us * 1000,
                        publish_time: m.publish_us * 1000,
                    },
                    &m.data,
                )
            });
            match written {
                Some(Ok(())) => {
                    shared.written.fetch_add(1, Ordering::Relaxed);
                }
                Some(Err(e)) if live.is_some() => {
                    // the live clients go on being served; the file stops here, this event
                    // the first not recorded
                    fail(shared, name, &e);
                    shared.unrecorded.fetch_add(1, Ordering::Relaxed);
                    w = None;
                }
                Some(Err(e)) => {
                    shared.unrecorded.fetch_add(1, Ordering::Relaxed);
                    return Err(e);
                }
                None if shared.failed.load(Ordering::Relaxed) => {
                    shared.unrecorded.fetch_add(1, Ordering::Relaxed);
                }
                None => {}
            }
        }
        if last_flush.elapsed() >= Duration::from_secs(1) {
            if let Some(Err(e)) = w.as_mut().map(|w| w.flush()) {
                if live.is_none() {
                    return Err(e);
                }
                fail(shared, name, &e);
                w = None;
            }
            last_flush = Instant::now();
        }
    }
    if let Some(w) = w.as_mut() {
        w.finish()?;
    }
    Ok(())
}

/// The recording's header, channels and metadata: the file as far as a reader needs it.
fn start_file<W: Write + Seek>(
    w: W,
    info: &SessionInfo,
    table: &[channels::Channel],
) -> Result<(mcap::Writer<W>, Vec<u16>), mcap::McapError> {
    // small chunks as well as a flush a second: a burst cannot pile up a large unfinished
    // chunk that a crash would lose
    let mut w = mcap::WriteOptions::new()
        .chunk_size(Some(64 * 1024))
        .library(format!("endobridge {}", env!("CARGO_PKG_VERSION")))
        .create(w)?;
    let none = BTreeMap::new();
    let mut ids = Vec::with_capacity(table.len());
    for c in table {
        let schema = match &c.schema {
            Some(s) => w.add_schema(&s.name, &s.encoding, &s.data)?,
            None => 0,
        };
        ids.push(w.add_channel(schema, c.topic, c.encoding, &none)?);
    }
    let mut meta = BTreeMap::new();
    meta.insert(
        "protocol".to_string(),
        format!(
            "{}.{}",
            endobridge_protocol::PROTOCOL_MAJOR,
            endobridge_protocol::PROTOCOL_MINOR
        ),
    );
    meta.insert("calibration".to_string(), info.calibration_toml.clone());
    meta.insert("scene_hash".to_string(), info.scene_hash.clone());
    meta.insert(
        "endobridge".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    // a second copy of the channel table, outside the chunk that holds the channel records
    meta.insert(
        "channels".to_string(),
        ids.iter()
            .zip(table)
            .map(|(id, c)| format!("{id}={}", c.topic))
            .collect::<Vec<_>>()
            .join(","),
    );
    w.write_metadata(&mcap::records::Metadata {
        name: "endobridge".into(),
        metadata: meta,
    })?;
    w.flush()?;
    Ok((w, ids))
}

/// A write failed: said once, and the later events are counted as not recorded.
fn fail(shared: &Shared, name: &str, e: &mcap::McapError) {
    let e = describe(e);
    tracing::error!("recording to {name} stopped: {e}; the session goes on without recording");
    shared.failed.store(true, Ordering::Relaxed);
    let _ = shared.failure.set(e);
}

/// Read a whole file whose size the filesystem states, refusing what is no regular file (a
/// directory, a device such as /dev/zero, a pipe) and asking for the memory first, so that
/// a file too large for memory is an error and not an abort.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, SessionError> {
    use std::io::Read;
    let file = path.display().to_string();
    let err = |msg: String| SessionError {
        file: file.clone(),
        msg,
    };
    let f = std::fs::File::open(path).map_err(|e| err(format!("cannot read: {e}")))?;
    let m = f.metadata().map_err(|e| err(format!("cannot read: {e}")))?;
    if !m.is_file() {
        return Err(err(
            "not a regular file (a directory, a device or a pipe cannot be replayed)".into(),
        ));
    }
    let len = usize::try_from(m.len()).map_err(|_| err("too large for this machine".into()))?;
    let mut bytes = Vec::new();
    bytes.try_reserve_exact(len).map_err(|_| {
        err(format!(
            "the file is {len} bytes, more than this machine can hold in memory"
        ))
    })?;
    f.take(len as u64)
        .read_to_end(&mut bytes)
        .map_err(|e| err(format!("cannot read: {e}")))?;
    Ok(bytes)
}

/// Received bytes: (host µs, bytes), in time order.
pub type RxBytes = Vec<(u64, Vec<u8>)>;

/// Write `chunks` (host µs, received bytes) as a recording's `/rig/rx`, through the daemon's
/// own recorder: a session as the daemon would have recorded it, for tests, benches and the
/// simulator's sessions (`examples/sessions.rs`).
pub fn write_rx<B: AsRef<[u8]>>(
    path: &Path,
    info: &SessionInfo,
    chunks: &[(u64, B)],
) -> Result<RecordingReport, SessionError> {
    let rec = Recorder::start(path, info, chunks.len() + 16)?;
    for (t, b) in chunks {
        rec.handle.record(Event::Rx {
            host_us: *t,
            bytes: bytes::Bytes::copy_from_slice(b.as_ref()),
        });
    }
    Ok(rec.finish())
}

/// A recording read back, damaged parts skipped and reported in [`Recording::health`]. Fails
/// when the file cannot be read or holds nothing of an MCAP recording.
pub fn read_recording(path: &Path) -> Result<Recording, SessionError> {
    let bytes = read_file(path)?;
    read::parse(&path.display().to_string(), &bytes)
}

/// Raw received bytes of a recording, with host times in µs, in order, and its metadata;
/// the recording may be cut short or damaged (see [`read_recording`] for what was lost).
pub fn read_rx(path: &Path) -> Result<(RxBytes, BTreeMap<String, String>), SessionError> {
    let r = read_recording(path)?;
    Ok((r.rx, r.metadata))
}
