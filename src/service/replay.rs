//! Replay: a recorded session's received bytes through the real link core and haptic path,
//! on the recording's clock (as fast as possible, or at the recorded pace). The same bytes
//! give the same contacts as the live run did: the tests hold live and replay to that.
//!
//! The pieces come from `session::read` (an MCAP recording's `/rig/rx`) or `session::raw`
//! (a `.bin` stream) and are borrowed, never copied: a raw stream replays from the file's
//! bytes as read. Where frames fail to decode, the report says in which pieces.

use crate::rig::link::{LinkConfig, LinkCounters};
use crate::rig::transport::{FrameContext, LinkCore};
use endobridge_protocol::{Contact, Decoder, Message};

#[derive(Clone, Debug, Default)]
pub struct ReplayReport {
    pub counters: LinkCounters,
    /// Every Contact sent, in order (answers and zero-force frames alike).
    pub contacts: Vec<Contact>,
    /// Frames sent in all (handshake answers and errors included).
    pub sent: usize,
    /// CRC-32 of every sent frame's bytes.
    pub tx_digest: u32,
    pub span_s: f64,
    pub took_s: f64,
    /// Pieces replayed.
    pub pieces: usize,
    /// Where frames were refused by the decoder: (piece index, its time in µs, frames
    /// refused in it), in order; at most [`UNDECODED_KEPT`] entries.
    pub undecoded: Vec<(usize, u64, u64)>,
    /// The counters once a second of the recording's clock (`COUNTERS_US`), as the daemon
    /// records them on `/rig/link`: (µs from the start, counters).
    pub counters_over_time: Vec<(u64, LinkCounters)>,
}

/// How many places of undecodable frames a report keeps (the counters count them all).
pub const UNDECODED_KEPT: usize = 10_000;

/// A piece of received bytes with its host time: `(u64, Vec<u8>)`, `(u64, &[u8])` or a
/// reference to either.
pub trait Piece {
    fn at_us(&self) -> u64;
    fn bytes(&self) -> &[u8];
}

impl<B: AsRef<[u8]>> Piece for (u64, B) {
    fn at_us(&self) -> u64 {
        self.0
    }
    fn bytes(&self) -> &[u8] {
        self.1.as_ref()
    }
}

impl<P: Piece + ?Sized> Piece for &P {
    fn at_us(&self) -> u64 {
        (**self).at_us()
    }
    fn bytes(&self) -> &[u8] {
        (**self).bytes()
    }
}

/// CRC-32 of contact payloads (the fields, little-endian): what "the same contacts" means
/// between a live run, whose frame headers carry host times, and a replay.
pub fn contact_digest(contacts: &[Contact]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    for c in contacts {
        h.update(&c.answers_seq.to_le_bytes());
        h.update(&[c.flags]);
        h.update(&c.depth_um.to_le_bytes());
        for n in c.normal_q15 {
            h.update(&n.to_le_bytes());
        }
        h.update(&c.force_mn.to_le_bytes());
    }
    h.finalize()
}

/// Replay `chunks` (host µs, bytes) through a fresh link core and `on_frame`.
pub fn replay<I, H>(chunks: I, link: LinkConfig, on_frame: &mut H, realtime: bool) -> ReplayReport
where
    I: IntoIterator,
    I::Item: Piece,
    H: FnMut(FrameContext) -> Option<Message>,
{
    let mut core = LinkCore::new(link, None);
    let mut report = ReplayReport::default();
    let mut chunks = chunks.into_iter().peekable();
    let Some(t0) = chunks.peek().map(|c| c.at_us()) else {
        return report;
    };
    let mut t_last = t0;
    let mut digest = crc32fast::Hasher::new();
    let mut dec = Decoder::new();
    let wall = std::time::Instant::now();
    let mut take = |w: &[u8], report: &mut ReplayReport| {
        report.sent += 1;
        digest.update(w);
        dec.push_slice(w, |r| {
            if let Ok(f) = r
                && let Message::Contact(c) = f.message
            {
                report.contacts.push(c);
            }
        });
    };
    for (k, piece) in chunks.enumerate() {
        let t = piece.at_us();
        t_last = t;
        let now = t.saturating_sub(t0);
        if realtime
            && let Some(wait) = std::time::Duration::from_micros(now).checked_sub(wall.elapsed())
        {
            std::thread::sleep(wait);
        }
        // time passes first: a gap in the recording makes the link stale before the next bytes
        if let Some(w) = core.tick(now) {
            take(&w, &mut report);
        }
        if let Some(c) = core.counters_due(now) {
            report.counters_over_time.push((now, c));
        }
        let mut out: Vec<Vec<u8>> = Vec::new();
        let refused = core.supervisor.counters.decode_errors;
        core.on_bytes(now, piece.bytes(), on_frame, &|| now, |w| {
            out.push(w.to_vec());
            true
        });
        let refused = core.supervisor.counters.decode_errors - refused;
        if refused > 0 && report.undecoded.len() < UNDECODED_KEPT {
            report.undecoded.push((k, t, refused));
        }
        report.pieces = k + 1;
        for w in &out {
            take(w, &mut report);
        }
    }
    report.counters = core.supervisor.counters;
    report.tx_digest = digest.finalize();
    report.span_s = t_last.saturating_sub(t0) as f64 / 1e6;
    report.took_s = wall.elapsed().as_secs_f64();
    report
}
