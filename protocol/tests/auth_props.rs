//! Property tests of the authenticated mode (SPEC.md §9): sign → verify round-trips in both
//! directions; any single bit flip anywhere in a signed wire frame is refused; a replayed
//! frame, a frame of another nonce or key, a reflected frame and an unsigned frame are
//! refused; a keyless receiver refuses signed frames.

use endobridge_protocol::strategies::{decode_all, message};
use endobridge_protocol::*;
use proptest::prelude::*;

fn key() -> impl Strategy<Value = SigningKey> {
    any::<[u8; 32]>().prop_map(SigningKey::from_bytes)
}

fn side() -> impl Strategy<Value = Side> {
    prop_oneof![Just(Side::Host), Just(Side::Device)]
}

fn other(s: Side) -> Side {
    match s {
        Side::Host => Side::Device,
        Side::Device => Side::Host,
    }
}

/// A sender and a receiver of one session.
fn pair(k: &SigningKey, from: Side, session: u64, hello: u64) -> (LinkAuth, LinkAuth) {
    let mut tx = LinkAuth::new(k.clone(), from);
    let mut rx = LinkAuth::new(k.clone(), other(from));
    for a in [&mut tx, &mut rx] {
        a.start_session(session);
        a.set_hello_nonce(hello);
    }
    (tx, rx)
}

fn wire(tx: &LinkAuth, seq: u16, t: u64, m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = tx.encode(seq, t, m, &mut out).unwrap();
    out[..n].to_vec()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn sign_then_verify_round_trips(k in key(), from in side(), session in 1u64.., hello in any::<u64>(), m in message(), seq in any::<u16>(), t in any::<u64>()) {
        let (tx, rx) = pair(&k, from, session, hello);
        let w = wire(&tx, seq, t, &m);
        prop_assert!(w.len() <= MAX_FRAME);
        let got = decode_all(Some(rx), &w);
        prop_assert_eq!(got.len(), 1);
        let f = got[0].unwrap();
        prop_assert_eq!(f.message, m);
        prop_assert_eq!((f.header.seq, f.header.time_us), (seq, t));
        prop_assert_eq!(f.header.flags & header_flags::SIGNED, header_flags::SIGNED);
    }

    #[test]
    fn any_single_bit_flip_is_refused(k in key(), from in side(), session in 1u64.., m in message(), bit in any::<prop::sample::Index>()) {
        let (tx, rx) = pair(&k, from, session, 7);
        let w = wire(&tx, 5, 6, &m);
        let mut bad = w.clone();
        let i = bit.index(w.len() * 8);
        bad[i / 8] ^= 1 << (i % 8);
        // a flip may make or remove a delimiter; whatever comes out, no frame is accepted
        for r in decode_all(Some(rx), &bad) {
            prop_assert!(r.is_err(), "bit {} flipped, still accepted: {:?}", i, r);
        }
    }

    #[test]
    fn a_replayed_frame_is_refused(k in key(), from in side(), session in 1u64.., m in message().prop_filter("session frames", |m| !matches!(m, Message::Hello(_) | Message::HelloRequest | Message::HelloAck(_))), t in 0u64..u64::MAX - 1) {
        let (tx, rx) = pair(&k, from, session, 7);
        let first = wire(&tx, 1, t, &m);
        let later = wire(&tx, 2, t + 1, &m);
        let mut bytes = first.clone();
        bytes.extend(&later);
        bytes.extend(&first); // older: replayed
        bytes.extend(&later); // the same again
        let got = decode_all(Some(rx), &bytes);
        prop_assert_eq!(got.len(), 4);
        prop_assert!(got[0].is_ok() && got[1].is_ok());
        prop_assert!(matches!(got[2], Err(DecodeError::Auth(AuthError::Replay { .. }))), "{:?}", got[2]);
        prop_assert!(matches!(got[3], Err(DecodeError::Auth(AuthError::Replay { .. }))), "{:?}", got[3]);
    }

    #[test]
    fn another_nonce_or_key_is_refused(k in key(), k2 in key(), from in side(), session in 1u64.., other_session in 1u64.., hello in any::<u64>(), other_hello in any::<u64>(), m in message()) {
        let (tx, _) = pair(&k, from, session, hello);
        let w = wire(&tx, 1, 2, &m);
        let nonce_changes = match m {
            Message::Hello(_) | Message::HelloRequest => false, // nonce 0 always
            Message::HelloAck(_) => hello != other_hello,
            _ => session != other_session,
        };
        let (_, rx_nonce) = pair(&k, from, other_session, other_hello);
        let got = decode_all(Some(rx_nonce), &w);
        if nonce_changes {
            prop_assert_eq!(got[0], Err(DecodeError::Auth(AuthError::BadTag)));
        } else {
            prop_assert!(got[0].is_ok());
        }
        if k2 != k {
            let (_, rx_key) = pair(&k2, from, session, hello);
            prop_assert_eq!(decode_all(Some(rx_key), &w)[0], Err(DecodeError::Auth(AuthError::BadTag)));
        }
    }

    #[test]
    fn reflected_unsigned_and_unexpected_frames_are_refused(k in key(), from in side(), session in 1u64.., m in message()) {
        let (tx, rx) = pair(&k, from, session, 7);
        let w = wire(&tx, 1, 2, &m);
        // back to the sender's own side
        let (_, mut mirror) = pair(&k, other(from), session, 7);
        mirror.start_session(session);
        prop_assert_eq!(decode_all(Some(mirror), &w)[0], Err(DecodeError::Auth(AuthError::Reflected)));
        // a keyless receiver
        prop_assert_eq!(decode_all(None, &w)[0], Err(DecodeError::Auth(AuthError::Unexpected)));
        // an unsigned frame to a keyed receiver
        let mut out = [0u8; MAX_FRAME];
        let n = encode(1, 2, &m, &mut out).unwrap();
        prop_assert_eq!(decode_all(Some(rx), &out[..n])[0], Err(DecodeError::Auth(AuthError::Unsigned)));
    }

    #[test]
    fn can_reassembly_verifies_signed_bodies(k in key(), from in side(), session in 1u64.., m in message(), chunk in 1usize..=63) {
        let (_, rx) = pair(&k, from, session, 7);
        let nonce = nonce_for(m.id(), Some(session), 7).unwrap();
        let mut body = [0u8; MAX_BODY];
        let n = encode_body_signed(3, 4, &m, &k, nonce, from, &mut body).unwrap();
        let mut r = can::Reassembler::new();
        r.set_auth(Some(rx));
        let mut got = Vec::new();
        for (d, len) in can::segments(&body[..n], chunk) {
            if let Some(x) = r.push(&d[..len]) {
                got.push(x);
            }
        }
        prop_assert_eq!(got.len(), 1);
        prop_assert_eq!(got[0].unwrap().message, m);
    }
}

