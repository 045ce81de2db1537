//! Damaged and cut-short recordings: `endobridge replay` never aborts or panics, names what
//! it skipped and where, goes on at the next intact chunk, allocates no more than the file
//! warrants, and says in its exit status that the file was damaged (3) or cut short (4).
//!
//! The recordings are made by the real recorder; the oracle for "what each chunk holds" is
//! the mcap crate's own reader on the undamaged file.

mod common;
use endobridge::session::{self, Event, Recorder, SessionInfo, read};
use endobridge_protocol::*;
use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

// ---- allocation accounting (per thread: the tests run in parallel) -------------------------

struct Counting;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static TOTAL: Cell<usize> = const { Cell::new(0) };
}

fn note(n: usize) {
    let _ = LARGEST.try_with(|m| m.set(m.get().max(n)));
    let _ = TOTAL.try_with(|t| t.set(t.get().saturating_add(n)));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(l.size());
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        note(l.size());
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        note(new);
        unsafe { System.realloc(p, l, new) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Run `f`, returning its result, the largest single allocation and all bytes allocated.
fn measured<T>(f: impl FnOnce() -> T) -> (T, usize, usize) {
    LARGEST.with(|m| m.set(0));
    TOTAL.with(|t| t.set(0));
    let r = f();
    (r, LARGEST.with(|m| m.get()), TOTAL.with(|t| t.get()))
}

// ---- a real recording and what is in it ----------------------------------------------------

fn wire(seq: u16, m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(seq, seq as u64 * 1000, m, &mut out).unwrap();
    out[..n].to_vec()
}

/// A session as the rig task records it: a Hello, then samples at 1 kHz with their
/// decoded copies, and the Contacts sent back.
fn record_session(path: &Path, samples: u16) {
    let rec = Recorder::start(
        path,
        &SessionInfo {
            calibration_toml: String::new(),
            scene_hash: "test".into(),
        },
        1 << 20,
    )
    .unwrap();
    for i in 0..=samples {
        let t = i as u64 * 1000;
        let m = if i == 0 {
            Message::Hello(Hello {
                device_id: 7,
                firmware_version: 0x010000,
                capabilities: 0,
                max_rate_hz: 1000,
                hello_nonce: 0,
            })
        } else {
            Message::RigSample(RigSample {
                insertion_counts: i as i32 * 37,
                roll_counts: (i as i32 * 11) % 4096,
                knob_ud_counts: i as i32 % 300,
                ..Default::default()
            })
        };
        rec.handle.record(Event::Rx {
            host_us: t,
            bytes: wire(i, &m).into(),
        });
        if let Message::RigSample(s) = m {
            rec.handle.record(Event::Sample {
                host_us: t,
                device_us: t,
                seq: i,
                sample: s,
            });
            let c = Contact {
                answers_seq: i,
                depth_um: (i as i32 * 13) % 900,
                force_mn: (i as u32 * 7) % 3000,
                ..Default::default()
            };
            rec.handle.record(Event::Contact {
                host_us: t + 20,
                contact: c,
            });
            rec.handle.record(Event::Tx {
                host_us: t + 20,
                bytes: wire(i, &Message::Contact(c)).into(),
            });
        }
    }
    let r = rec.finish();
    assert!(!r.failed() && r.dropped == 0, "{r}");
}

/// The undamaged file's top-level records and, for each chunk, its `/rig/rx` messages, as
/// the mcap crate reads them.
struct Fixture {
    bytes: Vec<u8>,
    /// Top-level records: (opcode, byte range with the opcode and length).
    records: Vec<(u8, std::ops::Range<usize>)>,
    /// Per chunk (in file order): the index into `records`, and its rx messages.
    chunks: Vec<(usize, session::RxBytes)>,
    /// The chunk that holds the channel records.
    channel_chunk: usize,
}

impl Fixture {
    fn all_rx(&self) -> Vec<(u64, Vec<u8>)> {
        self.chunks.iter().flat_map(|c| c.1.clone()).collect()
    }
    /// What a replay that loses chunk `k` and nothing else yields: every other chunk's bytes.
    fn rx_without_chunk(&self, k: usize) -> Vec<(u64, Vec<u8>)> {
        self.chunks
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .flat_map(|(_, c)| c.1.clone())
            .collect()
    }
    fn record_of_chunk(&self, k: usize) -> std::ops::Range<usize> {
        self.records[self.chunks[k].0].1.clone()
    }
    fn first(&self, op: u8) -> usize {
        self.records.iter().position(|r| r.0 == op).unwrap()
    }
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.mcap");
        record_session(&p, 1500);
        let bytes = std::fs::read(&p).unwrap();
        assert!(bytes.starts_with(mcap::MAGIC) && bytes.ends_with(mcap::MAGIC));
        let mut records = Vec::new();
        let mut pos = 8;
        while pos + 9 <= bytes.len() - 8 {
            let op = bytes[pos];
            let n = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
            records.push((op, pos..pos + 9 + n));
            pos += 9 + n;
        }
        assert_eq!(pos, bytes.len() - 8, "records end at the end magic");
        let mut topics = BTreeMap::new();
        let mut chunks = Vec::new();
        let mut channel_chunk = None;
        for (i, (op, r)) in records.iter().enumerate() {
            if *op != 0x06 {
                continue;
            }
            let rec = mcap::parse_record(*op, &bytes[r.start + 9..r.end]).unwrap();
            let mcap::records::Record::Chunk { header, data } = rec else {
                unreachable!()
            };
            let mut rx = Vec::new();
            for inner in mcap::read::ChunkReader::new(header, &data).unwrap() {
                match inner.unwrap() {
                    mcap::records::Record::Channel(c) => {
                        channel_chunk.get_or_insert(chunks.len());
                        topics.insert(c.id, c.topic);
                    }
                    mcap::records::Record::Message { header, data }
                        if topics.get(&header.channel_id).map(String::as_str)
                            == Some("/rig/rx") =>
                    {
                        rx.push((header.log_time / 1000, data.into_owned()));
                    }
                    _ => {}
                }
            }
            chunks.push((i, rx));
        }
        let f = Fixture {
            bytes,
            records,
            chunks,
            channel_chunk: channel_chunk.unwrap(),
        };
        assert!(
            f.chunks.iter().filter(|c| !c.1.is_empty()).count() >= 6,
            "the fixture spans several chunks: {}",
            f.chunks.len()
        );
        assert_eq!(f.all_rx().len(), 1501);
        f
    })
}

