//! Reading a recording back, damaged or cut short. In the data flow this sits before replay:
//! it turns an `.mcap` file into the `/rig/rx` bytes that `service::replay` feeds to the
//! decoder, and says which parts of the file it could not use.
//!
//! The file is walked record by record (opcode u8, length u64, body) by this module itself,
//! not by the mcap crate's streaming readers: every length a record declares is checked
//! against the bytes the file really has before anything is sliced or allocated, a record
//! that does not fit is damage and not an allocation, and after a damaged part the walk picks
//! up again at the next intact chunk (found by its structure and proved by its CRC-32). Each
//! chunk is decompressed on its own by the mcap crate's sans-io reader with a length limit
//! ([`CHUNK_LIMIT`]) and with its CRC checked before any record in it is used; the records
//! inside are parsed here too, with the same bounds checks.
//!
//! What is lost is reported in [`Health`]: each damaged part with its byte range, what was
//! wrong, how many bytes were skipped and where in the session the replay jumps; and whether
//! the file was cut short (the recorder never wrote its summary: `kill -9`, power loss, a
//! full disk). A recording cut short replays up to its last complete chunk.

use std::collections::{BTreeMap, HashMap};
use std::ops::Range;

use super::SessionError;

/// The most one chunk may decompress to. endobridge writes chunks of about 64 KiB; other
/// writers' defaults are a few MiB. A chunk that declares more is treated as damaged.
pub const CHUNK_LIMIT: u64 = 64 << 20;

/// A compressed chunk may declare at most this many times its compressed size (or 1 MiB,
/// whichever is more) decompressed: the reader sets that much memory aside before it
/// decompresses, so a damaged size must not be taken at its word.
pub const MAX_CHUNK_RATIO: u64 = 128;

/// All chunks together may decompress to at most this many times the file's size (plus
/// one [`CHUNK_LIMIT`]): endobridge's recordings compress about 5 times, and a file
/// that claims far more is damaged or hostile, not a recording to hold in memory.
pub const MAX_EXPANSION: u64 = 64;

/// How the walk classifies what it could not use.
#[derive(Clone, Debug, PartialEq)]
pub struct Damage {
    /// Where in the file (bytes, end exclusive).
    pub bytes: Range<u64>,
    /// What was wrong, in words.
    pub what: String,
    /// Bytes whose contents the replay lost (0 where only a checksum disagrees, or where the
    /// damage is in the summary, which the replay does not need).
    pub skipped: u64,
    /// The session time (s from the first replayed message) of the last message replayed
    /// before the damaged part and of the first one after it: where the replay jumps.
    pub gap_s: (Option<f64>, Option<f64>),
}

/// A recording whose end is missing.
#[derive(Clone, Debug, PartialEq)]
pub struct CutShort {
    /// The file's length.
    pub at: u64,
    /// The partial record at the end, if the file ends inside one.
    pub partial: Option<Range<u64>>,
    /// Session time (s) of the last message replayed.
    pub last_s: Option<f64>,
}

/// What reading a recording found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Health {
    pub file_len: u64,
    /// Chunks read intact (their messages are in the replay).
    pub chunks: usize,
    pub damage: Vec<Damage>,
    pub cut_short: Option<CutShort>,
    /// Other things worth saying that lose nothing of the replay.
    pub notes: Vec<String>,
}

