//! The C reference against the golden vectors (every section of vectors.json) and against the
//! Rust codec, both ways, for every message, unsigned and signed (SPEC.md §9).

use endobridge_protocol as ebp;
use endobridge_protocol::strategies::message;
use endobridge_protocol_c_check::*;
use proptest::prelude::*;
use serde_json::Value;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

fn root() -> Value {
    serde_json::from_str(include_str!("../../vectors/vectors.json")).expect("vectors.json is JSON")
}

fn section(name: &str) -> Vec<Value> {
    root()[name]
        .as_array()
        .unwrap_or_else(|| panic!("no section {name}"))
        .clone()
}

/// The same JSON shape as protocol/tests/vectors.rs, from what C decoded.
fn c_frame_json(h: &Header, p: &[u8]) -> Option<Value> {
    let m = c_unpack(h.id, p)?;
    let f = ebp::Frame {
        header: *h,
        message: m,
    };
    Some(frame_json(&f))
}

fn frame_json(f: &ebp::Frame) -> Value {
    use serde_json::json;
    let (kind, fields) = match f.message {
        ebp::Message::Hello(m) => (
            "Hello",
            json!({"device_id": m.device_id, "firmware_version": m.firmware_version, "capabilities": m.capabilities, "max_rate_hz": m.max_rate_hz, "hello_nonce": m.hello_nonce}),
        ),
        ebp::Message::HelloAck(m) => (
            "HelloAck",
            json!({"host_version": m.host_version, "accepted_capabilities": m.accepted_capabilities, "sample_rate_hz": m.sample_rate_hz, "stale_after_ms": m.stale_after_ms, "session_nonce": m.session_nonce}),
        ),
        ebp::Message::HelloRequest => ("HelloRequest", json!({})),
        ebp::Message::RigSample(m) => (
            "RigSample",
            json!({"insertion_counts": m.insertion_counts, "roll_counts": m.roll_counts, "knob_ud_counts": m.knob_ud_counts, "knob_lr_counts": m.knob_lr_counts, "buttons": m.buttons, "status": m.status}),
        ),
        ebp::Message::Contact(m) => (
            "Contact",
            json!({"answers_seq": m.answers_seq, "flags": m.flags, "depth_um": m.depth_um, "normal_q15": m.normal_q15, "force_mn": m.force_mn}),
        ),
        ebp::Message::Heartbeat(m) => ("Heartbeat", json!({"uptime_ms": m.uptime_ms})),
        ebp::Message::TimePing(m) => ("TimePing", json!({"host_t0_us": m.host_t0_us})),
        ebp::Message::TimePong(m) => (
            "TimePong",
            json!({"host_t0_us": m.host_t0_us, "device_rx_us": m.device_rx_us, "device_tx_us": m.device_tx_us}),
        ),
        ebp::Message::Error(m) => ("Error", json!({"code": m.code, "text": m.text()})),
    };
    let mut v = json!({"type": kind, "seq": f.header.seq, "time_us": f.header.time_us, "minor": f.header.minor, "flags": f.header.flags});
    if let (Some(v), Some(fields)) = (v.as_object_mut(), fields.as_object()) {
        v.extend(fields.clone());
    }
    json!({ "ok": v })
}

