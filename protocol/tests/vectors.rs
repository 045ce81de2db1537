//! The golden vectors of SPEC.md §5 through the Rust codec: the wire vectors through the
//! streaming decoder byte by byte and through the encoder where the vector is a valid frame of
//! this minor (the encoder must reproduce the exact bytes); the bodies through `decode_body`;
//! the COBS cases through the `cobs` crate the codec uses; the sequence and time-sync cases
//! through `sequence_step` and `TimePong::offset_and_round_trip`; the signed vectors through
//! a decoder given the receiver's key, side and nonces, and through the signing encoder.

use endobridge_protocol::*;
use serde_json::{Value, json};

fn root() -> Value {
    let text = include_str!("../vectors/vectors.json");
    let v: Value = serde_json::from_str(text).expect("vectors.json is JSON");
    assert_eq!(v["crc32c_check"], "e3069283");
    assert_eq!(v["spec"], "endobridge rig protocol 1.1");
    v
}

fn section(name: &str) -> Vec<Value> {
    root()[name]
        .as_array()
        .unwrap_or_else(|| panic!("vectors.json has no section {name}"))
        .clone()
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

/// The JSON shape of the vectors for a decoded frame.
pub fn frame_json(f: &Frame) -> Value {
    let (kind, fields) = match f.message {
        Message::Hello(m) => (
            "Hello",
            json!({"device_id": m.device_id, "firmware_version": m.firmware_version, "capabilities": m.capabilities, "max_rate_hz": m.max_rate_hz, "hello_nonce": m.hello_nonce}),
        ),
        Message::HelloAck(m) => (
            "HelloAck",
            json!({"host_version": m.host_version, "accepted_capabilities": m.accepted_capabilities, "sample_rate_hz": m.sample_rate_hz, "stale_after_ms": m.stale_after_ms, "session_nonce": m.session_nonce}),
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
    let mut v = json!({"type": kind, "seq": f.header.seq, "time_us": f.header.time_us, "minor": f.header.minor, "flags": f.header.flags});
    if let (Some(v), Some(fields)) = (v.as_object_mut(), fields.as_object()) {
        v.extend(fields.clone());
    }
    json!({ "ok": v })
}

fn matches(result: &Result<Frame, DecodeError>, expect: &Value) -> bool {
    match (result, expect.get("error").and_then(Value::as_str)) {
        (Ok(f), None) => frame_json(f) == *expect,
        (Err(e), Some(kind)) => match (e, kind) {
            (DecodeError::Overlong, "overlong") => true,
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
            (DecodeError::Auth(AuthError::Unexpected), "auth_unexpected") => true,
            (DecodeError::Auth(AuthError::Replay { .. }), "replay") => true,
            (
                DecodeError::Auth(
                    AuthError::Unsigned
                    | AuthError::BadTag
                    | AuthError::NoSession
                    | AuthError::Reflected,
                ),
                "auth",
            ) => true,
            _ => false,
        },
        _ => false,
    }
}

/// The receiver a vector asks for: no key, or a key, a side and nonces.
fn receiver(v: &Value) -> Option<LinkAuth> {
    let r = v.get("receiver")?;
    let key = SigningKey::from_hex(r["key"].as_str().unwrap()).unwrap();
    let side = match r["side"].as_str().unwrap() {
        "host" => Side::Host,
        "device" => Side::Device,
        other => panic!("side {other}"),
    };
    let mut a = LinkAuth::new(key, side);
    if let Some(n) = r["session_nonce"].as_u64() {
        a.start_session(n);
    }
    a.set_hello_nonce(r["hello_nonce"].as_u64().unwrap());
    Some(a)
}

#[test]
fn every_vector_decodes_as_the_spec_says() {
    let all = section("vectors");
    assert!(all.len() >= 50);
    for v in &all {
        let name = v["name"].as_str().unwrap();
        let bytes = hex(v["hex"].as_str().unwrap());
        let mut d = Decoder::new();
        d.set_auth(receiver(v));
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
fn the_error_kinds_the_spec_lists_all_occur() {
    let all = section("vectors");
    for kind in [
        "overlong",
        "cobs_or_crc",
        "crc",
        "truncated",
        "length",
        "version",
        "unknown",
        "bad_payload",
        "auth",
        "auth_unexpected",
        "replay",
    ] {
        assert!(
            all.iter()
                .flat_map(|v| v["results"].as_array().unwrap())
                .any(|r| r["error"] == kind),
            "no vector for {kind}"
        );
    }
}

#[test]
fn encoder_reproduces_the_valid_vectors_byte_for_byte() {
    let mut checked = Vec::new();
    for v in section("vectors") {
        let bytes = hex(v["hex"].as_str().unwrap());
        let auth = receiver(&v);
        let mut d = Decoder::new();
        d.set_auth(auth.clone());
        let mut frames = Vec::new();
        d.push_slice(&bytes, |r| frames.push(r));
        // only single, current-minor, full-length frames can be re-encoded identically
        if frames.len() != 1 {
            continue;
        }
        let Ok(f) = frames[0] else { continue };
        if f.header.minor != PROTOCOL_MINOR
            || Some(f.header.len as usize)
                != Message::len_v1_1(f.header.id).map(|n| {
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
        let n = match &auth {
            None => encode(f.header.seq, f.header.time_us, &f.message, &mut out).unwrap(),
            // the sender: the other side, with the same key and nonces
            Some(a) => {
                let from = if a.side() == Side::Host {
                    Side::Device
                } else {
                    Side::Host
                };
                let mut sender = LinkAuth::new(a.key().clone(), from);
                if let Some(s) = a.session_nonce() {
                    sender.start_session(s);
                }
                sender.set_hello_nonce(a.hello_nonce());
                let nonce = nonce_for(f.message.id(), a.session_nonce(), a.hello_nonce()).unwrap();
                let k = encode_signed(
                    f.header.seq,
                    f.header.time_us,
                    &f.message,
                    a.key(),
                    nonce,
                    from,
                    &mut out,
                )
                .unwrap();
                assert_eq!(
                    sender.encode(
                        f.header.seq,
                        f.header.time_us,
                        &f.message,
                        &mut [0u8; MAX_FRAME]
                    ),
                    Ok(k)
                );
                k
            }
        };
        assert_eq!(out[..n], bytes[..], "{}", v["name"]);
        checked.push(v["name"].as_str().unwrap().to_string());
    }
    for name in [
        "hello",
        "hello_ack",
        "hello_request",
        "contact_stale",
        "error",
        "signed_hello",
        "signed_hello_ack",
        "signed_hello_request",
        "signed_rig_sample",
        "signed_contact",
    ] {
        assert!(
            checked.iter().any(|c| c == name),
            "{name} was not re-encoded: {checked:?}"
        );
    }
    assert!(checked.len() >= 10, "only {checked:?} re-encoded");
}

#[test]
fn bodies_decode_as_the_spec_says() {
    let all = section("bodies");
    assert!(all.len() >= 3);
    for v in all {
        let name = v["name"].as_str().unwrap();
        let got = decode_body(&hex(v["hex"].as_str().unwrap()));
        assert!(
            matches(&got, &v["result"]),
            "{name}: got {got:?}, want {}",
            v["result"]
        );
    }
}

#[test]
fn cobs_is_cheshire_and_baker() {
    for v in section("cobs") {
        let name = v["name"].as_str().unwrap();
        let raw = hex(v["raw"].as_str().unwrap());
        let want = hex(v["encoded"].as_str().unwrap());
        let mut out = vec![0u8; cobs::max_encoding_length(raw.len())];
        let n = cobs::encode(&raw, &mut out);
        assert_eq!(out[..n], want[..], "{name}: encoding");
        let also: Vec<Vec<u8>> = v["also_decodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| hex(a.as_str().unwrap()))
            .collect();
        for enc in std::iter::once(&want).chain(&also) {
            let mut dec = vec![0u8; enc.len()];
            let r = cobs::decode(enc, &mut dec).unwrap_or_else(|e| panic!("{name}: {e:?}"));
            assert_eq!(
                dec[..r.frame_size()],
                raw[..],
                "{name}: decoding {enc:02x?}"
            );
        }
    }
}

#[test]
fn sequence_numbers_are_classified_as_the_spec_says() {
    let all = section("sequence");
    assert!(all.len() >= 8);
    for v in all {
        let (prev, seq) = (
            v["prev"].as_u64().unwrap() as u16,
            v["seq"].as_u64().unwrap() as u16,
        );
        let step = sequence_step(prev, seq);
        let (kind, missing) = match step {
            SeqStep::InOrder => ("in_order", 0),
            SeqStep::Gap { missing } => ("gap", missing),
            SeqStep::Duplicate => ("duplicate", 0),
            SeqStep::Older => ("older", 0),
        };
        assert_eq!(
            (kind, missing as u64),
            (v["kind"].as_str().unwrap(), v["missing"].as_u64().unwrap()),
            "{v}"
        );
        assert_eq!(sequence_gap(prev, seq), missing);
    }
}

#[test]
fn time_sync_offset_and_round_trip() {
    for v in section("time_sync") {
        let name = v["name"].as_str().unwrap();
        let decode_one = |key: &str| {
            let mut d = Decoder::new();
            let mut got = Vec::new();
            d.push_slice(&hex(v[key].as_str().unwrap()), |r| got.push(r));
            assert_eq!(got.len(), 1, "{name}");
            got[0].unwrap_or_else(|e| panic!("{name}: {e}"))
        };
        let Message::TimePing(ping) = decode_one("ping_hex").message else {
            panic!("{name}: not a ping")
        };
        let Message::TimePong(pong) = decode_one("pong_hex").message else {
            panic!("{name}: not a pong")
        };
        assert_eq!(
            pong.host_t0_us, ping.host_t0_us,
            "{name}: the pong echoes t0"
        );
        let (offset, rtt) = pong.offset_and_round_trip(v["host_t3_us"].as_u64().unwrap());
        assert_eq!(offset, v["offset_us"].as_i64().unwrap(), "{name}: offset");
        assert_eq!(
            rtt,
            v["round_trip_us"].as_i64().unwrap(),
            "{name}: round trip"
        );
    }
}

#[test]
fn the_auth_check_values() {
    let a = &root()["auth"];
    let key = SigningKey::from_hex(a["key"].as_str().unwrap()).unwrap();
    let signed = section("vectors")
        .into_iter()
        .find(|v| v["name"] == "signed_rig_sample")
        .unwrap();
    let wire = hex(signed["hex"].as_str().unwrap());
    let mut body = vec![0u8; wire.len()];
    let n = cobs::decode(&wire[..wire.len() - 1], &mut body)
        .unwrap()
        .frame_size();
    let tag_hex: String = body[n - TAG_LEN..n]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(tag_hex, a["signed_rig_sample_tag"].as_str().unwrap());
    let t = endobridge_protocol::auth::tag(
        &key,
        a["session_nonce"].as_u64().unwrap(),
        &body[..n - TAG_LEN],
    );
    assert_eq!(t[..], body[n - TAG_LEN..n]);
    let f = decode_body_signed(&body[..n], &key, a["session_nonce"].as_u64().unwrap()).unwrap();
    assert_eq!(f.header.flags, header_flags::SIGNED);
    assert_eq!(
        decode_body_signed(&body[..n], &key, 1),
        Err(DecodeError::Auth(AuthError::BadTag))
    );
}

#[test]
fn version_error_reads_for_a_person() {
    let e = DecodeError::Version { major: 2, minor: 0 };
    assert_eq!(
        e.to_string(),
        "protocol version 2.0 is not supported: this side speaks 1.x"
    );
    assert_eq!(
        DecodeError::Overlong.to_string(),
        "more than 262 bytes without a delimiter (a frame is at most 263 with it)"
    );
}