impl Health {
    /// Neither damaged nor cut short.
    pub fn is_clean(&self) -> bool {
        self.damage.is_empty() && self.cut_short.is_none()
    }
    /// Bytes of the file that were skipped (damaged parts and a partial record at the end).
    pub fn skipped_bytes(&self) -> u64 {
        let d: u64 = self.damage.iter().map(|d| d.skipped).sum();
        let p = self
            .cut_short
            .as_ref()
            .and_then(|c| c.partial.as_ref())
            .map_or(0, |r| r.end - r.start);
        d + p
    }
    /// One line per finding, for people.
    pub fn lines(&self, file: &str) -> Vec<String> {
        let mut out = Vec::new();
        if !self.damage.is_empty() {
            out.push(format!(
                "{file} is damaged: {} part(s), {} of its {} bytes skipped; the replay goes on at the next intact chunk after each",
                self.damage.len(),
                self.damage.iter().map(|d| d.skipped).sum::<u64>(),
                self.file_len
            ));
        }
        for d in &self.damage {
            let when = match d.gap_s {
                (Some(a), Some(b)) => format!("; the replay jumps from {a:.3} s to {b:.3} s"),
                (Some(a), None) => format!("; nothing is replayed after {a:.3} s"),
                (None, Some(b)) => format!("; before the first message replayed ({b:.3} s)"),
                (None, None) => String::new(),
            };
            out.push(format!(
                "  bytes {}..{} ({} skipped): {}{when}",
                d.bytes.start, d.bytes.end, d.skipped, d.what
            ));
        }
        if let Some(c) = &self.cut_short {
            let partial = match &c.partial {
                Some(r) => format!(
                    "; the last {} bytes (from byte {}) are a partial record and are skipped",
                    r.end - r.start,
                    r.start
                ),
                None => String::new(),
            };
            let last = match c.last_s {
                Some(s) => format!("replayed up to its last complete chunk ({s:.3} s)"),
                None => "no complete chunk".into(),
            };
            out.push(format!(
                "{file} was cut short at byte {}: it has no summary and footer (the recorder did not finish: kill -9, power loss or a full disk){partial}; {last}",
                c.at
            ));
        }
        for n in &self.notes {
            out.push(format!("{file}: {n}"));
        }
        out
    }
}

/// A recording as read back: its received bytes, its metadata and what was lost.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// `/rig/rx`: host µs and bytes, in time order, each message once.
    pub rx: super::RxBytes,
    /// The `endobridge` metadata record (protocol, calibration, scene_hash, channels).
    pub metadata: BTreeMap<String, String>,
    pub health: Health,
}

/// Read a whole recording from `bytes` (the file's contents); `file` names it in errors.
/// Fails only when nothing in it is an MCAP recording; damage is in [`Recording::health`].
pub fn parse(file: &str, bytes: &[u8]) -> Result<Recording, SessionError> {
    let mut w = Walker::new(bytes);
    w.walk();
    w.finish(file)
}

const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_METADATA: u8 = 0x0C;
const OP_DATA_END: u8 = 0x0F;
/// opcode u8 + length u64
const PREFIX: usize = 9;

fn opcode_name(op: u8) -> &'static str {
    match op {
        0x01 => "header",
        0x02 => "footer",
        0x03 => "schema",
        0x04 => "channel",
        0x05 => "message",
        0x06 => "chunk",
        0x07 => "message index",
        0x08 => "chunk index",
        0x09 => "attachment",
        0x0A => "attachment index",
        0x0B => "statistics",
        0x0C => "metadata",
        0x0D => "metadata index",
        0x0E => "summary offset",
        0x0F => "data end",
        0x80..=0xFF => "private",
        _ => "unknown",
    }
}

fn known_opcode(op: u8) -> bool {
    (0x01..=0x0F).contains(&op) || op >= 0x80
}

/// A bounds-checked little-endian cursor: every read names its length and fails when the
/// slice is shorter; nothing is allocated from a declared length.
struct Cur<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Cur<'a> {
    fn new(b: &'a [u8]) -> Self {
        Self { b, at: 0 }
    }
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let s = self.b.get(self.at..end)?;
        self.at = end;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn string(&mut self) -> Option<&'a str> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).ok()
    }
    fn map(&mut self) -> Option<BTreeMap<String, String>> {
        let n = self.u32()? as usize;
        let mut inner = Cur::new(self.take(n)?);
        let mut m = BTreeMap::new();
        while inner.at < inner.b.len() {
            let k = inner.string()?;
            let v = inner.string()?;
            m.insert(k.to_string(), v.to_string());
        }
        Some(m)
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.at.min(self.b.len())..];
        self.at = self.b.len();
        s
    }
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(
        b.get(at..at.checked_add(8)?)?.try_into().ok()?,
    ))
}

/// A message as read from a chunk (or from the top level of an unchunked file).
struct Msg {
    channel: u16,
    sequence: u32,
    log_time: u64,
    data: Vec<u8>,
}

/// What an intact chunk held.
#[derive(Default)]
struct ChunkContent {
    channels: Vec<(u16, String)>,
    /// Messages on channels not yet known to be something other than `/rig/rx`.
    messages: Vec<Msg>,
    /// Smallest and largest log time of every message in the chunk (ns).
    times: Option<(u64, u64)>,
    key: (u32, u64, u64, u64),
}

struct ChunkHeaderView<'a> {
    start: u64,
    end: u64,
    uncompressed: u64,
    crc: u32,
    compression: &'a str,
    compressed: u64,
}