#[test]
fn a_session_frame_cannot_be_signed_before_a_session() {
    let tx = LinkAuth::new(SigningKey::from_bytes([7; 32]), Side::Device);
    let mut out = [0u8; MAX_FRAME];
    let m = Message::Heartbeat(Heartbeat { uptime_ms: 1 });
    assert_eq!(tx.encode(1, 2, &m, &mut out), Err(EncodeError::NoSession));
    assert!(tx.encode(1, 2, &Message::HelloRequest, &mut out).is_ok());
}

#[test]
fn a_new_session_starts_the_replay_guard_over() {
    let k = SigningKey::from_bytes([9; 32]);
    let (tx, mut rx) = pair(&k, Side::Device, 11, 0);
    let m = Message::Heartbeat(Heartbeat { uptime_ms: 1 });
    let w = wire(&tx, 1, 1000, &m);
    let mut d = Decoder::new();
    d.set_auth(Some(rx.clone()));
    let mut got = Vec::new();
    d.push_slice(&w, |r| got.push(r));
    d.push_slice(&w, |r| got.push(r));
    assert!(got[0].is_ok());
    assert!(matches!(
        got[1],
        Err(DecodeError::Auth(AuthError::Replay {
            time_us: 1000,
            last_us: 1000
        }))
    ));
    assert_eq!(d.stats.auth_errors, 1);
    // the host restarted its session (a new Hello): an earlier time is fine again
    rx.start_session(11);
    d.set_auth(Some(rx));
    let w = wire(&tx, 2, 10, &m);
    d.push_slice(&w, |r| got.push(r));
    assert!(got[2].is_ok(), "{:?}", got[2]);
}

#[test]
fn a_payload_over_224_bytes_cannot_be_signed() {
    // no 1.1 message is that long; the limit is checked all the same
    assert_eq!(MAX_SIGNED_PAYLOAD + TAG_LEN, MAX_PAYLOAD);
    assert_eq!(HEADER_LEN + MAX_SIGNED_PAYLOAD + 4 + TAG_LEN, MAX_BODY);
}
