//! A session read back for replay or assessment, whatever file it came in: an MCAP
//! recording read whole (its damage skipped and named in [`Recording::health`]), or a raw
//! `.bin` stream replayed at 1 kHz. `endobridge replay` and the assessment read it the same way.

use super::raw::RawStream;
use super::{Recording, SessionError};
use std::collections::BTreeMap;
use std::path::Path;

/// The rate a raw stream is replayed at: the rig's own sample rate.
pub const RAW_RATE_HZ: u32 = 1000;

/// A session's received bytes as read from its file.
pub enum Source {
    Mcap(Recording),
    Raw(RawStream),
}

impl Source {
    /// Read `path`: a raw stream where it ends in `.bin`, else an MCAP recording.
    pub fn read(path: &Path) -> Result<Self, SessionError> {
        Ok(
            if path.extension().and_then(|e| e.to_str()) == Some("bin") {
                Self::Raw(RawStream::read(path, RAW_RATE_HZ)?)
            } else {
                Self::Mcap(super::read_recording(path)?)
            },
        )
    }

    /// The recording's `endobridge` metadata (calibration, scene hash); none for a raw stream.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        static NONE: BTreeMap<String, String> = BTreeMap::new();
        match self {
            Self::Mcap(r) => &r.metadata,
            Self::Raw(_) => &NONE,
        }
    }

    /// The calibration recorded with the session (TOML), where there is one.
    pub fn recorded_calibration(&self) -> Option<&str> {
        self.metadata()
            .get("calibration")
            .map(String::as_str)
            .filter(|t| !t.is_empty())
    }

    /// How many received pieces a replay is fed.
    pub fn pieces(&self) -> usize {
        match self {
            Self::Mcap(r) => r.rx.len(),
            Self::Raw(s) => s.len(),
        }
    }

    /// The received bytes in all.
    pub fn bytes(&self) -> usize {
        match self {
            Self::Mcap(r) => r.rx.iter().map(|c| c.1.len()).sum(),
            Self::Raw(s) => s.len_bytes(),
        }
    }

    /// The received pieces in order, each with its host time in µs.
    pub fn chunks(&self) -> Box<dyn Iterator<Item = (u64, &[u8])> + '_> {
        match self {
            Self::Mcap(r) => Box::new(r.rx.iter().map(|(t, b)| (*t, b.as_slice()))),
            Self::Raw(s) => Box::new(s.chunks()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bin_file_is_a_raw_stream_and_counts_its_pieces_and_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.bin");
        std::fs::write(&p, [1, 2, 0, 3, 0, 4]).unwrap();
        let s = Source::read(&p).unwrap();
        assert!(matches!(s, Source::Raw(_)));
        assert_eq!((s.pieces(), s.bytes()), (3, 6));
        assert!(s.metadata().is_empty() && s.recorded_calibration().is_none());
        let c: Vec<(u64, Vec<u8>)> = s.chunks().map(|(t, b)| (t, b.to_vec())).collect();
        assert_eq!(
            c,
            vec![(0, vec![1, 2, 0]), (1000, vec![3, 0]), (2000, vec![4])]
        );
    }

    #[test]
    fn another_file_is_read_as_mcap_and_a_missing_one_is_named() {
        let e = Source::read(Path::new("/nonexistent/s.mcap"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("/nonexistent/s.mcap"), "{e}");
    }
}
