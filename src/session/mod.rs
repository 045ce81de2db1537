//! Recording and replay of rig sessions (MCAP). In the data flow this sits beside the haptic
//! path, never in it: the rig task hands events to a bounded queue with `try_send`, a
//! writer thread turns them into MCAP, and a full queue drops the event and counts it.
//!
//! Channels (open the file in Foxglove Studio and look at `/rig/sample` and
//! `/rig/contact`, both JSON with a JSON schema, to plot insertion, knobs, force):
//! - `/rig/rx`, `/rig/tx`: raw bytes in each direction (`application/octet-stream`), with the
//!   host receive/send time as log time; replay feeds `/rig/rx` to the real decoder.
//! - `/rig/sample`: decoded RigSamples with the device time as publish time.
//! - `/rig/contact`: the Contacts sent.
//!
//! A metadata record `endobridge` holds the protocol version, the calibration (TOML) and the
//! scene hash. The writer finishes a chunk at least once a second (and every 64 KiB), so a
//! recording cut short by `kill -9` keeps all but its last second (read back with MCAP's
//! `IgnoreEndMagic`).

use endobridge_protocol::{Contact, RigSample};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// What the rig task records.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    Rx {
        host_us: u64,
        bytes: Vec<u8>,
    },
    Tx {
        host_us: u64,
        bytes: Vec<u8>,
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
}

/// Written once at the start of a recording.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SessionInfo {
    pub calibration_toml: String,
    pub scene_hash: String,
}

/// The rig task's end of the recorder: never blocks.
#[derive(Clone)]
pub struct RecorderHandle {
    tx: std::sync::mpsc::SyncSender<Event>,
    dropped: Arc<AtomicU64>,
}