fn parse(bytes: &[u8]) -> Result<session::Recording, session::SessionError> {
    read::parse("test.mcap", bytes)
}

// ---- precise cases -------------------------------------------------------------------------

#[test]
fn an_intact_recording_reads_clean_and_whole() {
    let f = fixture();
    let r = parse(&f.bytes).unwrap();
    assert!(r.health.is_clean(), "{:?}", r.health);
    assert_eq!(r.rx, f.all_rx());
    assert_eq!(r.health.chunks, f.chunks.len());
    assert_eq!(
        r.metadata.get("scene_hash").map(String::as_str),
        Some("test")
    );
    assert_eq!(
        r.metadata.get("channels").map(String::as_str),
        Some(
            "1=/rig/rx,2=/rig/tx,3=/rig/sample,4=/rig/contact,5=/rig/clock,6=/case/state,7=/render/frame,8=/rig/link,9=/scope/world_from_tip,10=/scope/tube,11=/contact/force,12=/scene/wall,13=/scope/camera,14=/scope/state,15=/scope/world_from_base"
        )
    );
}

#[test]
fn a_damaged_chunk_in_the_middle_is_named_and_the_rest_is_replayed() {
    let f = fixture();
    let k = f.chunks.len() / 2;
    let chunk = f.record_of_chunk(k);
    let mut bytes = f.bytes.clone();
    // a byte in the middle of its compressed records
    bytes[(chunk.start + chunk.end) / 2] ^= 0x5a;
    let r = parse(&bytes).unwrap();
    assert_eq!(r.health.damage.len(), 1, "{:?}", r.health);
    let d = &r.health.damage[0];
    assert_eq!(d.bytes, chunk.start as u64..chunk.end as u64);
    assert_eq!(d.skipped, (chunk.end - chunk.start) as u64);
    assert!(
        d.what.contains("checksum") || d.what.contains("decompress"),
        "{}",
        d.what
    );
    // the replay jumps over exactly the lost chunk's time
    let lost = &f.chunks[k].1;
    let s = |t: u64| t as f64 / 1e6;
    let (a, b) = (d.gap_s.0.unwrap(), d.gap_s.1.unwrap());
    // the gap is measured on every channel (a sample's contact is recorded 20 µs after it,
    // and may be in the next chunk): from the previous chunk's last sample to the lost
    // chunk's first, and from the lost chunk's last to the next chunk's first
    let before = f.chunks[k - 1].1.last().unwrap().0;
    let after = f.chunks[k + 1].1.first().unwrap().0;
    assert!(s(before) <= a && a < s(lost[0].0), "{a} after {before} µs");
    assert!(
        s(lost.last().unwrap().0) < b && b <= s(after),
        "{b} before {after} µs"
    );
    assert_eq!(
        r.rx,
        f.rx_without_chunk(k),
        "every other chunk, the ones after it too"
    );
    assert_eq!(r.rx.len(), 1501 - lost.len());
    let text = r.health.lines("s.mcap").join("\n");
    assert!(
        text.contains(&format!("bytes {}..{}", chunk.start, chunk.end)),
        "{text}"
    );
    assert!(text.contains("the replay jumps from"), "{text}");
}