/// Whether what C made of a frame is what the vector says.
fn c_agrees(g: &CResult, w: &Value) -> bool {
    match (g, w.get("error").and_then(Value::as_str)) {
        (CResult::Ok(h, p), None) => c_frame_json(h, p).as_ref() == Some(w),
        // the C decoder leaves message ids and payload contents to the application: it must
        // pass such frames up, and the application's check must refuse them
        (CResult::Ok(h, _), Some("unknown")) => {
            (unsafe { ebp_known_id(h.id) }) == 0
                && w["id"] == h.id as u64
                && w["seq"] == h.seq as u64
        }
        (CResult::Ok(h, p), Some("bad_payload")) => c_unpack(h.id, p).is_none(),
        (CResult::Err(e), Some(kind)) => matches!(
            (*e, kind),
            (ERR_OVERLONG, "overlong")
                | (ERR_CRC, "crc")
                | (ERR_COBS, "cobs")
                | (ERR_TRUNCATED, "truncated")
                | (ERR_LENGTH, "length")
                | (ERR_VERSION, "version")
                | (ERR_COBS | ERR_CRC | ERR_TRUNCATED, "cobs_or_crc")
                | (ERR_AUTH, "auth")
                | (ERR_AUTH_UNEXPECTED, "auth_unexpected")
                | (ERR_REPLAY, "replay")
        ),
        _ => false,
    }
}

#[test]
fn crc_check_value() {
    assert_eq!(unsafe { ebp_crc32c(b"123456789".as_ptr(), 9) }, 0xE306_9283);
}

fn to_hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn c_sha256_and_hmac_check_values() {
    let a = &root()["auth"];
    let mut out = [0u8; 32];
    unsafe { ebp_sha256(b"abc".as_ptr(), 3, out.as_mut_ptr()) };
    assert_eq!(to_hex(&out), a["sha256_abc"].as_str().unwrap());
    unsafe { ebp_sha256(std::ptr::null(), 0, out.as_mut_ptr()) };
    assert_eq!(
        to_hex(&out),
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    );
    let data = b"what do ya want for nothing?";
    unsafe {
        ebp_hmac_sha256(
            b"Jefe".as_ptr(),
            4,
            data.as_ptr(),
            data.len(),
            out.as_mut_ptr(),
        )
    };
    assert_eq!(to_hex(&out), a["hmac_rfc4231_2"].as_str().unwrap());
    // RFC 4231 case 6: a key longer than the block (131 bytes of 0xaa) is hashed first
    let key = [0xaau8; 131];
    let data = b"Test Using Larger Than Block-Size Key - Hash Key First";
    unsafe {
        ebp_hmac_sha256(
            key.as_ptr(),
            key.len(),
            data.as_ptr(),
            data.len(),
            out.as_mut_ptr(),
        )
    };
    assert_eq!(
        to_hex(&out),
        "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54"
    );
}

#[test]
fn c_sha256_agrees_with_rust_on_every_length_across_blocks() {
    use sha2::Digest;
    let data: Vec<u8> = (0..300u32).map(|i| (i * 31 + 7) as u8).collect();
    for n in 0..data.len() {
        let mut out = [0u8; 32];
        unsafe { ebp_sha256(data.as_ptr(), n, out.as_mut_ptr()) };
        assert_eq!(out[..], sha2::Sha256::digest(&data[..n])[..], "length {n}");
    }
}

#[test]
fn c_auth_layout_matches() {
    let key: [u8; 32] = std::array::from_fn(|i| i as u8 + 1);
    let a = Auth::new(&key, SIDE_DEVICE, Some(0x0102_0304_0506_0708), 9);
    assert_eq!(
        (a.key, a.side, a.has_session, a.session_nonce, a.has_last),
        (key, SIDE_DEVICE, 1, 0x0102_0304_0506_0708, 0)
    );
    let mut n = 0u64;
    assert_eq!(unsafe { ebp_nonce_for(&a, ebp::ID_HELLO_ACK, &mut n) }, 1);
    assert_eq!(n, 9, "C reads hello_nonce where Rust wrote it");
    assert_eq!(unsafe { ebp_nonce_for(&a, ebp::ID_CONTACT, &mut n) }, 1);
    assert_eq!(n, 0x0102_0304_0506_0708);
    let none = Auth::new(&key, SIDE_DEVICE, None, 0);
    assert_eq!(unsafe { ebp_nonce_for(&none, ebp::ID_CONTACT, &mut n) }, 0);
}

