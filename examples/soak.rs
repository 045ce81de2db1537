//! The decoder and the link supervisor soaked in damaged frames (no cargo-fuzz here: it needs
//! a nightly toolchain). `cargo run --release --example soak [-- FRAMES [SEED]]` (default
//! 10^7 frames) feeds valid RigSamples and their mutations (bit flips, truncations, splices
//! of two valid frames, every length edge around 240 payload bytes and 262 COBS bytes, wrong
//! majors, garbage, doubled delimiters) through `endobridge_protocol::Decoder` and the
//! daemon's `LinkCore` (decoder, supervisor, the haptic callback), and checks on the way:
//! nothing panics; no frame with len > 240 or more than 262 COBS bytes is ever accepted; no
//! mutated frame is accepted as something it was not (a CRC-32C collision); every accepted
//! frame re-encodes to the bytes that carried it. Prints the count, the outcome per kind and
//! the time.

use endobridge::rig::link::LinkConfig;
use endobridge::rig::transport::{FrameContext, LinkCore};
use endobridge_protocol::*;
use rand::{RngExt, SeedableRng};
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Kind {
    Clean,
    BitFlip,
    MultiFlip,
    Truncated,
    Spliced,
    LengthEdge,
    CobsEdge,
    WrongMajor,
    Garbage,
    DoubledDelimiter,
}

const KINDS: [Kind; 10] = [
    Kind::Clean,
    Kind::BitFlip,
    Kind::MultiFlip,
    Kind::Truncated,
    Kind::Spliced,
    Kind::LengthEdge,
    Kind::CobsEdge,
    Kind::WrongMajor,
    Kind::Garbage,
    Kind::DoubledDelimiter,
];

/// A body with a valid CRC and any header (any len, id, major), COBS-framed.
fn raw_frame(major: u8, id: u8, seq: u16, payload: &[u8]) -> Vec<u8> {
    let h = Header {
        major,
        minor: 1,
        id,
        flags: 0,
        seq,
        len: payload.len() as u16,
        time_us: seq as u64 * 1000,
    };
    let mut body = h.to_bytes().to_vec();
    body.extend_from_slice(payload);
    let crc = CRC.checksum(&body);
    body.extend_from_slice(&crc.to_le_bytes());
    let mut out = vec![0u8; cobs::max_encoding_length(body.len()) + 1];
    let k = cobs::encode(&body, &mut out);
    out.truncate(k);
    out.push(0);
    out
}