#[test]
fn a_length_that_claims_exabytes_is_damage_not_an_allocation() {
    // the length field of a chunk (and of a message index) set to what the abort reported
    let f = fixture();
    for (k, what) in [(1usize, "chunk"), (f.chunks.len() - 1, "last chunk")] {
        let chunk = f.record_of_chunk(k);
        let mut bytes = f.bytes.clone();
        bytes[chunk.start + 1..chunk.start + 9]
            .copy_from_slice(&7957419012188434043u64.to_le_bytes());
        let (r, largest, _) = measured(|| parse(&bytes));
        let r = r.unwrap();
        assert!(
            largest < 4 << 20,
            "{what}: an allocation of {largest} bytes"
        );
        assert!(!r.health.damage.is_empty(), "{what}: {:?}", r.health);
        assert!(
            r.health.damage[0].what.contains("more than the file holds"),
            "{what}: {:?}",
            r.health.damage
        );
        assert_eq!(r.rx, f.rx_without_chunk(k), "{what}");
    }
    // one byte of a chunk's compressed records (found by fuzzing 0.1.0's replay, which
    // aborted with "memory allocation of 7310305785735160445 bytes failed": the chunk was
    // decompressed before its CRC was checked, and a record length in it believed)
    let chunk = f.record_of_chunk(2);
    let at = chunk.start + 7661;
    if f.bytes[at] == 10 {
        let mut bytes = f.bytes.clone();
        bytes[at] ^= 243;
        let (r, largest, _) = measured(|| parse(&bytes));
        let r = r.unwrap();
        assert!(largest < 4 << 20, "an allocation of {largest} bytes");
        assert_eq!(r.health.damage.len(), 1);
        assert_eq!(
            r.health.damage[0].bytes,
            chunk.start as u64..chunk.end as u64
        );
    } else {
        eprintln!("the fixture's chunk 2 differs from the one the abort was found in: skipped");
    }
    // a chunk that declares a huge decompressed size (its uncompressed_size field)
    let chunk = f.record_of_chunk(2);
    let mut bytes = f.bytes.clone();
    bytes[chunk.start + 9 + 16..chunk.start + 9 + 24]
        .copy_from_slice(&(u64::MAX / 3).to_le_bytes());
    let (r, largest, _) = measured(|| parse(&bytes));
    let r = r.unwrap();
    assert!(largest < 4 << 20, "an allocation of {largest} bytes");
    assert!(
        r.health.damage[0].what.contains("decompressed"),
        "{:?}",
        r.health
    );
}