#[test]
fn c_auth_tag_check_value() {
    let a = &root()["auth"];
    let key: [u8; 32] = hex(a["key"].as_str().unwrap()).try_into().unwrap();
    let v = section("vectors")
        .into_iter()
        .find(|v| v["name"] == "signed_rig_sample")
        .unwrap();
    let wire = hex(v["hex"].as_str().unwrap());
    let body = c_cobs_decode(&wire[..wire.len() - 1]).unwrap();
    let mut t = [0u8; 16];
    unsafe {
        ebp_tag(
            key.as_ptr(),
            a["session_nonce"].as_u64().unwrap(),
            body.as_ptr(),
            body.len() - 16,
            t.as_mut_ptr(),
        )
    };
    assert_eq!(to_hex(&t), a["signed_rig_sample_tag"].as_str().unwrap());
}

/// The C `ebp_auth` of a vector's receiver (`None`: no key).
fn receiver(case: &Value) -> Option<Auth> {
    let r = case.get("receiver")?;
    let key: [u8; 32] = hex(r["key"].as_str().unwrap()).try_into().unwrap();
    let side = if r["side"] == "host" {
        SIDE_HOST
    } else {
        SIDE_DEVICE
    };
    Some(Auth::new(
        &key,
        side,
        r["session_nonce"].as_u64(),
        r["hello_nonce"].as_u64().unwrap(),
    ))
}

#[test]
fn c_decoder_agrees_with_every_vector() {
    let all = section("vectors");
    assert!(all.len() >= 50);
    for case in all {
        let name = case["name"].as_str().unwrap();
        let bytes = hex(case["hex"].as_str().unwrap());
        let mut auth = receiver(&case);
        let got = c_decode_all_with(auth.as_mut(), &bytes);
        let want = case["results"].as_array().unwrap();
        assert_eq!(got.len(), want.len(), "{name}: {got:?}");
        for (g, w) in got.iter().zip(want) {
            assert!(c_agrees(g, w), "{name}: C gave {g:?}, the vector says {w}");
        }
    }
}

#[test]
fn c_encoder_reproduces_the_valid_vectors() {
    let (mut checked, mut signed) = (0, 0);
    for case in section("vectors") {
        let bytes = hex(case["hex"].as_str().unwrap());
        let mut auth = receiver(&case);
        let got = c_decode_all_with(auth.as_mut(), &bytes);
        let [CResult::Ok(h, p)] = &got[..] else {
            continue;
        };
        if h.minor != ebp::PROTOCOL_MINOR || c_unpack(h.id, p).is_none() {
            continue;
        }
        // re-pack from the decoded fields (not the payload bytes): only full-length payloads
        // of this minor come out the same
        let m = c_unpack(h.id, p).unwrap();
        let packed = c_pack(&m);
        if packed != *p {
            continue;
        }
        let wire = match &auth {
            None => c_encode(h.id, h.seq, h.time_us, &packed),
            // the sender: the other side, same key and nonces
            Some(a) => {
                let mut tx = *a;
                tx.side = if a.side == SIDE_HOST {
                    SIDE_DEVICE
                } else {
                    SIDE_HOST
                };
                signed += 1;
                c_encode_signed(&tx, h.id, h.seq, h.time_us, &packed)
            }
        };
        assert_eq!(wire, bytes, "{}", case["name"]);
        checked += 1;
    }
    assert!(checked >= 15, "only {checked} vectors re-encoded by C");
    assert!(signed >= 5, "only {signed} signed vectors re-encoded by C");
}

#[test]
fn c_decode_body_agrees_with_the_bodies() {
    for case in section("bodies") {
        let name = case["name"].as_str().unwrap();
        let g = c_decode_body(&hex(case["hex"].as_str().unwrap()));
        assert!(
            c_agrees(&g, &case["result"]),
            "{name}: C gave {g:?}, the vector says {}",
            case["result"]
        );
    }
}