fn chunk_header(body: &[u8]) -> Result<ChunkHeaderView<'_>, String> {
    let mut c = Cur::new(body);
    let short = || "its header is cut off".to_string();
    let start = c.u64().ok_or_else(short)?;
    let end = c.u64().ok_or_else(short)?;
    let uncompressed = c.u64().ok_or_else(short)?;
    let crc = c.u32().ok_or_else(short)?;
    let compression = c
        .string()
        .ok_or_else(|| "its compression name is damaged".to_string())?;
    let compressed = c.u64().ok_or_else(short)?;
    // the record ends where its records end: a length that disagrees is damage (of one
    // or the other, and the walk cannot tell which)
    let room = (body.len() - c.at) as u64;
    if compressed != room {
        return Err(format!(
            "it declares {compressed} compressed bytes but its record holds {room}"
        ));
    }
    Ok(ChunkHeaderView {
        start,
        end,
        uncompressed,
        crc,
        compression,
        compressed,
    })
}

struct Walker<'a> {
    b: &'a [u8],
    len: u64,
    health: Health,
    /// Channel id to topic, from channel records inside intact chunks (checksummed).
    chunk_channels: HashMap<u16, String>,
    /// The same from channel records outside chunks (the summary's copies; no checksum).
    loose_channels: HashMap<u16, String>,
    metadata: Option<BTreeMap<String, String>>,
    /// The header record says the file was written by endobridge.
    ours: bool,
    /// Messages whose channel was not known when read, to resolve at the end.
    pending: Vec<Msg>,
    /// `/rig/rx` messages.
    rx: Vec<Msg>,
    /// For each intact chunk: where it starts and the log times it covers.
    chunk_times: Vec<(u64, (u64, u64))>,
    seen_chunks: HashMap<(u32, u64, u64, u64), u64>,
    decompressed: u64,
    budget: u64,
    data_end: Option<usize>,
    footer_seen: bool,
}

impl<'a> Walker<'a> {
    fn new(b: &'a [u8]) -> Self {
        let len = b.len() as u64;
        Self {
            b,
            len,
            health: Health {
                file_len: len,
                ..Default::default()
            },
            chunk_channels: HashMap::new(),
            loose_channels: HashMap::new(),
            metadata: None,
            ours: false,
            pending: Vec::new(),
            rx: Vec::new(),
            chunk_times: Vec::new(),
            seen_chunks: HashMap::new(),
            decompressed: 0,
            budget: CHUNK_LIMIT.saturating_add(len.saturating_mul(MAX_EXPANSION)),
            data_end: None,
            footer_seen: false,
        }
    }

    fn damage(&mut self, bytes: Range<usize>, what: String) {
        // adjacent findings are one damaged part
        let n = (bytes.end - bytes.start) as u64;
        if let Some(last) = self.health.damage.last_mut()
            && last.bytes.end == bytes.start as u64
            && last.what == what
        {
            last.bytes.end = bytes.end as u64;
            last.skipped += n;
            return;
        }
        self.health.damage.push(Damage {
            bytes: bytes.start as u64..bytes.end as u64,
            what,
            skipped: n,
            gap_s: (None, None),
        });
    }

    /// The record at `pos`, if its declared length fits in the file: (opcode, body range).
    fn record_at(&self, pos: usize) -> Option<(u8, Range<usize>)> {
        let op = *self.b.get(pos)?;
        let n = u64_at(self.b, pos + 1)?;
        let start = pos + PREFIX;
        let room = (self.b.len() - start) as u64;
        if n > room {
            return None;
        }
        Some((op, start..start + n as usize))
    }

    /// Does a plausible record (or the end of the file, or the end magic) start at `pos`?
    fn plausible_at(&self, pos: usize) -> bool {
        if pos == self.b.len() {
            return true;
        }
        if self.b[pos..].starts_with(mcap::MAGIC) {
            return true;
        }
        match self.record_at(pos) {
            Some((op, _)) => known_opcode(op),
            // a record that runs past the end: a file cut short, if its length is one a
            // record can have (random bytes would pass on their opcode alone half the time,
            // but their length is a random 64-bit number)
            None => {
                known_opcode(self.b[pos])
                    && u64_at(self.b, pos + 1).is_none_or(|n| n <= 2 * CHUNK_LIMIT)
            }
        }
    }