#[test]
fn a_recording_cut_short_replays_to_its_last_complete_chunk() {
    let f = fixture();
    let k = f.chunks.len() - 2;
    let chunk = f.record_of_chunk(k);
    // kill -9 while chunk k was being written: a prefix of the file
    let cut = &f.bytes[..(chunk.start + chunk.end) / 2];
    let r = parse(cut).unwrap();
    assert!(r.health.damage.is_empty(), "{:?}", r.health.damage);
    let c = r.health.cut_short.clone().unwrap();
    assert_eq!(c.partial, Some(chunk.start as u64..cut.len() as u64));
    let want: Vec<_> = f.chunks[..k].iter().flat_map(|c| c.1.clone()).collect();
    assert_eq!(r.rx, want);
    // cut exactly after a chunk and its message index: nothing partial
    let idx = f.chunks[k].0;
    let end = f.records[idx + 1].1.end;
    assert_eq!(
        f.records[idx + 1].0,
        0x07,
        "a message index follows a chunk"
    );
    let r = parse(&f.bytes[..end]).unwrap();
    assert_eq!(r.health.cut_short.as_ref().unwrap().partial, None);
    assert!(r.health.damage.is_empty());
    assert_eq!(r.rx.len(), want.len() + f.chunks[k].1.len());
    // without the end magic only
    let r = parse(&f.bytes[..f.bytes.len() - 3]).unwrap();
    assert!(r.health.damage.is_empty() && r.health.cut_short.is_some());
    assert_eq!(r.rx, f.all_rx());
}

#[test]
fn lost_channel_records_fall_back_to_the_metadata_channel_table() {
    let f = fixture();
    let chunk = f.record_of_chunk(f.channel_chunk);
    let mut bytes = f.bytes.clone();
    bytes[chunk.end - 3] ^= 0xff;
    // and the summary's copies: cut the file after the data
    let data_end = f.first(0x0F);
    let bytes = &bytes[..f.records[data_end].1.start];
    let r = parse(bytes).unwrap();
    assert_eq!(r.rx, f.all_rx(), "{:?}", r.health);
    assert!(!r.health.is_clean());
}

#[test]
fn swapped_and_repeated_chunks_replay_once_in_time_order_and_are_reported() {
    let f = fixture();
    let (a, b) = (f.record_of_chunk(2), f.record_of_chunk(4));
    let mut bytes = f.bytes[..a.start].to_vec();
    bytes.extend_from_slice(&f.bytes[b.clone()]);
    bytes.extend_from_slice(&f.bytes[a.end..b.start]);
    bytes.extend_from_slice(&f.bytes[a.clone()]);
    bytes.extend_from_slice(&f.bytes[b.end..]);
    assert_eq!(bytes.len(), f.bytes.len());
    let r = parse(&bytes).unwrap();
    assert_eq!(r.rx, f.all_rx());
    assert!(
        !r.health.damage.is_empty(),
        "the data section's checksum catches the move"
    );
    assert!(
        r.health.damage.iter().all(|d| d.skipped == 0),
        "{:?}",
        r.health.damage
    );

    let mut bytes = f.bytes[..b.end].to_vec();
    bytes.extend_from_slice(&f.bytes[a.clone()]);
    bytes.extend_from_slice(&f.bytes[b.end..]);
    let r = parse(&bytes).unwrap();
    assert_eq!(r.rx, f.all_rx());
    let d = &r.health.damage[0];
    assert_eq!(d.bytes, b.end as u64..(b.end + a.len()) as u64);
    assert!(
        d.what
            .contains(&format!("repeats the chunk at byte {}", a.start)),
        "{}",
        d.what
    );
}

