//! Raw rig byte streams (`.bin`, as `endobridge-sim record` writes them): the bytes a rig
//! sent, without timing, replayed one delimiter-ended piece (a frame, where the stream is
//! intact) per 1/rate s. In the data flow this stands where [`super::read`] stands for MCAP:
//! before `service::replay`.
//!
//! A raw stream has no structure beyond its frames, so nothing in it can declare a size:
//! the file is read once (a regular file, its stated size reserved first) and the pieces are
//! slices of it, never copies, so memory stays at the file's size whatever the bytes are.
//! Damage shows as frames that do not decode (the decoder's CRC and length checks), which
//! the replay counts and [`RawStream::offset_of`] places in the file.

use super::SessionError;
use std::path::Path;

/// A raw stream read into memory.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RawStream {
    bytes: Vec<u8>,
    rate_hz: u32,
}

impl RawStream {
    /// Read `path`, to be replayed at `rate_hz` pieces a second.
    pub fn read(path: &Path, rate_hz: u32) -> Result<Self, SessionError> {
        Ok(Self::from_bytes(super::read_file(path)?, rate_hz))
    }

    pub fn from_bytes(bytes: Vec<u8>, rate_hz: u32) -> Self {
        Self {
            bytes,
            rate_hz: rate_hz.max(1),
        }
    }

    /// The stream's length in bytes.
    pub fn len_bytes(&self) -> usize {
        self.bytes.len()
    }

    /// How many pieces [`Self::chunks`] yields.
    pub fn len(&self) -> usize {
        let delimiters = self.bytes.iter().filter(|&&b| b == 0).count();
        delimiters + usize::from(self.bytes.last().is_some_and(|&b| b != 0))
    }

    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The stream cut after every delimiter, piece `k` at `k / rate` s (µs), without copying:
    /// [`endobridge_protocol::delimited_pieces`], the cut the simulator's
    /// `endobridge_sim::recording::split_raw` makes too.
    pub fn chunks(&self) -> impl Iterator<Item = (u64, &[u8])> + '_ {
        endobridge_protocol::delimited_pieces(&self.bytes, self.rate_hz)
    }

    /// The byte offset where piece `k` starts (None past the end).
    pub fn offset_of(&self, k: usize) -> Option<u64> {
        let mut at = 0u64;
        for (i, (_, piece)) in self.chunks().enumerate() {
            if i == k {
                return Some(at);
            }
            at += piece.len() as u64;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_end_at_delimiters_on_the_rate_clock() {
        let bytes = [1, 2, 0, 3, 0, 0, 4];
        let s = RawStream::from_bytes(bytes.to_vec(), 1000);
        // each piece's time and length, and together the stream whole: the cut exactly
        let c: Vec<(u64, usize)> = s.chunks().map(|(t, b)| (t, b.len())).collect();
        assert_eq!(c, [(0, 3), (1000, 2), (2000, 1), (3000, 1)]);
        assert_eq!(
            s.chunks().flat_map(|(_, b)| b.to_vec()).collect::<Vec<_>>(),
            bytes
        );
        // the cut the simulator makes of what it records
        let sim = endobridge_sim::recording::split_raw(&bytes, 1000);
        assert!(s.chunks().eq(sim.iter().map(|(t, b)| (*t, b.as_slice()))));
        assert_eq!(s.len(), 4);
        assert_eq!(s.offset_of(0), Some(0));
        assert_eq!(s.offset_of(1), Some(3));
        assert_eq!(s.offset_of(3), Some(6));
        assert_eq!(s.offset_of(4), None);
        let empty = RawStream::from_bytes(Vec::new(), 0);
        assert_eq!((empty.len(), empty.chunks().count()), (0, 0));
        assert_eq!(RawStream::from_bytes(vec![0], 500).len(), 1);
    }

    #[test]
    fn a_device_or_a_directory_is_refused_not_read_forever() {
        for p in ["/dev/zero", "/"] {
            let e = RawStream::read(Path::new(p), 1000).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{p}: {e}");
        }
    }
}