    /// Why no record starts at `pos`, in words.
    fn what_is_at(&self, pos: usize) -> String {
        let b = self.b;
        match (b.get(pos), u64_at(b, pos + 1)) {
            (Some(&op), Some(n)) if known_opcode(op) => format!(
                "a {} record (opcode {op:#04x}) at byte {pos} declares {n} bytes, more than the file holds",
                opcode_name(op)
            ),
            (Some(&op), _) => format!("opcode {op:#04x} at byte {pos} is no MCAP record"),
            (None, _) => format!("the file ends at byte {pos}"),
        }
    }

    /// The next offset after `from` where the walk can go on: an intact chunk (proved by its
    /// CRC), a data-end record, or a footer followed by the end magic.
    fn resync(&mut self, from: usize) -> Option<(usize, Option<ChunkContent>)> {
        let b = self.b;
        let mut q = from;
        while q + PREFIX <= b.len() {
            match b[q] {
                OP_CHUNK => {
                    if let Some((_, body)) = self.record_at(q)
                        && let Ok(h) = chunk_header(&b[body.clone()])
                        && h.crc != 0
                        && matches!(h.compression, "" | "zstd" | "lz4")
                        && h.start <= h.end
                        && let Ok(c) = self.read_chunk(&b[body.clone()])
                    {
                        return Some((q, Some(c)));
                    }
                }
                OP_DATA_END if u64_at(b, q + 1) == Some(4) && self.plausible_at(q + PREFIX + 4) => {
                    return Some((q, None));
                }
                OP_METADATA => {
                    // no checksum: taken when it parses to its last byte and a record follows
                    if let Some((_, body)) = self.record_at(q)
                        && parse_metadata(&b[body.clone()]).is_some()
                        && self.plausible_at(body.end)
                    {
                        return Some((q, None));
                    }
                }
                OP_FOOTER => {
                    let end = q + PREFIX + 20;
                    if u64_at(b, q + 1) == Some(20)
                        && b.get(end..end + 8).is_some_and(|m| m == mcap::MAGIC)
                    {
                        return Some((q, None));
                    }
                }
                _ => {}
            }
            q += 1;
        }
        None
    }