#[test]
fn what_is_not_a_recording_is_an_error_that_says_so() {
    for junk in [
        &b""[..],
        b"not mcap",
        b"\x89MCA",
        &[0u8; 5000][..],
        &[0x06u8; 300][..],
    ] {
        match parse(junk) {
            Err(e) => assert!(e.to_string().contains("not an MCAP"), "{e}"),
            Ok(r) => panic!("{junk:?} read as {:?}", r.health),
        }
    }
    // the magic alone: an MCAP file cut short before anything
    let r = parse(mcap::MAGIC).unwrap();
    assert!(r.rx.is_empty() && r.health.cut_short.is_some());
    // a damaged start magic, the rest intact
    let f = fixture();
    let mut bytes = f.bytes.clone();
    bytes[2] ^= 1;
    let r = parse(&bytes).unwrap();
    assert_eq!(r.rx, f.all_rx());
    assert_eq!(r.health.damage[0].bytes, 0..8);
}

// ---- random corruption ---------------------------------------------------------------------

#[derive(Clone, Debug)]
enum Harm {
    /// XOR one byte (position as a fraction of the file).
    Flip(f64, u8),
    /// Zero a run of bytes (a bad sector).
    Zero(f64, u16),
    /// The file ends here.
    Truncate(f64),
    /// Swap two chunks (indices modulo the chunk count).
    Swap(usize, usize),
    /// Repeat a chunk after another record.
    Duplicate(usize, usize),
}

fn harm() -> impl Strategy<Value = Harm> {
    prop_oneof![
        4 => (0.0..1.0f64, 1u8..=255).prop_map(|(a, x)| Harm::Flip(a, x)),
        1 => (0.0..1.0f64, 1u16..2048).prop_map(|(a, n)| Harm::Zero(a, n)),
        1 => (0.0..1.0f64).prop_map(Harm::Truncate),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Harm::Swap(a, b)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Harm::Duplicate(a, b)),
    ]
}

/// A piece of the file: which original record it is (None: a magic) and whether its bytes
/// are still the original ones.
#[derive(Clone)]
struct Seg {
    record: Option<usize>,
    bytes: Vec<u8>,
    intact: bool,
}

fn segments(f: &Fixture) -> Vec<Seg> {
    let mut s = vec![Seg {
        record: None,
        bytes: f.bytes[..8].to_vec(),
        intact: true,
    }];
    for (i, (_, r)) in f.records.iter().enumerate() {
        s.push(Seg {
            record: Some(i),
            bytes: f.bytes[r.clone()].to_vec(),
            intact: true,
        });
    }
    s.push(Seg {
        record: None,
        bytes: f.bytes[f.bytes.len() - 8..].to_vec(),
        intact: true,
    });
    s
}

