//! Encoder and decoder throughput (`cargo bench -p endobridge-protocol`): frames/s and MB/s
//! for the RigSample (device → host) and Contact (host → device) frames of the haptic path,
//! unsigned and in the authenticated mode (SPEC.md §9: one HMAC-SHA256 per frame).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use endobridge_protocol::*;
use std::hint::black_box;

fn codec(c: &mut Criterion) {
    let sample = Message::RigSample(RigSample {
        insertion_counts: 123_456,
        roll_counts: -4096,
        knob_ud_counts: 700,
        knob_lr_counts: -1,
        buttons: 5,
        status: 8,
    });
    let contact = Message::Contact(Contact {
        answers_seq: 7,
        flags: 1,
        depth_um: 1500,
        normal_q15: [0, -23170, 23170],
        force_mn: 2500,
    });
    let mut g = c.benchmark_group("codec");
    for (name, m) in [("rig_sample", sample), ("contact", contact)] {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(1, 2, &m, &mut out).unwrap();
        g.throughput(Throughput::Bytes(n as u64));
        g.bench_function(format!("encode_{name}"), |b| {
            b.iter(|| encode(black_box(1), 2, black_box(&m), &mut out).unwrap())
        });
        // a stream of 1000 frames decoded byte by byte, as a serial link delivers them
        let mut stream = Vec::new();
        for i in 0..1000u16 {
            let k = encode(i, i as u64, &m, &mut out).unwrap();
            stream.extend_from_slice(&out[..k]);
        }
        g.throughput(Throughput::Bytes(stream.len() as u64));
        g.bench_function(format!("decode_1000_{name}"), |b| {
            b.iter(|| {
                let mut d = Decoder::new();
                let mut frames = 0u32;
                d.push_slice(black_box(&stream), |r| frames += r.is_ok() as u32);
                assert_eq!(frames, 1000);
                frames
            })
        });
    }
    // authenticated mode: the device signs its samples, the host verifies them
    let key = SigningKey::from_bytes([0x5A; 32]);
    let mut tx = LinkAuth::new(key.clone(), Side::Device);
    tx.start_session(0x8A3F_21C4_D5E6_F708);
    let mut out = [0u8; MAX_FRAME];
    let n = tx.encode(1, 2, &sample, &mut out).unwrap();
    g.throughput(Throughput::Bytes(n as u64));
    g.bench_function("encode_signed_rig_sample", |b| {
        b.iter(|| {
            tx.encode(black_box(1), 2, black_box(&sample), &mut out)
                .unwrap()
        })
    });
    let mut stream = Vec::new();
    for i in 0..1000u16 {
        let k = tx.encode(i, i as u64, &sample, &mut out).unwrap();
        stream.extend_from_slice(&out[..k]);
    }
    g.throughput(Throughput::Bytes(stream.len() as u64));
    g.bench_function("decode_1000_signed_rig_sample", |b| {
        b.iter(|| {
            let mut rx = LinkAuth::new(key.clone(), Side::Host);
            rx.start_session(0x8A3F_21C4_D5E6_F708);
            let mut d = Decoder::new();
            d.set_auth(Some(rx));
            let mut frames = 0u32;
            d.push_slice(black_box(&stream), |r| frames += r.is_ok() as u32);
            assert_eq!(frames, 1000);
            frames
        })
    });
    g.finish();
}

criterion_group!(benches, codec);
criterion_main!(benches);
