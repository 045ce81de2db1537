//! The C reference against the golden vectors and against the Rust codec, both ways.

use endobridge_protocol as ebp;
use endobridge_protocol_c_check::*;
use proptest::prelude::*;
use serde_json::Value;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn crc_check_value() {
    assert_eq!(unsafe { ebp_crc32c(b"123456789".as_ptr(), 9) }, 0xE306_9283);
}

#[test]
fn c_decoder_agrees_with_every_vector() {
    let v: Value = serde_json::from_str(include_str!("../../vectors/vectors.json")).unwrap();
    for case in v["vectors"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let bytes = hex(case["hex"].as_str().unwrap());
        let got = c_decode_all(&bytes);
        let want = case["results"].as_array().unwrap();
        assert_eq!(got.len(), want.len(), "{name}: {got:?}");
        for (g, w) in got.iter().zip(want) {
            let ok = match (g, w.get("error").and_then(Value::as_str)) {
                (CResult::Ok(h, p), None) => {
                    let o = &w["ok"];
                    let mut fine = o["seq"] == h.seq as u64
                        && o["time_us"] == h.time_us
                        && o["minor"] == h.minor as u64;
                    if o["type"] == "RigSample" {
                        let mut s = RigSample::default();
                        unsafe { ebp_unpack_rig_sample(p.as_ptr(), p.len() as u16, &mut s) };
                        fine &= o["insertion_counts"] == s.insertion_counts as i64
                            && o["roll_counts"] == s.roll_counts as i64
                            && o["knob_ud_counts"] == s.knob_ud_counts as i64
                            && o["knob_lr_counts"] == s.knob_lr_counts as i64
                            && o["buttons"] == s.buttons as u64
                            && o["status"] == s.status as u64;
                    }
                    if o["type"] == "Contact" {
                        let mut c = Contact::default();
                        unsafe { ebp_unpack_contact(p.as_ptr(), p.len() as u16, &mut c) };
                        fine &= o["answers_seq"] == c.answers_seq as u64
                            && o["depth_um"] == c.depth_um as i64
                            && o["force_mn"] == c.force_mn as u64
                            && o["normal_q15"] == serde_json::json!(c.normal_q15);
                    }
                    fine
                }
                // the C decoder leaves message ids and payload contents to the application
                (CResult::Ok(_, _), Some("unknown" | "bad_payload")) => true,
                (CResult::Err(e), Some(kind)) => matches!(
                    (*e, kind),
                    (ERR_CRC, "crc")
                        | (ERR_COBS, "cobs")
                        | (ERR_TRUNCATED, "truncated")
                        | (ERR_LENGTH, "length")
                        | (ERR_VERSION, "version")
                        | (ERR_COBS | ERR_CRC | ERR_TRUNCATED, "cobs_or_crc")
                ),
                _ => false,
            };
            assert!(ok, "{name}: C gave {g:?}, the vector says {w}");
        }
    }
}

fn sample() -> impl Strategy<Value = ebp::RigSample> {
    (any::<[i32; 4]>(), any::<u16>(), any::<u16>()).prop_map(|(c, b, s)| ebp::RigSample {
        insertion_counts: c[0],
        roll_counts: c[1],
        knob_ud_counts: c[2],
        knob_lr_counts: c[3],
        buttons: b,
        status: s,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Firmware encodes a sample in C; the daemon decodes it in Rust.
    #[test]
    fn c_to_rust(s in sample(), seq in any::<u16>(), t in any::<u64>()) {
        let cs = RigSample { insertion_counts: s.insertion_counts, roll_counts: s.roll_counts, knob_ud_counts: s.knob_ud_counts, knob_lr_counts: s.knob_lr_counts, buttons: s.buttons, status: s.status };
        let mut payload = [0u8; 20];
        unsafe { ebp_pack_rig_sample(&cs, payload.as_mut_ptr()) };
        let wire = c_encode(ebp::ID_RIG_SAMPLE, seq, t, &payload);
        let mut rust_wire = [0u8; ebp::MAX_FRAME];
        let n = ebp::encode(seq, t, &ebp::Message::RigSample(s), &mut rust_wire).unwrap();
        prop_assert_eq!(&wire[..], &rust_wire[..n], "C and Rust write different bytes");
        let mut d = ebp::Decoder::new();
        let mut got = Vec::new();
        d.push_slice(&wire, |r| got.push(r));
        prop_assert_eq!(got.len(), 1);
        prop_assert_eq!(got[0].unwrap().message, ebp::Message::RigSample(s));
    }

    /// The daemon answers with a Contact in Rust; the firmware decodes it in C.
    #[test]
    fn rust_to_c(answers in any::<u16>(), flags in any::<u8>(), depth in any::<i32>(), n in any::<[i16; 3]>(), force in any::<u32>(), seq in any::<u16>(), t in any::<u64>()) {
        let c = ebp::Contact { answers_seq: answers, flags, depth_um: depth, normal_q15: n, force_mn: force };
        let mut wire = [0u8; ebp::MAX_FRAME];
        let len = ebp::encode(seq, t, &ebp::Message::Contact(c), &mut wire).unwrap();
        let got = c_decode_all(&wire[..len]);
        prop_assert_eq!(got.len(), 1);
        let CResult::Ok(h, p) = &got[0] else { panic!("C refused a Rust frame: {:?}", got[0]) };
        prop_assert_eq!((h.id, h.seq, h.time_us), (ebp::ID_CONTACT, seq, t));
        let mut cc = Contact::default();
        unsafe { ebp_unpack_contact(p.as_ptr(), p.len() as u16, &mut cc) };
        prop_assert_eq!((cc.answers_seq, cc.flags, cc.depth_um, cc.normal_q15, cc.force_mn), (answers, flags, depth, n, force));
    }

    /// Garbage: both decoders see the same frame boundaries and accept the same frames.
    #[test]
    fn same_verdicts_on_noise(noise in proptest::collection::vec(any::<u8>(), 0..600)) {
        let c = c_decode_all(&noise);
        let mut d = ebp::Decoder::new();
        let mut r = Vec::new();
        d.push_slice(&noise, |x| r.push(x));
        prop_assert_eq!(c.len(), r.len());
        for (a, b) in c.iter().zip(&r) {
            let c_ok = matches!(a, CResult::Ok(..));
            let r_ok = b.is_ok() || matches!(b, Err(ebp::DecodeError::UnknownMessage { .. } | ebp::DecodeError::BadPayload { .. }));
            prop_assert_eq!(c_ok, r_ok, "C {:?} vs Rust {:?}", a, b);
        }
    }
}
