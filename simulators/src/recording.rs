//! Recorded sessions as the simulator plays them back: an MCAP recording's `/rig/rx` bytes at
//! their recorded times, or a raw stream (`.bin`, as `endobridge-sim record` writes) split at
//! its delimiters, one frame per 1/rate s.

use anyhow::{Context, Result, bail};

/// (µs from the start, bytes) in order.
pub fn chunks(path: &str, rate_hz: u32) -> Result<Vec<(u64, Vec<u8>)>> {
    let bytes = std::fs::read(path).with_context(|| format!("{path}: cannot read"))?;
    if path.ends_with(".bin") {
        return Ok(split_raw(&bytes, rate_hz));
    }
    if !bytes.starts_with(mcap::MAGIC) {
        bail!("{path}: not an MCAP recording");
    }
    let opts = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let mut out: Vec<(u64, Vec<u8>)> = Vec::new();
    for m in mcap::MessageStream::new_with_options(&bytes, opts)? {
        let Ok(m) = m else { break }; // a recording cut short ends in a partial record
        if m.channel.topic == "/rig/rx" {
            out.push((m.log_time / 1000, m.data.into_owned()));
        }
    }
    if let Some(first) = out.first().map(|c| c.0) {
        out.iter_mut().for_each(|c| c.0 -= first);
    }
    Ok(out)
}

/// A raw stream cut after every delimiter, frame `k` at `k / rate` s: the pieces of
/// [`endobridge_protocol::delimited_pieces`], copied.
pub fn split_raw(bytes: &[u8], rate_hz: u32) -> Vec<(u64, Vec<u8>)> {
    endobridge_protocol::delimited_pieces(bytes, rate_hz)
        .map(|(t, piece)| (t, piece.to_vec()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_streams_split_at_delimiters_on_the_rate() {
        let c = split_raw(&[1, 2, 0, 3, 0, 0, 4], 1000);
        assert_eq!(
            c,
            vec![
                (0, vec![1, 2, 0]),
                (1000, vec![3, 0]),
                (2000, vec![0]),
                (3000, vec![4])
            ]
        );
    }

    #[test]
    fn the_fixtures_split_into_their_frames() {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/fixtures/intubation_clean.bin"
        );
        let c = chunks(p, 500).unwrap();
        assert_eq!(c.len(), 401, "Hello and 400 samples");
        assert_eq!(c[400].0, 800_000);
        assert!(
            chunks(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"), 500)
                .unwrap_err()
                .to_string()
                .contains("not an MCAP")
        );
    }
}