#[test]
fn c_cobs_is_cheshire_and_baker() {
    for case in section("cobs") {
        let name = case["name"].as_str().unwrap();
        let raw = hex(case["raw"].as_str().unwrap());
        let enc = hex(case["encoded"].as_str().unwrap());
        assert_eq!(c_cobs_encode(&raw), enc, "{name}: C encoding");
        assert_eq!(
            c_cobs_decode(&enc).as_deref(),
            Some(&raw[..]),
            "{name}: C decoding"
        );
        for a in case["also_decodes"].as_array().unwrap() {
            assert_eq!(
                c_cobs_decode(&hex(a.as_str().unwrap())).as_deref(),
                Some(&raw[..]),
                "{name}: C decoding {a}"
            );
        }
    }
}

#[test]
fn c_sequence_rule() {
    for case in section("sequence") {
        let mut missing = 0u16;
        let step = unsafe {
            ebp_sequence_step(
                case["prev"].as_u64().unwrap() as u16,
                case["seq"].as_u64().unwrap() as u16,
                &mut missing,
            )
        };
        let kind = match step {
            SEQ_IN_ORDER => "in_order",
            SEQ_GAP => "gap",
            SEQ_DUPLICATE => "duplicate",
            SEQ_OLDER => "older",
            _ => "?",
        };
        assert_eq!(
            (kind, missing as u64),
            (
                case["kind"].as_str().unwrap(),
                case["missing"].as_u64().unwrap()
            ),
            "{case}"
        );
    }
}

#[test]
fn c_time_sync() {
    for case in section("time_sync") {
        let name = case["name"].as_str().unwrap();
        let [CResult::Ok(hp, ping)] = &c_decode_all(&hex(case["ping_hex"].as_str().unwrap()))[..]
        else {
            panic!("{name}: ping")
        };
        let [CResult::Ok(hq, pong)] = &c_decode_all(&hex(case["pong_hex"].as_str().unwrap()))[..]
        else {
            panic!("{name}: pong")
        };
        assert_eq!((hp.id, hq.id), (ebp::ID_TIME_PING, ebp::ID_TIME_PONG));
        let t0 = unsafe { ebp_unpack_time_ping(ping.as_ptr(), ping.len() as u16) };
        let mut m = TimePong::default();
        unsafe { ebp_unpack_time_pong(pong.as_ptr(), pong.len() as u16, &mut m) };
        assert_eq!(m.host_t0_us, t0);
        let (mut off, mut rtt) = (0i64, 0i64);
        unsafe {
            ebp_time_offset(
                m.host_t0_us,
                m.device_rx_us,
                m.device_tx_us,
                case["host_t3_us"].as_u64().unwrap(),
                &mut off,
                &mut rtt,
            )
        };
        assert_eq!(
            (off, rtt),
            (
                case["offset_us"].as_i64().unwrap(),
                case["round_trip_us"].as_i64().unwrap()
            ),
            "{name}"
        );
    }
}