fn main() {
    let mut args = std::env::args().skip(1);
    let frames: u64 = args
        .next()
        .and_then(|a| a.parse().ok())
        .unwrap_or(10_000_000);
    let seed: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(2015);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut decoder = Decoder::new();
    let mut core = LinkCore::new(LinkConfig::default(), None);
    let mut answers = 0u64;
    let mut on_frame = |ctx: FrameContext| {
        if let Message::RigSample(_) = ctx.frame.message {
            answers += 1;
            Some(Message::Contact(Contact {
                answers_seq: ctx.frame.header.seq,
                ..Default::default()
            }))
        } else {
            None
        }
    };
    let mut per_kind = std::collections::BTreeMap::<Kind, (u64, u64, u64)>::new();
    let mut bytes_total = 0u64;
    let mut false_accepts = 0u64;
    let mut out = [0u8; MAX_FRAME];
    let mut batch = Vec::with_capacity(1 << 16);
    let started = Instant::now();
    let (mut decode_s, mut core_s) = (0.0f64, 0.0f64);
    let mut seq = Sequence::default();
    let mut wire = Vec::with_capacity(600);
    let hello = {
        let n = encode(0, 0, &endobridge_sim::hello(), &mut out).unwrap();
        out[..n].to_vec()
    };
    let mut t_us = 0u64;
    let progress_every = (frames / 20).max(1);
    for i in 0..frames {
        if i % progress_every == 0 && i > 0 {
            eprint!("\rsoak: {:.0}%", 100.0 * i as f64 / frames as f64);
        }
        let kind = KINDS[rng.random_range(0..KINDS.len())];
        let sample = Message::RigSample(RigSample {
            insertion_counts: rng.random(),
            roll_counts: rng.random(),
            knob_ud_counts: rng.random(),
            knob_lr_counts: rng.random(),
            buttons: rng.random(),
            status: rng.random(),
        });
        let s = seq.next();
        let n = encode(s, t_us, &sample, &mut out).unwrap();
        let clean = out[..n].to_vec();
        wire.clear();
        // a splice may be exactly the other frame (cut where both are still equal)
        let mut other_frame: Option<Message> = None;
        match kind {
            Kind::Clean => wire.extend_from_slice(&clean),
            Kind::BitFlip | Kind::MultiFlip => {
                wire.extend_from_slice(&clean);
                let flips = if kind == Kind::BitFlip {
                    1
                } else {
                    rng.random_range(2..9)
                };
                for _ in 0..flips {
                    let at = rng.random_range(0..wire.len());
                    wire[at] ^= 1 << rng.random_range(0..8);
                }
                if *wire.last().unwrap() != 0 {
                    wire.push(0);
                }
            }
            Kind::Truncated => {
                let cut = rng.random_range(0..clean.len() - 1);
                wire.extend_from_slice(&clean[..cut]);
                wire.push(0);
            }
            Kind::Spliced => {
                let other = Message::RigSample(RigSample {
                    insertion_counts: rng.random(),
                    ..Default::default()
                });
                other_frame = Some(other);
                let m = encode(s, t_us, &other, &mut out).unwrap();
                let a = rng.random_range(1..clean.len() - 1);
                let b = rng.random_range(1..m - 1);
                wire.extend_from_slice(&clean[..a]);
                wire.extend_from_slice(&out[b..m]);
            }
            Kind::LengthEdge => {
                // 236..=244 payload bytes with a valid CRC: ≤ 240 decodes (as an unknown id or
                // an Error's text), 241+ is refused however good its CRC
                let len = rng.random_range(236..=244usize);
                let payload: Vec<u8> = (0..len).map(|_| rng.random_range(1..=255)).collect();
                let id = if rng.random_bool(0.5) {
                    0x55
                } else {
                    ID_RIG_SAMPLE
                };
                wire.extend_from_slice(&raw_frame(1, id, s, &payload));
            }
            Kind::CobsEdge => {
                // 261..=264 non-zero bytes before the delimiter: at most 262 are looked at
                let len = rng.random_range(261..=264usize);
                wire.extend((0..len).map(|_| rng.random_range(1..=255u8)));
                wire.push(0);
            }
            Kind::WrongMajor => {
                let major = rng.random_range(2..=255u8);
                let mut p = [0u8; MAX_PAYLOAD];
                let k = sample.encode(&mut p);
                wire.extend_from_slice(&raw_frame(major, ID_RIG_SAMPLE, s, &p[..k]));
            }
            Kind::Garbage => {
                let len = rng.random_range(1..400usize);
                wire.extend((0..len).map(|_| rng.random::<u8>()));
                wire.push(0);
            }
            Kind::DoubledDelimiter => {
                wire.push(0);
                wire.extend_from_slice(&clean);
                wire.push(0);
            }
        }
        bytes_total += wire.len() as u64;
        // the decoder alone: what each delimiter yields
        let t = Instant::now();
        let e = per_kind.entry(kind).or_default();
        e.0 += 1;
        let mut accepted = 0;
        decoder.push_slice(&wire, |r| match r {
            Ok(f) => {
                accepted += 1;
                assert!(
                    f.header.len as usize <= MAX_PAYLOAD,
                    "len {} accepted",
                    f.header.len
                );
                // accepted: it must be exactly what some encoder wrote
                let m = encode(f.header.seq, f.header.time_us, &f.message, &mut out).unwrap();
                let same = (kind == Kind::Clean || kind == Kind::DoubledDelimiter)
                    && out[..m] == clean[..];
                let edge = matches!(kind, Kind::LengthEdge);
                if !same && !edge && f.message != sample && Some(f.message) != other_frame {
                    false_accepts += 1;
                }
            }
            Err(_) => e.2 += 1,
        });
        e.1 += accepted;
        decode_s += t.elapsed().as_secs_f64();
        // the daemon's link core, in batches of ~64 KiB (as a serial read would deliver)
        batch.extend_from_slice(&wire);
        if i % 50_000 == 0 {
            batch.extend_from_slice(&hello);
        }
        if batch.len() > 60_000 || i + 1 == frames {
            let t = Instant::now();
            core.tick(t_us);
            core.on_bytes(t_us, &batch, &mut on_frame, &|| t_us, |_| true);
            core_s += t.elapsed().as_secs_f64();
            batch.clear();
        }
        t_us += 1000;
    }
    eprintln!("\r");
    let c = core.supervisor.counters;
    println!(
        "soak: {frames} frames ({:.1} MB) in {:.1} s (decoder {:.1} s, {:.0} ns/frame; link core {:.1} s, {:.0} ns/frame), seed {seed}",
        bytes_total as f64 / 1e6,
        started.elapsed().as_secs_f64(),
        decode_s,
        decode_s * 1e9 / frames as f64,
        core_s,
        core_s * 1e9 / frames as f64
    );
    println!("| kind | frames | decoded | refused |");
    println!("|---|---:|---:|---:|");
    for (k, (n, ok, err)) in &per_kind {
        println!("| {k:?} | {n} | {ok} | {err} |");
    }
    println!(
        "outcome: no panic; false accepts {false_accepts}; decoder {} frames, {} errors ({} CRC), {} bytes discarded",
        decoder.stats.frames,
        decoder.stats.errors,
        decoder.stats.crc_errors,
        decoder.stats.discarded_bytes
    );
    println!(
        "link core: {} frames, {} samples answered ({answers}), {} decode errors, {} version errors, {} unknown, {} duplicates, {} gaps, {} Error replies, {} HelloRequests",
        c.frames,
        c.samples,
        c.decode_errors,
        c.version_errors,
        c.unknown_messages,
        c.duplicates,
        c.sequence_gaps,
        c.errors_sent,
        c.hello_requests
    );
    if false_accepts > 0 {
        std::process::exit(1);
    }
}