    fn walk(&mut self) {
        let b = self.b;
        let mut pos = if b.starts_with(mcap::MAGIC) {
            mcap::MAGIC.len()
        } else if b.len() >= 8 && self.record_at(8).is_some_and(|(op, _)| op == OP_HEADER) {
            self.damage(0..8, "the start magic is damaged".into());
            8
        } else {
            match self.resync(0) {
                Some((q, _)) => {
                    self.damage(0..q, "the start of the file is not MCAP".into());
                    q
                }
                None => return,
            }
        };
        let mut pending_chunk: Option<ChunkContent> = None;
        while pos < b.len() {
            if self.footer_seen {
                if self.b[pos..].starts_with(mcap::MAGIC) || mcap::MAGIC.starts_with(&b[pos..]) {
                    self.end_magic(pos);
                    return;
                }
                // no end magic after the footer: chunks may still follow (a file appended to)
                match self.resync(pos) {
                    Some((q, c)) => {
                        self.damage(pos..q, "no end magic after the footer".into());
                        self.footer_seen = false;
                        pos = q;
                        pending_chunk = c;
                        continue;
                    }
                    None => {
                        self.end_magic(pos);
                        return;
                    }
                }
            }
            let Some((op, body)) = self.record_at(pos) else {
                // the declared length runs past the end: damage, or a file cut short
                match self.resync(pos + 1) {
                    Some((q, c)) => {
                        let what = self.what_is_at(pos);
                        self.damage(pos..q, what);
                        pos = q;
                        pending_chunk = c;
                        continue;
                    }
                    None => {
                        if known_opcode(b[pos]) {
                            self.health.cut_short = Some(CutShort {
                                at: self.len,
                                partial: Some(pos as u64..self.len),
                                last_s: None,
                            });
                        } else {
                            self.damage(
                                pos..b.len(),
                                format!(
                                    "unreadable to the end (opcode {:#04x} is no MCAP record)",
                                    b[pos]
                                ),
                            );
                        }
                        return;
                    }
                }
            };
            let next = body.end;
            if !known_opcode(op) {
                match self.resync(pos + 1) {
                    Some((q, c)) => {
                        self.damage(
                            pos..q,
                            format!("opcode {op:#04x} at byte {pos} is no MCAP record"),
                        );
                        pos = q;
                        pending_chunk = c;
                    }
                    None => {
                        self.damage(
                            pos..b.len(),
                            format!(
                                "opcode {op:#04x} at byte {pos} is no MCAP record, and no intact chunk follows"
                            ),
                        );
                        return;
                    }
                }
                continue;
            }
            let body_bytes = &b[body.clone()];
            let result: Result<(), String> = match op {
                OP_HEADER => {
                    let mut c = Cur::new(body_bytes);
                    match (c.string(), c.string()) {
                        (Some(profile), Some(library)) => {
                            self.ours = library.starts_with("endobridge")
                                || profile.starts_with("endobridge");
                            Ok(())
                        }
                        _ => Err("the header record is damaged".into()),
                    }
                }
                OP_CHUNK => {
                    let content = match pending_chunk.take() {
                        Some(c) => Ok(c),
                        None => self.read_chunk(body_bytes),
                    };
                    match content {
                        Ok(c) => {
                            self.take_chunk(pos, next, c);
                            Ok(())
                        }
                        Err(e) => Err(e),
                    }
                }
                OP_CHANNEL => {
                    if let Some((id, topic)) = parse_channel(body_bytes) {
                        self.loose_channels.entry(id).or_insert(topic);
                        Ok(())
                    } else {
                        Err("a channel record is damaged".into())
                    }
                }
                OP_MESSAGE => match parse_message(body_bytes) {
                    // an unchunked file: no checksum protects these
                    Some(m) => {
                        self.place(owned(m));
                        Ok(())
                    }
                    None => Err("a message record is damaged".into()),
                },
                OP_METADATA => match parse_metadata(body_bytes) {
                    Some((name, m)) => {
                        if name == "endobridge" && self.metadata.is_none() {
                            self.metadata = Some(m);
                        }
                        Ok(())
                    }
                    None => Err("a metadata record is damaged (the calibration and scene hash it holds are lost)".into()),
                },
                OP_DATA_END => {
                    if self.data_end.is_none() {
                        self.data_end = Some(pos);
                        self.check_data_crc(pos, body_bytes);
                    }
                    Ok(())
                }
                OP_FOOTER => {
                    self.check_summary_crc(pos, body_bytes);
                    self.footer_seen = true;
                    Ok(())
                }
                _ => Ok(()),
            };
            match result {
                Ok(()) if self.plausible_at(next) => pos = next,
                Ok(()) => {
                    // what follows is no record: the damage is there, if this record's
                    // length is proved (by a checksum, or by its fields filling it exactly),
                    // else the length of this one may be what is damaged
                    let verified = op == OP_CHUNK || exact(op, body_bytes);
                    let start = if verified { next } else { pos };
                    let what = self.what_is_at(next);
                    match self.resync(if verified { next } else { pos + 1 }) {
                        Some((q, c)) => {
                            self.damage(start..q, what);
                            pos = q;
                            pending_chunk = c;
                        }
                        None if self.footer_seen => pos = next,
                        None => {
                            self.damage(start..b.len(), format!("{what}; no intact chunk follows"));
                            return;
                        }
                    }
                }
                Err(what) => {
                    if self.plausible_at(next) {
                        self.damage(pos..next, what);
                        pos = next;
                    } else {
                        // the length may be part of the damage: look for the next intact chunk
                        match self.resync(pos + 1) {
                            Some((q, c)) => {
                                self.damage(pos..q, what);
                                pos = q;
                                pending_chunk = c;
                            }
                            None => {
                                self.damage(
                                    pos..b.len(),
                                    format!("{what}; no intact chunk follows"),
                                );
                                return;
                            }
                        }
                    }
                }
            }
        }
        // the file ends at a record boundary: before its footer, or right after it (no end
        // magic)
        if self.health.cut_short.is_none() {
            self.health.cut_short = Some(CutShort {
                at: self.len,
                partial: None,
                last_s: None,
            });
        }
    }

    fn end_magic(&mut self, pos: usize) {
        let b = self.b;
        let rest = &b[pos..];
        if rest.starts_with(mcap::MAGIC) {
            if rest.len() > 8 {
                self.damage(
                    pos + 8..b.len(),
                    "bytes after the end magic (appended to the file)".into(),
                );
            }
        } else if mcap::MAGIC.starts_with(rest) {
            self.health.cut_short = Some(CutShort {
                at: self.len,
                partial: Some(pos as u64..self.len),
                last_s: None,
            });
        } else {
            self.damage(pos..b.len(), "the end magic is damaged".into());
        }
    }