/// Apply `h`, keeping track of which segments stay intact.
fn apply(f: &Fixture, segs: &mut Vec<Seg>, h: &Harm) {
    let total: usize = segs.iter().map(|s| s.bytes.len()).sum();
    if total == 0 {
        return;
    }
    let locate = |segs: &Vec<Seg>, at: usize| {
        let mut off = at;
        for (i, s) in segs.iter().enumerate() {
            if off < s.bytes.len() {
                return (i, off);
            }
            off -= s.bytes.len();
        }
        (
            segs.len() - 1,
            segs[segs.len() - 1].bytes.len().saturating_sub(1),
        )
    };
    let chunk_segs = |segs: &Vec<Seg>| -> Vec<usize> {
        segs.iter()
            .enumerate()
            .filter(|(_, s)| s.record.is_some_and(|r| f.records[r].0 == 0x06))
            .map(|(i, _)| i)
            .collect()
    };
    match *h {
        Harm::Flip(a, x) => {
            let (i, o) = locate(segs, ((total as f64 * a) as usize).min(total - 1));
            if let Some(b) = segs[i].bytes.get_mut(o) {
                *b ^= x;
                segs[i].intact = false;
            }
        }
        Harm::Zero(a, n) => {
            let mut at = ((total as f64 * a) as usize).min(total - 1);
            let mut left = n as usize;
            while left > 0 && at < total {
                let (i, o) = locate(segs, at);
                let Some(b) = segs[i].bytes.get_mut(o) else {
                    break;
                };
                if *b != 0 {
                    *b = 0;
                    segs[i].intact = false;
                }
                at += 1;
                left -= 1;
            }
        }
        Harm::Truncate(a) => {
            let at = (total as f64 * a) as usize;
            let (i, o) = locate(segs, at.min(total - 1));
            if at >= total {
                return;
            }
            segs.truncate(i + 1);
            if o == 0 {
                segs.pop();
            } else {
                segs[i].bytes.truncate(o);
                segs[i].intact = false;
            }
        }
        Harm::Swap(a, b) => {
            let c = chunk_segs(segs);
            if c.len() >= 2 {
                segs.swap(c[a % c.len()], c[b % c.len()]);
            }
        }
        Harm::Duplicate(a, to) => {
            let c = chunk_segs(segs);
            if !c.is_empty() {
                let copy = segs[c[a % c.len()]].clone();
                // after any segment but the start magic and before the end magic
                let at = 1 + to % (segs.len().saturating_sub(1)).max(1);
                segs.insert(at.min(segs.len()), copy);
            }
        }
    }
}

