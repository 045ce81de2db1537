//! Replay: a recorded session's received bytes through the real link core and haptic path,
//! on the recording's clock (as fast as possible, or at the recorded pace). The same bytes
//! give the same contacts as the live run did: the tests hold live and replay to that.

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
pub fn replay<H>(
    chunks: &[(u64, Vec<u8>)],
    link: LinkConfig,
    on_frame: &mut H,
    realtime: bool,
) -> ReplayReport
where
    H: FnMut(FrameContext) -> Option<Message>,
{
    let mut core = LinkCore::new(link, None);
    let mut report = ReplayReport::default();
    let Some(&(t0, _)) = chunks.first() else {
        return report;
    };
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
    for (t, data) in chunks {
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
        let mut out: Vec<Vec<u8>> = Vec::new();
        core.on_bytes(now, data, on_frame, &|| now, |w| {
            out.push(w.to_vec());
            true
        });
        for w in &out {
            take(w, &mut report);
        }
    }
    report.counters = core.supervisor.counters;
    report.tx_digest = digest.finalize();
    report.span_s = (chunks.last().map(|c| c.0).unwrap_or(t0) - t0) as f64 / 1e6;
    report.took_s = wall.elapsed().as_secs_f64();
    report
}