    fn check_data_crc(&mut self, pos: usize, body: &[u8]) {
        let Some(saved) = Cur::new(body).u32() else {
            return;
        };
        if saved == 0 || !self.health.damage.is_empty() {
            return; // no checksum written, or the damage is already named
        }
        let calculated = crc32fast::hash(&self.b[..pos]);
        if calculated != saved {
            self.health.damage.push(Damage {
                bytes: 0..pos as u64,
                what: "the data section does not match its checksum, though every chunk in it read intact: records outside the chunks were moved, repeated or changed (the replay uses each message once, in time order)".into(),
                skipped: 0,
                gap_s: (None, None),
            });
        }
    }

    fn check_summary_crc(&mut self, pos: usize, body: &[u8]) {
        let mut c = Cur::new(body);
        let (Some(start), Some(_), Some(saved)) = (c.u64(), c.u64(), c.u32()) else {
            return;
        };
        let start = match self.data_end {
            Some(d) => d + PREFIX + 4,
            None => start as usize,
        };
        let end = pos + PREFIX + 16;
        if saved == 0 || start == 0 || start > pos || end > self.b.len() {
            return;
        }
        if crc32fast::hash(&self.b[start..end]) != saved {
            self.health.damage.push(Damage {
                bytes: start as u64..(pos + PREFIX + 20) as u64,
                what: "the summary (the file's index, which the replay does not need) does not match its checksum".into(),
                skipped: 0,
                gap_s: (None, None),
            });
        }
    }

    /// Decompress and check one chunk, all or nothing.
    fn read_chunk(&mut self, body: &[u8]) -> Result<ChunkContent, String> {
        let h = chunk_header(body)?;
        if !matches!(h.compression, "" | "zstd" | "lz4") {
            return Err(format!(
                "its compression `{}` is not one this build reads (zstd, lz4 or none)",
                h.compression.escape_default()
            ));
        }
        if h.uncompressed > CHUNK_LIMIT {
            return Err(format!(
                "it declares {} bytes decompressed, more than the {} MiB a chunk may have",
                h.uncompressed,
                CHUNK_LIMIT >> 20
            ));
        }
        if !h.compression.is_empty()
            && h.uncompressed > h.compressed.saturating_mul(MAX_CHUNK_RATIO).max(1 << 20)
        {
            return Err(format!(
                "it declares {} bytes decompressed from {}, more than {MAX_CHUNK_RATIO} times as many",
                h.uncompressed, h.compressed
            ));
        }
        if h.compression.is_empty() && h.uncompressed != h.compressed {
            return Err(format!(
                "uncompressed, it declares {} bytes of records but holds {}",
                h.uncompressed, h.compressed
            ));
        }
        if self.decompressed.saturating_add(h.uncompressed) > self.budget {
            return Err(format!(
                "it would decompress to more than {MAX_EXPANSION} times the file's size in all"
            ));
        }
        let mut content = ChunkContent {
            key: (h.crc, h.uncompressed, h.start, h.end),
            ..Default::default()
        };
        let prefix = {
            let mut p = [0u8; PREFIX];
            p[0] = OP_CHUNK;
            p[1..].copy_from_slice(&(body.len() as u64).to_le_bytes());
            p
        };
        let mut feed = [&prefix[..], body];
        let mut reader = mcap::sans_io::LinearReader::new_with_options(
            mcap::sans_io::LinearReaderOptions::default()
                .with_skip_start_magic(true)
                .with_skip_end_magic(true)
                .with_prevalidate_chunk_crcs(true)
                .with_validate_chunk_crcs(true)
                .with_record_length_limit(CHUNK_LIMIT as usize),
        );
        while let Some(ev) = reader.next_event() {
            match ev {
                Ok(mcap::sans_io::LinearReadEvent::ReadRequest(need)) => {
                    let src = if feed[0].is_empty() {
                        &mut feed[1]
                    } else {
                        &mut feed[0]
                    };
                    let n = need.min(src.len());
                    reader.insert(n).copy_from_slice(&src[..n]);
                    reader.notify_read(n);
                    *src = &src[n..];
                }
                Ok(mcap::sans_io::LinearReadEvent::Record { opcode, data }) => match opcode {
                    OP_CHANNEL => match parse_channel(data) {
                        Some(c) => content.channels.push(c),
                        None => return Err("a channel record in it is damaged".into()),
                    },
                    OP_MESSAGE => match parse_message(data) {
                        Some(m) => {
                            let (channel, _, t, _) = m;
                            content.times = Some(match content.times {
                                None => (t, t),
                                Some((a, z)) => (a.min(t), z.max(t)),
                            });
                            let topic = self.chunk_channels.get(&channel).or_else(|| {
                                content
                                    .channels
                                    .iter()
                                    .find(|c| c.0 == channel)
                                    .map(|c| &c.1)
                            });
                            // only /rig/rx is kept (and what may turn out to be it)
                            if topic.is_none_or(|t| t == "/rig/rx") {
                                content.messages.push(owned(m));
                            }
                        }
                        None => return Err("a message record in it is damaged".into()),
                    },
                    _ => {}
                },
                Err(e) => return Err(describe_chunk_error(&e)),
            }
        }
        Ok(content)
    }

