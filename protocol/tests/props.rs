//! Property tests of the codec: round trip, garbage never panics and the decoder always
//! resynchronises, any split of the input decodes the same, the framing limits (262 COBS
//! bytes, len ≤ 240) hold whatever the content, and the sequence rule is one formula.

use endobridge_protocol::strategies::message;
use endobridge_protocol::*;
use proptest::prelude::*;

fn wire(seq: u16, t: u64, m: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(seq, t, m, &mut out).unwrap();
    out[..n].to_vec()
}

fn decode_all(bytes: &[u8]) -> Vec<Result<Frame, DecodeError>> {
    strategies::decode_all(None, bytes)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn round_trip(m in message(), seq in any::<u16>(), t in any::<u64>()) {
        let w = wire(seq, t, &m);
        prop_assert_eq!(w.iter().filter(|b| **b == 0).count(), 1, "exactly one delimiter");
        prop_assert!(w.len() <= MAX_FRAME);
        let got = decode_all(&w);
        prop_assert_eq!(got.len(), 1);
        let f = got[0].unwrap();
        prop_assert_eq!(f.message, m);
        prop_assert_eq!((f.header.seq, f.header.time_us), (seq, t));
    }

    #[test]
    fn garbage_never_panics_and_the_next_frame_decodes(garbage in proptest::collection::vec(any::<u8>(), 0..700), m in message()) {
        let mut bytes = garbage.clone();
        bytes.push(0);
        bytes.extend(wire(1, 2, &m));
        let got = decode_all(&bytes);
        let last = got.last().expect("the good frame yields a result");
        prop_assert_eq!(last.unwrap().message, m);
    }

    #[test]
    fn any_split_decodes_the_same(ms in proptest::collection::vec(message(), 1..6), cuts in proptest::collection::vec(any::<prop::sample::Index>(), 0..12)) {
        let mut bytes = Vec::new();
        for (i, m) in ms.iter().enumerate() {
            bytes.extend(wire(i as u16, i as u64, m));
        }
        let whole = decode_all(&bytes);
        let mut points: Vec<usize> = cuts.iter().map(|c| c.index(bytes.len() + 1)).collect();
        points.sort();
        let mut d = Decoder::new();
        let mut split = Vec::new();
        let mut at = 0;
        for p in points.into_iter().chain([bytes.len()]) {
            d.push_slice(&bytes[at..p], |r| split.push(r));
            at = p;
        }
        prop_assert_eq!(&whole, &split);
        prop_assert_eq!(whole.len(), ms.len());
    }

    #[test]
    fn a_flipped_bit_is_caught(m in message(), bit in 0usize..2000) {
        let w = wire(5, 6, &m);
        let body_bits = (w.len() - 1) * 8;
        let mut bad = w.clone();
        let k = bit % body_bits;
        bad[k / 8] ^= 1 << (k % 8);
        // a flipped bit may create a delimiter and split the frame: no result may be a
        // different valid message
        for f in decode_all(&bad).into_iter().flatten() {
            prop_assert_eq!(f.message, m, "corruption went undetected");
        }
    }

    #[test]
    fn more_than_262_cobs_bytes_is_overlong_and_the_next_frame_decodes(
        run in proptest::collection::vec(1u8..=255, 263..900),
        m in message(),
    ) {
        let mut bytes = run.clone();
        bytes.push(0);
        bytes.extend(wire(3, 4, &m));
        let got = decode_all(&bytes);
        prop_assert_eq!(got.len(), 2);
        prop_assert_eq!(got[0], Err(DecodeError::Overlong));
        prop_assert_eq!(got[1].unwrap().message, m);
    }

    #[test]
    fn at_most_262_cobs_bytes_is_never_overlong(run in proptest::collection::vec(1u8..=255, 1..=262)) {
        let mut bytes = run.clone();
        bytes.push(0);
        let got = decode_all(&bytes);
        prop_assert_eq!(got.len(), 1);
        prop_assert!(got[0] != Err(DecodeError::Overlong));
    }

    #[test]
    fn len_over_240_is_refused_even_with_a_valid_crc(len in 241usize..=300, fill in any::<u8>(), seq in any::<u16>()) {
        // a body whose header, payload and CRC all agree: only the limit refuses it
        let mut body = vec![fill; HEADER_LEN + len + 4];
        body[..HEADER_LEN].copy_from_slice(&Header { major: 1, minor: 1, id: ID_RIG_SAMPLE, flags: 0, seq, len: len as u16, time_us: 9 }.to_bytes());
        let crc = CRC.checksum(&body[..HEADER_LEN + len]);
        body[HEADER_LEN + len..].copy_from_slice(&crc.to_le_bytes());
        prop_assert!(matches!(decode_body(&body), Err(DecodeError::Length { .. })), "{:?}", decode_body(&body));
    }

    #[test]
    fn cobs_never_writes_an_empty_block_after_a_final_ff_block(data in proptest::collection::vec(1u8..=255, 1..700)) {
        // zero-free data of n bytes: ceil(n / 254) blocks, no trailing 0x01
        let mut out = vec![0u8; cobs::max_encoding_length(data.len())];
        let n = cobs::encode(&data, &mut out);
        prop_assert_eq!(n, data.len() + data.len().div_ceil(254));
    }

    #[test]
    fn sequence_rule_is_one_formula(prev in any::<u16>(), seq in any::<u16>()) {
        let d = seq.wrapping_sub(prev);
        let step = sequence_step(prev, seq);
        match d {
            0 => prop_assert_eq!(step, SeqStep::Duplicate),
            1 => prop_assert_eq!(step, SeqStep::InOrder),
            2..=32768 => prop_assert_eq!(step, SeqStep::Gap { missing: d - 1 }),
            _ => prop_assert_eq!(step, SeqStep::Older),
        }
        // the missing count plus the frame itself is exactly the distance moved
        if step.advances() {
            prop_assert_eq!(prev.wrapping_add(sequence_gap(prev, seq)).wrapping_add(1), seq);
        }
    }
}
