//! The golden vectors of SPEC.md §5 through the Rust decoder, byte by byte, and through the
//! encoder where the vector is a valid frame of this minor (the encoder must reproduce the
//! exact bytes).

use endobridge_protocol::*;
use serde_json::{Value, json};

fn vectors() -> Vec<Value> {
    let text = include_str!("../vectors/vectors.json");
    let v: Value = serde_json::from_str(text).unwrap();
    assert_eq!(v["crc32c_check"], "e3069283");
    v["vectors"].as_array().unwrap().clone()
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// The JSON shape of the vectors for a decoded frame.
pub fn frame_json(f: &Frame) -> Value {
    let (kind, fields) = match f.message {
        Message::Hello(m) => (
            "Hello",
            json!({"device_id": m.device_id, "firmware_version": m.firmware_version, "capabilities": m.capabilities, "max_rate_hz": m.max_rate_hz}),
        ),
        Message::HelloAck(m) => (
            "HelloAck",
            json!({"host_version": m.host_version, "accepted_capabilities": m.accepted_capabilities, "sample_rate_hz": m.sample_rate_hz}),
        ),
        Message::HelloRequest => ("HelloRequest", json!({})),
        Message::RigSample(m) => (
            "RigSample",
            json!({"insertion_counts": m.insertion_counts, "roll_counts": m.roll_counts, "knob_ud_counts": m.knob_ud_counts, "knob_lr_counts": m.knob_lr_counts, "buttons": m.buttons, "status": m.status}),
        ),
        Message::Contact(m) => (
            "Contact",
            json!({"answers_seq": m.answers_seq, "flags": m.flags, "depth_um": m.depth_um, "normal_q15": m.normal_q15, "force_mn": m.force_mn}),
        ),
        Message::Heartbeat(m) => ("Heartbeat", json!({"uptime_ms": m.uptime_ms})),
        Message::TimePing(m) => ("TimePing", json!({"host_t0_us": m.host_t0_us})),
        Message::TimePong(m) => (
            "TimePong",
            json!({"host_t0_us": m.host_t0_us, "device_rx_us": m.device_rx_us, "device_tx_us": m.device_tx_us}),
        ),
        Message::Error(m) => ("Error", json!({"code": m.code, "text": m.text()})),
    };
    let mut v = json!({"type": kind, "seq": f.header.seq, "time_us": f.header.time_us, "minor": f.header.minor});
    v.as_object_mut()
        .unwrap()
        .extend(fields.as_object().unwrap().clone());
    json!({ "ok": v })
}

fn matches(result: &Result<Frame, DecodeError>, expect: &Value) -> bool {
    match (result, expect.get("error").and_then(Value::as_str)) {
        (Ok(f), None) => frame_json(f) == *expect,
        (Err(e), Some(kind)) => match (e, kind) {
            (DecodeError::Crc { .. }, "crc") => true,
            (DecodeError::Cobs, "cobs") => true,
            (
                DecodeError::Cobs | DecodeError::Crc { .. } | DecodeError::Truncated { .. },
                "cobs_or_crc",
            ) => true,
            (DecodeError::Truncated { .. }, "truncated") => true,
            (DecodeError::Length { .. }, "length") => true,
            (DecodeError::BadPayload { .. }, "bad_payload") => true,
            (DecodeError::Version { major, minor }, "version") => {
                expect["major"] == *major as u64 && expect["minor"] == *minor as u64
            }
            (DecodeError::UnknownMessage { id, seq }, "unknown") => {
                expect["id"] == *id as u64 && expect["seq"] == *seq as u64
            }
            _ => false,
        },
        _ => false,
    }
}

#[test]
fn every_vector_decodes_as_the_spec_says() {
    let all = vectors();
    assert!(all.len() >= 20);
    for v in &all {
        let name = v["name"].as_str().unwrap();
        let bytes = hex(v["hex"].as_str().unwrap());
        let mut d = Decoder::new();
        let mut got = Vec::new();
        d.push_slice(&bytes, |r| got.push(r));
        let want = v["results"].as_array().unwrap();
        assert_eq!(got.len(), want.len(), "{name}: {got:?}");
        for (g, w) in got.iter().zip(want) {
            assert!(matches(g, w), "{name}: got {g:?}, want {w}");
        }
        assert_eq!(d.pending(), 0, "{name}: bytes left over");
    }
}

#[test]
fn encoder_reproduces_the_valid_vectors_byte_for_byte() {
    let mut checked = 0;
    for v in vectors() {
        let bytes = hex(v["hex"].as_str().unwrap());
        let mut d = Decoder::new();
        let mut frames = Vec::new();
        d.push_slice(&bytes, |r| frames.push(r));
        // only single, current-minor, full-length frames can be re-encoded identically
        if frames.len() != 1 {
            continue;
        }
        let Ok(f) = frames[0] else { continue };
        if f.header.minor != PROTOCOL_MINOR
            || Some(f.header.len as usize)
                != Message::len_v1_0(f.header.id).map(|n| {
                    if let Message::Error(e) = f.message {
                        n + e.len as usize
                    } else {
                        n
                    }
                })
        {
            continue;
        }
        let mut out = [0u8; MAX_FRAME];
        let n = encode(f.header.seq, f.header.time_us, &f.message, &mut out).unwrap();
        assert_eq!(out[..n], bytes[..], "{}", v["name"]);
        checked += 1;
    }
    assert!(checked >= 8, "only {checked} vectors re-encoded");
}

#[test]
fn version_error_reads_for_a_person() {
    let e = DecodeError::Version { major: 2, minor: 0 };
    let mut s = String::new();
    use std::fmt::Write;
    write!(s, "{e}").unwrap();
    assert_eq!(
        s,
        "protocol version 2.0 is not supported: this side speaks 1.x"
    );
}