    fn take_chunk(&mut self, pos: usize, next: usize, c: ChunkContent) {
        if let Some(&first) = self.seen_chunks.get(&c.key) {
            self.damage(
                pos..next,
                format!("this chunk repeats the chunk at byte {first}: skipped"),
            );
            return;
        }
        self.seen_chunks.insert(c.key, pos as u64);
        self.decompressed = self.decompressed.saturating_add(c.key.1);
        self.health.chunks += 1;
        for (id, topic) in c.channels {
            self.chunk_channels.entry(id).or_insert(topic);
        }
        if let Some(t) = c.times {
            self.chunk_times.push((pos as u64, t));
        }
        for m in c.messages {
            self.place(m);
        }
    }

    fn place(&mut self, m: Msg) {
        match self.chunk_channels.get(&m.channel) {
            Some(t) if t == "/rig/rx" => self.rx.push(m),
            Some(_) => {}
            None => self.pending.push(m),
        }
    }

    fn finish(mut self, file: &str) -> Result<Recording, SessionError> {
        // channels: checksummed records first, then the summary's copies, then the channel
        // table endobridge writes into its metadata, then endobridge's fixed layout
        let mut topics: HashMap<u16, String> = self.loose_channels.clone();
        topics.extend(self.chunk_channels.drain());
        if topics.is_empty() {
            if let Some(t) = self.metadata.as_ref().and_then(|m| m.get("channels")) {
                for part in t.split(',') {
                    if let Some((id, topic)) = part.split_once('=')
                        && let Ok(id) = id.trim().parse::<u16>()
                    {
                        topics.insert(id, topic.trim().to_string());
                    }
                }
            } else if self.ours || self.metadata.is_some() {
                topics.insert(super::RX_CHANNEL, "/rig/rx".into());
            }
            if !topics.is_empty() && !self.pending.is_empty() {
                self.health.notes.push(
                    "every channel record is lost: /rig/rx is taken from endobridge's channel table"
                        .into(),
                );
            }
        }
        let mut unknown: BTreeMap<u16, u64> = BTreeMap::new();
        for m in std::mem::take(&mut self.pending) {
            match topics.get(&m.channel).map(String::as_str) {
                Some("/rig/rx") => self.rx.push(m),
                Some(_) => {}
                None => *unknown.entry(m.channel).or_default() += 1,
            }
        }
        for (ch, n) in unknown {
            self.health.notes.push(format!(
                "{n} messages on channel {ch}, whose channel record is lost, are not replayed"
            ));
        }
        self.rx.sort_by_key(|m| (m.log_time, m.sequence));
        let before = self.rx.len();
        self.rx.dedup_by(|a, b| {
            a.log_time == b.log_time && a.sequence == b.sequence && a.data == b.data
        });
        if self.rx.len() < before {
            self.health.notes.push(format!(
                "{} repeated messages dropped (the same message twice in the file)",
                before - self.rx.len()
            ));
        }
        if self.health.chunks == 0
            && self.rx.is_empty()
            && self.metadata.is_none()
            && !self.ours
            && !self.b.starts_with(mcap::MAGIC)
        {
            return Err(SessionError {
                file: file.to_string(),
                msg: "not an MCAP recording (bad magic, and no intact MCAP record in it)".into(),
            });
        }
        // where each damaged part sits in session time
        let t0 = self.rx.first().map(|m| m.log_time);
        let t0_all = self
            .chunk_times
            .iter()
            .map(|c| c.1.0)
            .min()
            .into_iter()
            .chain(t0)
            .min();
        let s = |t: u64| t0_all.map(|z| t.saturating_sub(z) as f64 / 1e9);
        for d in &mut self.health.damage {
            let before = self
                .chunk_times
                .iter()
                .filter(|c| c.0 < d.bytes.start)
                .map(|c| c.1.1)
                .max();
            let after = self
                .chunk_times
                .iter()
                .filter(|c| c.0 >= d.bytes.end)
                .map(|c| c.1.0)
                .min();
            if d.skipped == 0 {
                continue;
            }
            d.gap_s = (before.and_then(s), after.and_then(s));
        }
        if let Some(c) = &mut self.health.cut_short {
            c.last_s = self.chunk_times.iter().map(|c| c.1.1).max().and_then(s);
        }
        if self.metadata.is_none() && !self.rx.is_empty() {
            self.health.notes.push(
                "its endobridge metadata (protocol, calibration, scene hash) is lost: the configuration's calibration is used".into(),
            );
        }
        let rx = self
            .rx
            .into_iter()
            .map(|m| (m.log_time / 1000, m.data))
            .collect();
        Ok(Recording {
            rx,
            metadata: self.metadata.unwrap_or_default(),
            health: self.health,
        })
    }
}