fn check_corrupted(harms: &[Harm]) -> Result<(), TestCaseError> {
    let f = fixture();
    let mut segs = segments(f);
    for h in harms {
        apply(f, &mut segs, h);
    }
    let bytes: Vec<u8> = segs.iter().flat_map(|s| s.bytes.clone()).collect();
    let (r, largest, total) = measured(|| parse(&bytes));
    // never more memory than the file warrants: no single allocation past the 1 MiB a chunk
    // may claim without proof, and all of them together a bounded multiple of the file
    prop_assert!(
        largest <= (1 << 20) + 2 * bytes.len(),
        "an allocation of {largest} bytes"
    );
    prop_assert!(
        total <= 64 * f.bytes.len() + (16 << 20),
        "{total} bytes allocated in all"
    );

    let intact_chunks: BTreeSet<usize> = segs
        .iter()
        .filter(|s| s.intact)
        .filter_map(|s| s.record)
        .filter_map(|r| f.chunks.iter().position(|c| c.0 == r))
        .collect();
    let intact_record = |op: u8| {
        segs.iter()
            .any(|s| s.intact && s.record.is_some_and(|r| f.records[r].0 == op))
    };
    let channels_known =
        intact_chunks.contains(&f.channel_chunk) || intact_record(0x01) || intact_record(0x0C);
    let all: BTreeMap<u64, Vec<u8>> = f.all_rx().into_iter().collect();
    let r = match r {
        Ok(r) => r,
        Err(e) => {
            prop_assert!(
                intact_chunks.iter().all(|&k| f.chunks[k].1.is_empty()),
                "{e}, with intact chunks {intact_chunks:?}"
            );
            return Ok(());
        }
    };
    // nothing made up, nothing twice, in time order
    for (t, b) in &r.rx {
        prop_assert_eq!(
            all.get(t),
            Some(b),
            "a message at {} µs that was never recorded",
            t
        );
    }
    prop_assert!(
        r.rx.windows(2).all(|w| w[0].0 < w[1].0),
        "in time order, once each"
    );
    // every intact chunk's messages are replayed
    if channels_known {
        let got: BTreeSet<u64> = r.rx.iter().map(|m| m.0).collect();
        for &k in &intact_chunks {
            for (t, _) in &f.chunks[k].1 {
                prop_assert!(
                    got.contains(t),
                    "chunk {} is intact but {} µs is missing: {:?}",
                    k,
                    t,
                    r.health
                );
            }
        }
    }
    // a lost chunk is never silent
    let lost =
        (0..f.chunks.len()).any(|k| !f.chunks[k].1.is_empty() && !intact_chunks.contains(&k));
    if lost {
        prop_assert!(!r.health.is_clean(), "chunks lost, but the report is clean");
    }
    if bytes == f.bytes {
        prop_assert!(r.health.is_clean(), "{:?}", r.health);
        prop_assert_eq!(r.rx.len(), all.len());
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn random_damage_never_panics_never_over_allocates_and_keeps_every_intact_chunk(
        harms in proptest::collection::vec(harm(), 1..5)
    ) {
        check_corrupted(&harms)?;
    }

    #[test]
    fn random_bytes_after_the_magic_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let mut b = mcap::MAGIC.to_vec();
        b.extend_from_slice(&tail);
        let (_, largest, _) = measured(|| parse(&b));
        prop_assert!(largest <= (1 << 20) + 2 * b.len());
    }

    #[test]
    fn raw_streams_of_any_bytes_replay_without_panic_or_copies(
        bytes in proptest::collection::vec(prop_oneof![3 => any::<u8>(), 1 => Just(0u8)], 0..6000)
    ) {
        let s = session::raw::RawStream::from_bytes(bytes.clone(), 1000);
        let pieces: Vec<(u64, &[u8])> = s.chunks().collect();
        prop_assert_eq!(pieces.len(), s.len());
        prop_assert_eq!(pieces.concat_bytes(), bytes.clone());
        let mut answer = |_: endobridge::rig::transport::FrameContext| None;
        let (r, largest, _) = measured(|| {
            endobridge::service::replay::replay(s.chunks(), endobridge::rig::link::LinkConfig::default(), &mut answer, false)
        });
        prop_assert_eq!(r.pieces, s.len());
        // the link core's own tables (its latency histogram) are the largest; the pieces are
        // slices of the stream, never copies
        prop_assert!(largest <= 1 << 20, "an allocation of {} bytes", largest);
        for &(k, _, _) in &r.undecoded {
            prop_assert!(s.offset_of(k).is_some());
        }
    }
}

trait Concat {
    fn concat_bytes(&self) -> Vec<u8>;
}
impl Concat for Vec<(u64, &[u8])> {
    fn concat_bytes(&self) -> Vec<u8> {
        self.iter().flat_map(|p| p.1.iter().copied()).collect()
    }
}

// ---- the command line ----------------------------------------------------------------------

/// A small scene, cached once for all CLI runs of this binary.
fn config() -> &'static PathBuf {
    static C: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &C.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("replay.toml");
        std::fs::write(
            &p,
            format!(
                "[scene]\nsource = \"phantom\"\ncache = \"{}/scene.ebscene\"\ntriangles = 10000\n",
                dir.path().display()
            ),
        )
        .unwrap();
        (dir, p)
    })
    .1
}

fn replay_cli(file: &Path) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .arg("replay")
        .arg(file)
        .arg("--config")
        .arg(config())
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        !err.contains("panicked") && !err.contains("memory allocation"),
        "{err}"
    );
    (o.status.code().unwrap_or(-1), out, err)
}

fn samples_in(out: &str) -> u64 {
    let l = out.lines().find(|l| l.starts_with("frames "));
    common::number_after(
        l.unwrap_or_else(|| panic!("no line of frames in\n{out}")),
        "(samples",
    )
}

