//! The segmentation of SPEC.md §6 (CAN) and §7 (HID), without allocation: a frame body is
//! cut into data fields of a segment byte (0x80 first, then 1, 2, … mod 128) and up to
//! `chunk` body bytes; the receiver reassembles by the header's length and checks the CRC
//! (and, given a [`LinkAuth`], the tag of a signed body: SPEC.md §9).

use crate::{
    DecodeError, Frame, HEADER_LEN, LinkAuth, MAX_BODY, MAX_PAYLOAD, MAX_SIGNED_PAYLOAD, TAG_LEN,
    decode_body_with, header_flags,
};

pub const DEVICE_TO_HOST_ID: u32 = 0x510;
pub const HOST_TO_DEVICE_ID: u32 = 0x520;
/// Body bytes per classic CAN frame (8 data bytes, one is the segment byte).
pub const CLASSIC_CHUNK: usize = 7;
/// Body bytes per CAN FD frame (64 data bytes).
pub const FD_CHUNK: usize = 63;
/// Longest data field a segment needs (CAN FD).
pub const MAX_FIELD: usize = 64;

/// The data fields carrying `body`, each as (bytes, length); `chunk` is clamped to 1..=63.
pub fn segments(body: &[u8], chunk: usize) -> impl Iterator<Item = ([u8; MAX_FIELD], usize)> + '_ {
    let chunk = chunk.clamp(1, MAX_FIELD - 1);
    body.chunks(chunk).enumerate().map(|(i, part)| {
        let mut d = [0u8; MAX_FIELD];
        d[0] = if i == 0 { 0x80 } else { (i % 128) as u8 };
        d[1..1 + part.len()].copy_from_slice(part);
        (d, part.len() + 1)
    })
}

/// Why segments were thrown away.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SegmentError {
    /// A continuation without a first segment, or out of order (a lost CAN frame).
    #[error("segment out of order: the body in progress was dropped (a CAN frame was lost)")]
    OutOfOrder,
    /// The header announces more than a body can hold (len over 240, or 224 signed: SPEC.md §6).
    #[error("the header announces a payload over {MAX_PAYLOAD} bytes (224 signed): body dropped")]
    TooLong,
    /// The body was complete but did not decode.
    #[error("{0}")]
    Frame(DecodeError),
}

/// Reassembles bodies from the data fields of one direction.
#[derive(Clone, Debug)]
pub struct Reassembler {
    buf: [u8; MAX_BODY],
    len: usize,
    next_index: Option<u8>,
    last_len: usize,
    auth: Option<LinkAuth>,
}

impl Default for Reassembler {
    fn default() -> Self {
        Self::new()
    }
}

impl Reassembler {
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_BODY],
            len: 0,
            next_index: None,
            last_len: 0,
            auth: None,
        }
    }

    /// Authenticated mode on (`Some`) or off (`None`), as [`crate::Decoder::set_auth`].
    pub fn set_auth(&mut self, auth: Option<LinkAuth>) {
        self.auth = auth;
    }

    pub fn auth_mut(&mut self) -> Option<&mut LinkAuth> {
        self.auth.as_mut()
    }

    /// Feed one data field; returns a frame (or why one was lost) when a body completes.
    pub fn push(&mut self, data: &[u8]) -> Option<Result<Frame, SegmentError>> {
        let (&head, part) = data.split_first()?;
        if head & 0x80 != 0 {
            self.len = 0;
            self.next_index = Some(1);
        } else if self.next_index != Some(head) {
            let had = self.next_index.take().is_some();
            self.len = 0;
            return had.then_some(Err(SegmentError::OutOfOrder));
        } else {
            self.next_index = Some(((head as usize + 1) % 128) as u8);
        }
        let n = part.len().min(MAX_BODY - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&part[..n]);
        self.len += n;
        if self.len < HEADER_LEN {
            return None;
        }
        let len = u16::from_le_bytes([self.buf[6], self.buf[7]]) as usize;
        let signed = self.buf[3] & header_flags::SIGNED != 0;
        let (tag_len, max) = if signed {
            (TAG_LEN, MAX_SIGNED_PAYLOAD)
        } else {
            (0, MAX_PAYLOAD)
        };
        if len > max {
            self.len = 0;
            self.next_index = None;
            return Some(Err(SegmentError::TooLong));
        }
        let total = HEADER_LEN + len + 4 + tag_len;
        if self.len < total {
            return None;
        }
        let r =
            decode_body_with(&self.buf[..total], self.auth.as_mut()).map_err(SegmentError::Frame);
        self.last_len = total;
        self.len = 0;
        self.next_index = None;
        Some(r)
    }

    /// The body completed last (valid until the next push), for adapters that forward bytes.
    pub fn last_body(&self) -> &[u8] {
        &self.buf[..self.last_len]
    }
}