fn rust_decode_all(bytes: &[u8]) -> Vec<Result<ebp::Frame, ebp::DecodeError>> {
    ebp::strategies::decode_all(None, bytes)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Firmware packs and encodes in C; the daemon decodes in Rust; both write the same bytes.
    #[test]
    fn c_to_rust(m in message(), seq in any::<u16>(), t in any::<u64>()) {
        let wire = c_encode(m.id(), seq, t, &c_pack(&m));
        let mut rust_wire = [0u8; ebp::MAX_FRAME];
        let n = ebp::encode(seq, t, &m, &mut rust_wire).unwrap();
        prop_assert_eq!(&wire[..], &rust_wire[..n], "C and Rust write different bytes");
        let got = rust_decode_all(&wire);
        prop_assert_eq!(got.len(), 1);
        let f = got[0].unwrap();
        prop_assert_eq!(f.message, m);
        prop_assert_eq!((f.header.seq, f.header.time_us), (seq, t));
    }

    /// The daemon encodes in Rust; the firmware decodes and unpacks in C.
    #[test]
    fn rust_to_c(m in message(), seq in any::<u16>(), t in any::<u64>()) {
        let mut wire = [0u8; ebp::MAX_FRAME];
        let len = ebp::encode(seq, t, &m, &mut wire).unwrap();
        let got = c_decode_all(&wire[..len]);
        prop_assert_eq!(got.len(), 1);
        let CResult::Ok(h, p) = &got[0] else { panic!("C refused a Rust frame: {:?}", got[0]) };
        prop_assert_eq!((h.id, h.seq, h.time_us, h.minor), (m.id(), seq, t, ebp::PROTOCOL_MINOR));
        prop_assert_eq!(c_unpack(h.id, p), Some(m));
    }

    /// COBS: C and the `cobs` crate (through the Rust codec's framing) write the same bytes for
    /// any data, with long zero-free runs likely, and C decodes them back.
    #[test]
    fn c_and_rust_cobs_agree(parts in proptest::collection::vec((proptest::collection::vec(1u8..=255, 0..300), any::<bool>()), 1..4)) {
        let mut raw = Vec::new();
        for (run, zero) in parts {
            raw.extend(run);
            if zero { raw.push(0); }
        }
        let c = c_cobs_encode(&raw);
        let mut r = vec![0u8; raw.len() + raw.len().div_ceil(254) + 1];
        let n = cobs_crate_encode(&raw, &mut r);
        if !raw.is_empty() {
            prop_assert_eq!(&c[..], &r[..n]);
        }
        prop_assert_eq!(c_cobs_decode(&c), Some(raw));
    }

    /// Signed, C to Rust: the firmware signs in C, the daemon verifies in Rust; both write the
    /// same bytes.
    #[test]
    fn signed_c_to_rust(m in message(), key in any::<[u8; 32]>(), session in 1u64.., hello in any::<u64>(), seq in any::<u16>(), t in any::<u64>(), device_sends in any::<bool>()) {
        let (c_side, r_from, r_to) = if device_sends {
            (SIDE_DEVICE, ebp::Side::Device, ebp::Side::Host)
        } else {
            (SIDE_HOST, ebp::Side::Host, ebp::Side::Device)
        };
        let tx = Auth::new(&key, c_side, Some(session), hello);
        let wire = c_encode_signed(&tx, m.id(), seq, t, &c_pack(&m));
        let k = ebp::SigningKey::from_bytes(key);
        let nonce = ebp::nonce_for(m.id(), Some(session), hello).unwrap();
        let mut rust_wire = [0u8; ebp::MAX_FRAME];
        let n = ebp::encode_signed(seq, t, &m, &k, nonce, r_from, &mut rust_wire).unwrap();
        prop_assert_eq!(&wire[..], &rust_wire[..n], "C and Rust sign differently");
        let mut rx = ebp::LinkAuth::new(k, r_to);
        rx.start_session(session);
        rx.set_hello_nonce(hello);
        let mut d = ebp::Decoder::new();
        d.set_auth(Some(rx));
        let mut got = Vec::new();
        d.push_slice(&wire, |r| got.push(r));
        prop_assert_eq!(got.len(), 1);
        prop_assert_eq!(got[0].unwrap().message, m);
    }

    /// Signed, Rust to C: the daemon signs in Rust, the firmware verifies in C; a replay of
    /// the same frame is refused by C too, and a flipped bit anywhere.
    #[test]
    fn signed_rust_to_c(m in message(), key in any::<[u8; 32]>(), session in 1u64.., hello in any::<u64>(), seq in any::<u16>(), t in any::<u64>(), bit in any::<prop::sample::Index>()) {
        let mut tx = ebp::LinkAuth::new(ebp::SigningKey::from_bytes(key), ebp::Side::Host);
        tx.start_session(session);
        tx.set_hello_nonce(hello);
        let mut wire = [0u8; ebp::MAX_FRAME];
        let n = tx.encode(seq, t, &m, &mut wire).unwrap();
        let mut rx = Auth::new(&key, SIDE_DEVICE, Some(session), hello);
        let twice = [&wire[..n], &wire[..n]].concat();
        let got = c_decode_all_with(Some(&mut rx), &twice);
        prop_assert_eq!(got.len(), 2);
        let CResult::Ok(h, p) = &got[0] else { panic!("C refused a signed Rust frame: {:?}", got[0]) };
        prop_assert_eq!((h.id, h.seq, h.time_us, h.flags), (m.id(), seq, t, 0x03));
        prop_assert_eq!(c_unpack(h.id, p), Some(m));
        let handshake = matches!(m, ebp::Message::Hello(_) | ebp::Message::HelloRequest | ebp::Message::HelloAck(_));
        if handshake {
            prop_assert!(matches!(got[1], CResult::Ok(..)), "handshake frames are not time-checked");
        } else {
            prop_assert_eq!(&got[1], &CResult::Err(ERR_REPLAY));
        }
        let mut bad = wire[..n].to_vec();
        let i = bit.index(n * 8);
        bad[i / 8] ^= 1 << (i % 8);
        let mut rx = Auth::new(&key, SIDE_DEVICE, Some(session), hello);
        for r in c_decode_all_with(Some(&mut rx), &bad) {
            prop_assert!(!matches!(r, CResult::Ok(..)), "bit {} flipped, C accepted it", i);
        }
    }

    /// Garbage: both decoders see the same frame boundaries and accept the same frames.
    #[test]
    fn same_verdicts_on_noise(noise in proptest::collection::vec(any::<u8>(), 0..900)) {
        let c = c_decode_all(&noise);
        let r = rust_decode_all(&noise);
        prop_assert_eq!(c.len(), r.len());
        for (a, b) in c.iter().zip(&r) {
            let c_ok = matches!(a, CResult::Ok(..));
            let r_ok = b.is_ok() || matches!(b, Err(ebp::DecodeError::UnknownMessage { .. } | ebp::DecodeError::BadPayload { .. }));
            prop_assert_eq!(c_ok, r_ok, "C {:?} vs Rust {:?}", a, b);
            if matches!(b, Err(ebp::DecodeError::Overlong)) {
                prop_assert_eq!(a, &CResult::Err(ERR_OVERLONG));
            }
        }
    }

    /// The sequence rule and the time offset: C and Rust agree on every input.
    #[test]
    fn c_and_rust_agree_on_sequence_and_time(prev in any::<u16>(), seq in any::<u16>(), t in any::<[u32; 4]>(), base in 0u64..(1 << 60)) {
        let mut missing = 0u16;
        let step = unsafe { ebp_sequence_step(prev, seq, &mut missing) };
        let want = match ebp::sequence_step(prev, seq) {
            ebp::SeqStep::InOrder => (SEQ_IN_ORDER, 0),
            ebp::SeqStep::Gap { missing } => (SEQ_GAP, missing),
            ebp::SeqStep::Duplicate => (SEQ_DUPLICATE, 0),
            ebp::SeqStep::Older => (SEQ_OLDER, 0),
        };
        prop_assert_eq!((step, missing), want);
        let [t0, t1, t2, t3] = t.map(|x| base + x as u64);
        let pong = ebp::TimePong { host_t0_us: t0, device_rx_us: t1, device_tx_us: t2 };
        let (mut off, mut rtt) = (0, 0);
        unsafe { ebp_time_offset(t0, t1, t2, t3, &mut off, &mut rtt) };
        prop_assert_eq!((off, rtt), pong.offset_and_round_trip(t3));
    }
}

/// The codec's COBS is the `cobs` crate; the Rust encoder's output is `cobs(body) 0x00`, so
/// the crate itself is what C must match.
fn cobs_crate_encode(raw: &[u8], out: &mut [u8]) -> usize {
    cobs::encode(raw, out)
}