/// Do the record's fields fill its body exactly? (Where they do, its length is right.)
fn exact(op: u8, body: &[u8]) -> bool {
    let mut c = Cur::new(body);
    let parsed = match op {
        OP_HEADER => c.string().and(c.string()).is_some(),
        OP_SCHEMA => (|| {
            c.u16()?;
            c.string()?;
            c.string()?;
            let n = c.u32()? as usize;
            c.take(n)
        })()
        .is_some(),
        OP_CHANNEL => {
            parse_channel(body).is_some_and(|_| {
                // parse_channel reads to the end of the map; the map is the last field
                true
            }) && channel_len(body) == Some(body.len())
        }
        OP_MESSAGE_INDEX => (|| {
            c.u16()?;
            let n = c.u32()? as usize;
            n.is_multiple_of(16).then_some(())?;
            c.take(n)
        })()
        .is_some(),
        OP_METADATA => return parse_metadata(body).is_some(),
        OP_DATA_END => return body.len() == 4,
        OP_FOOTER => return body.len() == 20,
        _ => return false,
    };
    parsed && c.at == body.len()
}

/// The length a channel record's fields take.
fn channel_len(b: &[u8]) -> Option<usize> {
    let mut c = Cur::new(b);
    c.u16()?;
    c.u16()?;
    c.string()?;
    c.string()?;
    c.map()?;
    Some(c.at)
}

/// A metadata record, parsed to its last byte: (name, map).
fn parse_metadata(b: &[u8]) -> Option<(&str, BTreeMap<String, String>)> {
    let mut c = Cur::new(b);
    let name = c.string()?;
    let m = c.map()?;
    (c.at == b.len()).then_some((name, m))
}

fn parse_channel(b: &[u8]) -> Option<(u16, String)> {
    let mut c = Cur::new(b);
    let id = c.u16()?;
    let _schema = c.u16()?;
    let topic = c.string()?.to_string();
    let _encoding = c.string()?;
    let _meta = c.map()?;
    Some((id, topic))
}

/// A message record: (channel, sequence, log time, data).
fn parse_message(b: &[u8]) -> Option<(u16, u32, u64, &[u8])> {
    let mut c = Cur::new(b);
    let channel = c.u16()?;
    let sequence = c.u32()?;
    let log_time = c.u64()?;
    let _publish = c.u64()?;
    Some((channel, sequence, log_time, c.rest()))
}

fn owned((channel, sequence, log_time, data): (u16, u32, u64, &[u8])) -> Msg {
    Msg {
        channel,
        sequence,
        log_time,
        data: data.to_vec(),
    }
}

fn describe_chunk_error(e: &mcap::McapError) -> String {
    use mcap::McapError as E;
    match e {
        E::BadChunkCrc { .. } => "its checksum does not match (the bytes in it changed)".into(),
        E::DecompressionError(m) => format!("it does not decompress ({m})"),
        E::UnexpectedEoc | E::UnexpectedEof => "it ends in the middle of a record".into(),
        E::RecordTooLarge { len, .. } => format!("a record in it declares {len} bytes"),
        E::ChunkTooLarge(n) => format!("it declares {n} bytes"),
        other => {
            let mut s = other.to_string();
            let mut src = std::error::Error::source(other);
            while let Some(e) = src {
                s.push_str(&format!(": {e}"));
                src = e.source();
            }
            format!("it cannot be read ({s})")
        }
    }
}