#[test]
fn the_cli_replays_damaged_files_says_where_and_exits_3_or_4() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    // ENDOBRIDGE_KEEP_DAMAGED=DIR keeps the damaged files, to try them on other builds
    let keep = std::env::var_os("ENDOBRIDGE_KEEP_DAMAGED").map(PathBuf::from);
    let write = |name: &str, b: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, b).unwrap();
        if let Some(k) = &keep {
            std::fs::write(k.join(name), b).unwrap();
        }
        p
    };
    // intact
    let (code, out, err) = replay_cli(&write("ok.mcap", &f.bytes));
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(samples_in(&out), 1500);
    assert!(!err.contains("warning"), "{err}");

    // a damaged chunk in the middle: the rest of the session is still replayed
    let k = f.chunks.len() / 2;
    let chunk = f.record_of_chunk(k);
    let mut b = f.bytes.clone();
    b[chunk.start + 40] ^= 0xff;
    let (code, out, err) = replay_cli(&write("mid.mcap", &b));
    assert_eq!(code, session::EXIT_DAMAGED, "{out}{err}");
    assert_eq!(samples_in(&out), 1500 - f.chunks[k].1.len() as u64, "{out}");
    assert!(
        err.contains(&format!("bytes {}..{}", chunk.start, chunk.end)),
        "{err}"
    );
    assert!(err.contains("the replay jumps from"), "{err}");
    assert!(out.contains("exit status 3"), "{out}");

    // the length that aborted the process
    let mut b = f.bytes.clone();
    b[chunk.start + 1..chunk.start + 9].copy_from_slice(&7957419012188434043u64.to_le_bytes());
    let (code, out, err) = replay_cli(&write("huge.mcap", &b));
    assert_eq!(code, session::EXIT_DAMAGED, "{out}{err}");
    assert!(err.contains("more than the file holds"), "{err}");

    // cut short
    let (code, out, err) = replay_cli(&write("cut.mcap", &f.bytes[..f.bytes.len() * 2 / 3]));
    assert_eq!(code, session::EXIT_CUT_SHORT, "{out}{err}");
    assert!(err.contains("cut short"), "{err}");
    assert!(samples_in(&out) > 500, "{out}");

    // not readable at all
    let (code, _, err) = replay_cli(&write("junk.mcap", &[7u8; 1000]));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("not an MCAP recording"), "{err}");
    let (code, _, err) = replay_cli(Path::new("/dev/zero"));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("not a regular file"), "{err}");
}

#[test]
fn the_cli_replays_a_damaged_raw_stream_and_places_its_bad_frames() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/intubation_clean.bin");
    let clean = std::fs::read(&fixture).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = replay_cli(&fixture);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(samples_in(&out), 400);
    // one byte flipped in frame 100 (a delimiter-free byte, so the framing stays)
    let starts: Vec<usize> = std::iter::once(0)
        .chain(
            clean
                .iter()
                .enumerate()
                .filter(|(_, b)| **b == 0)
                .map(|(i, _)| i + 1),
        )
        .collect();
    let mut b = clean.clone();
    let at = starts[100] + 5;
    b[at] = if b[at] == 0x55 { 0x56 } else { 0x55 };
    let p = dir.path().join("flipped.bin");
    std::fs::write(&p, &b).unwrap();
    let (code, out, err) = replay_cli(&p);
    assert_eq!(code, session::EXIT_DAMAGED, "{out}{err}");
    assert_eq!(samples_in(&out), 399, "{out}");
    assert!(err.contains(&format!("at byte {}", starts[100])), "{err}");
    // a stream of nothing but delimiters, and one without any
    for (name, bytes) in [
        ("zeros.bin", vec![0u8; 100_000]),
        ("ones.bin", vec![1u8; 100_000]),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, &bytes).unwrap();
        let (code, out, err) = replay_cli(&p);
        assert!(
            code == 0 || code == session::EXIT_DAMAGED,
            "{name}: {out}{err}"
        );
    }
}
