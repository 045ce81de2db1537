//! Recorded sessions: the MCAP recorder beside the rig path (never blocking it), a recording
//! cut short, replay through the real link core, and the recorded fixtures.

use endobridge::rig::link::LinkConfig;
use endobridge::rig::transport::{FrameContext, LinkCore};
use endobridge::session::{Event, Recorder, SessionInfo, read_rx};
use endobridge_protocol::*;

fn wire(seq: u16, m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(seq, seq as u64 * 1000, m, &mut out).unwrap();
    out[..n].to_vec()
}

fn answer(ctx: FrameContext) -> Option<Message> {
    match ctx.frame.message {
        Message::RigSample(_) => Some(Message::Contact(Contact {
            answers_seq: ctx.frame.header.seq,
            ..Default::default()
        })),
        _ => None,
    }
}

/// Replay chunks through a fresh link core on their own clock; returns the bytes sent back.
fn replay(chunks: &[(u64, Vec<u8>)]) -> (Vec<u8>, endobridge::rig::link::LinkCounters) {
    let mut core = LinkCore::new(LinkConfig::default(), None);
    let mut out = Vec::new();
    let mut h = answer;
    for (t, data) in chunks {
        core.supervisor.tick(*t);
        core.on_bytes(*t, data, &mut h, &|| *t, |w| {
            out.extend_from_slice(w);
            true
        });
    }
    (out, core.supervisor.counters)
}

#[test]
fn record_then_read_back_and_replay_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let rec = Recorder::start(
        &path,
        &SessionInfo {
            calibration_toml: "rig = \"test\"".into(),
            scene_hash: "abc".into(),
        },
        10_000,
    )
    .unwrap();
    let mut sent = Vec::new();
    for i in 0..500u16 {
        let m = if i == 0 {
            endobridge_sim::hello()
        } else {
            Message::RigSample(RigSample {
                insertion_counts: i as i32,
                ..Default::default()
            })
        };
        let w = wire(i, &m);
        rec.handle.record(Event::Rx {
            host_us: 1_000 * i as u64,
            bytes: w.clone().into(),
        });
        sent.push((1_000 * i as u64, w));
    }
    assert_eq!(rec.handle.dropped(), 0);
    let written = rec.finish().written;
    assert_eq!(written, 500);
    let (chunks, meta) = read_rx(&path).unwrap();
    assert_eq!(chunks, sent);
    assert_eq!(meta.get("scene_hash").map(String::as_str), Some("abc"));
    let protocol = format!("{PROTOCOL_MAJOR}.{PROTOCOL_MINOR}");
    assert_eq!(meta.get("protocol"), Some(&protocol));
    let (a, ca) = replay(&chunks);
    let (b, _) = replay(&chunks);
    assert_eq!(a, b, "same input bytes, same contact bytes");
    assert_eq!(ca.samples, 499);
}

#[test]
fn a_recording_cut_short_keeps_what_was_flushed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let rec = Recorder::start(&path, &SessionInfo::default(), 100_000).unwrap();
    for i in 0..3000u16 {
        rec.handle.record(Event::Rx {
            host_us: i as u64 * 1000,
            bytes: wire(
                i,
                &Message::Heartbeat(Heartbeat {
                    uptime_ms: i as u32,
                }),
            )
            .into(),
        });
    }
    assert!(!rec.finish().failed());
    let full = std::fs::read(&path).unwrap();
    // kill -9 in the middle: only a prefix of the file exists
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() * 2 / 3]).unwrap();
    let (chunks, _) = read_rx(&cut).unwrap();
    assert!(
        chunks.len() > 1000 && chunks.len() < 3000,
        "{} chunks survive",
        chunks.len()
    );
    for (k, (t, _)) in chunks.iter().enumerate() {
        assert_eq!(*t, k as u64 * 1000, "a prefix, in order");
    }
    assert!(read_rx(&dir.path().join("absent.mcap")).is_err());
    std::fs::write(dir.path().join("junk.mcap"), b"not mcap").unwrap();
    assert!(
        read_rx(&dir.path().join("junk.mcap"))
            .unwrap_err()
            .to_string()
            .contains("not an MCAP")
    );
}

#[test]
fn a_full_queue_drops_and_counts_instead_of_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let rec = Recorder::start(&dir.path().join("q.mcap"), &SessionInfo::default(), 4).unwrap();
    let big = vec![7u8; 100_000];
    for i in 0..2000u64 {
        rec.handle.record(Event::Rx {
            host_us: i,
            bytes: big.clone().into(),
        });
    }
    assert!(
        rec.handle.dropped() > 0,
        "the writer cannot keep up with 200 MB at once"
    );
    assert!(!rec.finish().failed());
}

#[test]
fn recorded_fixtures_replay_as_recorded() {
    // tests/fixtures/*.bin: byte streams the simulator wrote (`endobridge-sim record`), fed in
    // 42-byte reads as a serial port would deliver them; *.expect holds the counters. The
    // clean one is counted by hand (Hello + 400 samples); the rough one was checked by hand
    // against the simulator's fault counts (801 frames + 4 duplicates − 4 bit flips − 2 dropped
    // bytes − 1 wrong version = 798) and pins the error count (of its 797 samples, the 4
    // duplicates and the 6 that a reorder made arrive late are not answered: 787);
    // hard_cases.bin is every golden
    // vector of protocol/vectors in a row, its counts taken from the vectors' own results
    // (SPEC.md 1.1 revision 2: its unknown id and its bad payload are frames of the link, not
    // decode errors).
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) != Some("bin") {
            continue;
        }
        let bytes = std::fs::read(&p).unwrap();
        let chunks: Vec<(u64, Vec<u8>)> = bytes
            .chunks(42)
            .enumerate()
            .map(|(i, c)| (i as u64 * 1000, c.to_vec()))
            .collect();
        let (_, c) = replay(&chunks);
        let expect = std::fs::read_to_string(p.with_extension("expect")).unwrap();
        let line = format!(
            "frames={} samples={} decode_errors={} version_errors={}",
            c.frames, c.samples, c.decode_errors, c.version_errors
        );
        assert_eq!(line, expect.trim(), "{}", p.display());
        checked += 1;
    }
    assert!(checked >= 3, "fixtures missing in {}", dir.display());
}