impl RecorderHandle {
    /// Queue an event; if the queue is full the event is dropped and counted.
    pub fn record(&self, e: Event) {
        if self.tx.try_send(e).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// The writer thread; `finish` (or dropping every handle) ends the file properly.
pub struct Recorder {
    pub handle: RecorderHandle,
    thread: Option<std::thread::JoinHandle<Result<u64, String>>>,
}

#[derive(Debug, thiserror::Error)]
#[error("{file}: {msg}")]
pub struct SessionError {
    pub file: String,
    pub msg: String,
}

const RAW: &str = "application/octet-stream";

impl Recorder {
    /// Start recording to `path` with a queue of `capacity` events.
    pub fn start(path: &Path, info: &SessionInfo, capacity: usize) -> Result<Self, SessionError> {
        let file = path.display().to_string();
        let err = |e: &dyn std::fmt::Display| SessionError {
            file: file.clone(),
            msg: e.to_string(),
        };
        let f = std::fs::File::create(path).map_err(|e| err(&e))?;
        // small chunks as well as a flush a second: a burst cannot pile up a large unfinished
        // chunk that a crash would lose
        let mut w = mcap::WriteOptions::new()
            .chunk_size(Some(64 * 1024))
            .create(std::io::BufWriter::new(f))
            .map_err(|e| err(&e))?;
        let none = BTreeMap::new();
        let rx = w
            .add_channel(0, "/rig/rx", RAW, &none)
            .map_err(|e| err(&e))?;
        let txc = w
            .add_channel(0, "/rig/tx", RAW, &none)
            .map_err(|e| err(&e))?;
        let sample_schema = w
            .add_schema("endobridge.RigSample", "jsonschema", br#"{"type":"object","properties":{"seq":{"type":"integer"},"insertion_counts":{"type":"integer"},"roll_counts":{"type":"integer"},"knob_ud_counts":{"type":"integer"},"knob_lr_counts":{"type":"integer"},"buttons":{"type":"integer"},"status":{"type":"integer"}}}"#)
            .map_err(|e| err(&e))?;
        let contact_schema = w
            .add_schema("endobridge.Contact", "jsonschema", br#"{"type":"object","properties":{"answers_seq":{"type":"integer"},"in_contact":{"type":"boolean"},"depth_um":{"type":"integer"},"force_mn":{"type":"integer"},"normal_q15":{"type":"array"}}}"#)
            .map_err(|e| err(&e))?;
        let sc = w
            .add_channel(sample_schema, "/rig/sample", "json", &none)
            .map_err(|e| err(&e))?;
        let cc = w
            .add_channel(contact_schema, "/rig/contact", "json", &none)
            .map_err(|e| err(&e))?;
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
        w.write_metadata(&mcap::records::Metadata {
            name: "endobridge".into(),
            metadata: meta,
        })
        .map_err(|e| err(&e))?;
        w.flush().map_err(|e| err(&e))?;
        let (tx, rx_q) = std::sync::mpsc::sync_channel::<Event>(capacity.max(1));
        let thread = std::thread::spawn(move || -> Result<u64, String> {
            let mut seq = [0u32; 4];
            let mut written = 0u64;
            let mut last_flush = Instant::now();
            let mut put =
                |w: &mut mcap::Writer<_>, ch: u16, k: usize, t: u64, p: u64, data: &[u8]| {
                    seq[k] += 1;
                    w.write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: ch,
                            sequence: seq[k],
                            log_time: t * 1000,
                            publish_time: p * 1000,
                        },
                        data,
                    )
                };
            loop {
                let ev = match rx_q.recv_timeout(Duration::from_millis(200)) {
                    Ok(e) => Some(e),
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => None,
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
                };
                if let Some(ev) = ev {
                    let r = match &ev {
                        Event::Rx { host_us, bytes } => {
                            put(&mut w, rx, 0, *host_us, *host_us, bytes)
                        }
                        Event::Tx { host_us, bytes } => {
                            put(&mut w, txc, 1, *host_us, *host_us, bytes)
                        }
                        Event::Sample {
                            host_us,
                            device_us,
                            seq: s,
                            sample: m,
                        } => {
                            let j = format!(
                                r#"{{"seq":{s},"insertion_counts":{},"roll_counts":{},"knob_ud_counts":{},"knob_lr_counts":{},"buttons":{},"status":{}}}"#,
                                m.insertion_counts,
                                m.roll_counts,
                                m.knob_ud_counts,
                                m.knob_lr_counts,
                                m.buttons,
                                m.status
                            );
                            put(&mut w, sc, 2, *host_us, *device_us, j.as_bytes())
                        }
                        Event::Contact {
                            host_us,
                            contact: c,
                        } => {
                            let j = format!(
                                r#"{{"answers_seq":{},"in_contact":{},"depth_um":{},"force_mn":{},"normal_q15":[{},{},{}]}}"#,
                                c.answers_seq,
                                c.flags & endobridge_protocol::contact_flags::IN_CONTACT != 0,
                                c.depth_um,
                                c.force_mn,
                                c.normal_q15[0],
                                c.normal_q15[1],
                                c.normal_q15[2]
                            );
                            put(&mut w, cc, 3, *host_us, *host_us, j.as_bytes())
                        }
                    };
                    r.map_err(|e| e.to_string())?;
                    written += 1;
                }
                if last_flush.elapsed() >= Duration::from_secs(1) {
                    w.flush().map_err(|e| e.to_string())?;
                    last_flush = Instant::now();
                }
            }
            w.finish().map_err(|e| e.to_string())?;
            Ok(written)
        });
        Ok(Self {
            handle: RecorderHandle {
                tx,
                dropped: Arc::new(AtomicU64::new(0)),
            },
            thread: Some(thread),
        })
    }

    /// Close the queue, write the summary and footer; returns the events written.
    pub fn finish(mut self) -> Result<u64, String> {
        let Self { handle, thread } = &mut self;
        let (dummy, _) = std::sync::mpsc::sync_channel(1);
        drop(std::mem::replace(&mut handle.tx, dummy));
        thread
            .take()
            .map(|t| {
                t.join()
                    .map_err(|_| "recorder thread panicked".to_string())?
            })
            .unwrap_or(Ok(0))
    }
}

/// Raw received bytes of a recording, with host times in µs, in order; the recording may be
/// cut short (its end is not required).
pub fn read_rx(
    path: &Path,
) -> Result<(Vec<(u64, Vec<u8>)>, BTreeMap<String, String>), SessionError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| SessionError {
        file: file.clone(),
        msg: e.to_string(),
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(SessionError {
            file,
            msg: "not an MCAP recording (bad magic)".into(),
        });
    }
    let opts = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let stream = mcap::MessageStream::new_with_options(&bytes, opts).map_err(|e| SessionError {
        file: file.clone(),
        msg: format!("not an MCAP recording: {e}"),
    })?;
    let mut out = Vec::new();
    for m in stream {
        match m {
            Ok(m) if m.channel.topic == "/rig/rx" => {
                out.push((m.log_time / 1000, m.data.into_owned()))
            }
            Ok(_) => {}
            Err(_) => break, // a recording cut short ends in a partial record
        }
    }
    let mut meta = BTreeMap::new();
    // metadata records precede the data: scan them linearly, up to the first damaged record
    if let Ok(reader) = mcap::read::LinearReader::new_with_options(&bytes, opts) {
        for rec in reader.map_while(Result::ok) {
            if let mcap::records::Record::Metadata(m) = rec
                && m.name == "endobridge"
            {
                meta = m.metadata;
            }
        }
    }
    Ok((out, meta))
}
