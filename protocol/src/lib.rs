//! endobridge-protocol: the wire protocol between the rig (the cabinet's electronics, the
//! haptics team's firmware) and the daemon. `no_std`, no allocation; `SPEC.md` beside this
//! crate is normative and `vectors/` holds golden frames written from the spec.
//!
//! In the data flow this is the first and the last step of the haptic path: rig bytes go
//! through [`Decoder`] into [`Frame`]s; [`encode`] turns the answer back into bytes.
//!
//! Framing: `COBS(header | payload | CRC-32C) 0x00`. COBS is the `cobs` crate (it writes
//! Cheshire & Baker's encoding: nothing after a final 0xFF block, which SPEC.md §2 requires)
//! and CRC-32C (Castagnoli, check value 0xE3069283) the `crc` crate. Sequence numbers are
//! classified by [`sequence_step`] (SPEC.md §3.1).
//!
//! Links on a network may run the authenticated mode of SPEC.md §9 ([`auth`]): the same
//! frames with a 16-byte HMAC-SHA256 tag, refused unless signed with the shared key.
//!
//! The `strategies` feature (off by default) adds [`strategies`]: proptest strategies for
//! arbitrary messages, for property tests here and in `c-check`.
#![no_std]

pub mod auth;
pub mod can;
pub mod messages;
#[cfg(feature = "strategies")]
pub mod strategies;

pub use auth::{
    AuthError, KeyError, LinkAuth, MAX_SIGNED_PAYLOAD, ReplayGuard, Side, SigningKey, TAG_LEN,
    decode_body_signed, encode_body_signed, encode_signed, nonce_for,
};
pub use messages::*;

/// Protocol major version this crate speaks. A frame with another major is refused.
pub const PROTOCOL_MAJOR: u8 = 1;
/// Protocol minor version this crate writes. Minors only append payload fields.
pub const PROTOCOL_MINOR: u8 = 1;
/// Bytes of the frame header.
pub const HEADER_LEN: usize = 16;
/// Largest payload a frame may carry.
pub const MAX_PAYLOAD: usize = 240;
/// Largest frame body (header, payload, CRC) before COBS.
pub const MAX_BODY: usize = HEADER_LEN + MAX_PAYLOAD + 4;
/// Largest frame on the wire, delimiter included: COBS adds at most one byte per 254 (and
/// one at the start), plus the 0x00 that ends it: 263.
pub const MAX_FRAME: usize = cobs::max_encoding_length(MAX_BODY) + 1;
/// Most COBS bytes between two delimiters (262): one more and the frame is discarded.
pub const MAX_COBS: usize = MAX_FRAME - 1;

/// CRC-32C (iSCSI, Castagnoli): poly 0x1EDC6F41, init 0xFFFFFFFF, reflected in and out,
/// xorout 0xFFFFFFFF, check("123456789") = 0xE3069283.
pub const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// Bits of the header's `flags` (SPEC.md §3, §9).
pub mod header_flags {
    /// The body ends with a 16-byte tag after the CRC (authenticated mode).
    pub const SIGNED: u8 = 1 << 0;
    /// Set by the host on what it signs, clear on what a device signs: a reflected frame is
    /// refused.
    pub const FROM_HOST: u8 = 1 << 1;
}

/// The 16-byte frame header (little-endian). In memory it is laid out as the C reference's
/// `ebp_header` (`#[repr(C)]`), so the C reference's tests pass it to C as it is.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Header {
    pub major: u8,
    pub minor: u8,
    pub id: u8,
    /// [`header_flags`]: 0 on an unsigned link.
    pub flags: u8,
    /// Per direction, wraps from 65535 to 0.
    pub seq: u16,
    pub len: u16,
    /// Sender's clock in µs (the device's own for device → host).
    pub time_us: u64,
}

impl Header {
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[0] = self.major;
        b[1] = self.minor;
        b[2] = self.id;
        b[3] = self.flags;
        b[4..6].copy_from_slice(&self.seq.to_le_bytes());
        b[6..8].copy_from_slice(&self.len.to_le_bytes());
        b[8..16].copy_from_slice(&self.time_us.to_le_bytes());
        b
    }

    pub fn from_bytes(b: &[u8; HEADER_LEN]) -> Self {
        Self {
            major: b[0],
            minor: b[1],
            id: b[2],
            flags: b[3],
            seq: u16::from_le_bytes([b[4], b[5]]),
            len: u16::from_le_bytes([b[6], b[7]]),
            time_us: u64::from_le_bytes([b[8], b[9], b[10], b[11], b[12], b[13], b[14], b[15]]),
        }
    }
}

/// A decoded frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub header: Header,
    pub message: Message,
}

/// Why a frame was refused. Every variant is survivable: the decoder resynchronises at the
/// next delimiter, and the link counts the discard (SPEC.md §2, "Receiving").
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// More than [`MAX_COBS`] bytes without a delimiter (garbage or a lost delimiter).
    #[error(
        "more than {MAX_COBS} bytes without a delimiter (a frame is at most {MAX_FRAME} with it)"
    )]
    Overlong,
    /// Not valid COBS.
    #[error("invalid COBS encoding")]
    Cobs,
    /// Shorter than a header and a CRC.
    #[error("frame of {len} bytes is shorter than a header and CRC")]
    Truncated { len: usize },
    /// The CRC does not match.
    #[error("CRC mismatch: computed {expected:#010x}, frame says {found:#010x}")]
    Crc { expected: u32, found: u32 },
    /// The header's length disagrees with the bytes received, or is over [`MAX_PAYLOAD`].
    #[error("header declares {declared} payload bytes, frame has {actual} (at most {MAX_PAYLOAD})")]
    Length { declared: u16, actual: usize },
    /// Another protocol major version: answer with an `Error` saying what we speak.
    #[error(
        "protocol version {major}.{minor} is not supported: this side speaks {PROTOCOL_MAJOR}.x"
    )]
    Version { major: u8, minor: u8 },
    /// A message id this version does not know.
    #[error("unknown message id {id:#04x} (seq {seq})")]
    UnknownMessage { id: u8, seq: u16 },
    /// A field is out of its range (e.g. an Error text longer than its array). The frame
    /// itself was sound (its CRC and header held), so its `seq` counts in the sequence.
    #[error("malformed payload for message id {id:#04x} (seq {seq})")]
    BadPayload { id: u8, seq: u16 },
    /// Authenticated mode (SPEC.md §9): unsigned on a keyed link, forged, reflected,
    /// replayed, or signed on a link without a key.
    #[error("{0}")]
    Auth(AuthError),
}

/// Why a frame could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The output buffer is smaller than this frame needs ([`MAX_FRAME`] always suffices).
    #[error("output buffer too small: {needed} bytes needed")]
    BufferTooSmall { needed: usize },
    /// The payload is longer than the frame may carry (224 bytes when signed).
    #[error("payload of {len} bytes is over the {max} a frame may carry")]
    PayloadTooLong { len: usize, max: usize },
    /// A signed frame other than Hello, HelloRequest or HelloAck needs a session nonce.
    #[error("no session nonce yet: only Hello, HelloRequest and HelloAck can be signed")]
    NoSession,
}

/// A body split into its parts after the checks every receiver makes (SPEC.md §2 steps 3–6):
/// long enough, CRC, major version, length. Signed or not is read from the flags; the tag is
/// not checked here.
pub(crate) struct Parsed<'a> {
    pub header: Header,
    pub payload: &'a [u8],
    /// header | payload | crc: what the tag covers.
    pub signed: &'a [u8],
    pub tag: Option<&'a [u8]>,
}

pub(crate) fn parse_body(body: &[u8]) -> Result<Parsed<'_>, DecodeError> {
    if body.len() < HEADER_LEN + 4 {
        return Err(DecodeError::Truncated { len: body.len() });
    }
    // the flags are not yet covered by the CRC: a damaged SIGNED bit moves where the CRC is
    // looked for, and the CRC then fails
    let signed = body[3] & header_flags::SIGNED != 0;
    let (tag_len, max_payload) = if signed {
        (TAG_LEN, MAX_SIGNED_PAYLOAD)
    } else {
        (0, MAX_PAYLOAD)
    };
    if body.len() < HEADER_LEN + 4 + tag_len {
        return Err(DecodeError::Truncated { len: body.len() });
    }
    let (covered, tag) = body.split_at(body.len() - tag_len);
    let (data, crc_bytes) = covered.split_at(covered.len() - 4);
    let found = u32::from_le_bytes([crc_bytes[0], crc_bytes[1], crc_bytes[2], crc_bytes[3]]);
    let expected = CRC.checksum(data);
    if expected != found {
        return Err(DecodeError::Crc { expected, found });
    }
    let mut hb = [0u8; HEADER_LEN];
    hb.copy_from_slice(&data[..HEADER_LEN]);
    let header = Header::from_bytes(&hb);
    if header.major != PROTOCOL_MAJOR {
        return Err(DecodeError::Version {
            major: header.major,
            minor: header.minor,
        });
    }
    let payload = &data[HEADER_LEN..];
    // len > 240 (224 signed) is a discard rule of its own (SPEC.md §2), even with a matching CRC
    if payload.len() != header.len as usize || header.len as usize > max_payload {
        return Err(DecodeError::Length {
            declared: header.len,
            actual: payload.len(),
        });
    }
    Ok(Parsed {
        header,
        payload,
        signed: covered,
        tag: signed.then_some(tag),
    })
}

/// Decode one unsigned frame body (after COBS): header, payload, CRC. Shared by every
/// transport (serial and UDP carry COBS frames, CAN and HID carry bodies). A signed body is
/// refused with [`AuthError::Unexpected`]: a link with a key uses [`LinkAuth::verify`].
pub fn decode_body(body: &[u8]) -> Result<Frame, DecodeError> {
    let p = parse_body(body)?;
    if p.tag.is_some() {
        return Err(DecodeError::Auth(AuthError::Unexpected));
    }
    let message = Message::decode(p.header.id, p.header.seq, p.payload)?;
    Ok(Frame {
        header: p.header,
        message,
    })
}

/// Decode a body as a link with `auth` (or without a key, `None`) must.
pub fn decode_body_with(body: &[u8], auth: Option<&mut LinkAuth>) -> Result<Frame, DecodeError> {
    match auth {
        Some(a) => a.verify(body),
        None => decode_body(body),
    }
}

/// Header, payload and CRC with the given flags; the payload at most `max_payload`.
pub(crate) fn encode_body_with_flags(
    seq: u16,
    time_us: u64,
    message: &Message,
    flags: u8,
    max_payload: usize,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = message.encode(&mut payload);
    if n > max_payload {
        return Err(EncodeError::PayloadTooLong {
            len: n,
            max: max_payload,
        });
    }
    let total = HEADER_LEN + n + 4;
    if out.len() < total {
        return Err(EncodeError::BufferTooSmall { needed: total });
    }
    let header = Header {
        major: PROTOCOL_MAJOR,
        minor: PROTOCOL_MINOR,
        id: message.id(),
        flags,
        seq,
        len: n as u16,
        time_us,
    };
    out[..HEADER_LEN].copy_from_slice(&header.to_bytes());
    out[HEADER_LEN..HEADER_LEN + n].copy_from_slice(&payload[..n]);
    let crc = CRC.checksum(&out[..HEADER_LEN + n]);
    out[HEADER_LEN + n..total].copy_from_slice(&crc.to_le_bytes());
    Ok(total)
}

/// Write an unsigned frame body (header, payload, CRC) into `out`; returns its length.
pub fn encode_body(
    seq: u16,
    time_us: u64,
    message: &Message,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    encode_body_with_flags(seq, time_us, message, 0, MAX_PAYLOAD, out)
}

/// `COBS(body) 0x00` into `out`.
pub(crate) fn cobs_frame(body: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    let needed = cobs::max_encoding_length(body.len()) + 1;
    if out.len() < needed {
        return Err(EncodeError::BufferTooSmall { needed });
    }
    let k = cobs::encode(body, out);
    out[k] = 0;
    Ok(k + 1)
}

/// Encode a whole unsigned wire frame, `COBS(body) 0x00`, into `out`; returns its length
/// ([`MAX_FRAME`] always suffices).
pub fn encode(
    seq: u16,
    time_us: u64,
    message: &Message,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut body = [0u8; MAX_BODY];
    let n = encode_body(seq, time_us, message, &mut body)?;
    cobs_frame(&body[..n], out)
}

/// Counters a decoder keeps (the link supervisor reports them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecoderStats {
    pub frames: u64,
    pub errors: u64,
    pub crc_errors: u64,
    /// Frames refused by the authenticated mode (every [`DecodeError::Auth`]).
    pub auth_errors: u64,
    /// Bytes thrown away while looking for the next delimiter.
    pub discarded_bytes: u64,
}

/// Streaming decoder: feed it bytes as they arrive, in any split; each delimiter yields a
/// frame or an error, and decoding picks up again at the next frame. Without a key it
/// decodes unsigned frames (and refuses signed ones); with [`Decoder::set_auth`] it accepts
/// only frames that [`LinkAuth::verify`] accepts.
pub struct Decoder {
    raw: [u8; MAX_COBS],
    len: usize,
    overlong: bool,
    auth: Option<LinkAuth>,
    pub stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    pub const fn new() -> Self {
        Self {
            raw: [0; MAX_COBS],
            len: 0,
            overlong: false,
            auth: None,
            stats: DecoderStats {
                frames: 0,
                errors: 0,
                crc_errors: 0,
                auth_errors: 0,
                discarded_bytes: 0,
            },
        }
    }

    /// Authenticated mode on (`Some`) or off (`None`). The session nonce, the hello nonce and
    /// the replay guard live in the [`LinkAuth`]; change them through [`Decoder::auth_mut`].
    pub fn set_auth(&mut self, auth: Option<LinkAuth>) {
        self.auth = auth;
    }

    pub fn auth(&self) -> Option<&LinkAuth> {
        self.auth.as_ref()
    }

    pub fn auth_mut(&mut self) -> Option<&mut LinkAuth> {
        self.auth.as_mut()
    }

    /// Feed one byte. Returns `Some` at a delimiter that ends a non-empty frame.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame, DecodeError>> {
        if byte != 0 {
            if self.len < self.raw.len() {
                self.raw[self.len] = byte;
                self.len += 1;
            } else {
                self.overlong = true;
                self.stats.discarded_bytes += 1;
            }
            return None;
        }
        // a delimiter: empty frames (0x00 0x00) are idle fill and say nothing
        if self.len == 0 && !self.overlong {
            return None;
        }
        let result = if self.overlong {
            self.stats.discarded_bytes += self.len as u64;
            Err(DecodeError::Overlong)
        } else {
            let mut body = [0u8; MAX_COBS];
            match cobs::decode(&self.raw[..self.len], &mut body) {
                Ok(r) => decode_body_with(&body[..r.frame_size()], self.auth.as_mut()),
                Err(_) => Err(DecodeError::Cobs),
            }
        };
        self.len = 0;
        self.overlong = false;
        match &result {
            Ok(_) => self.stats.frames += 1,
            Err(e) => {
                self.stats.errors += 1;
                match e {
                    DecodeError::Crc { .. } => self.stats.crc_errors += 1,
                    DecodeError::Auth(_) => self.stats.auth_errors += 1,
                    _ => {}
                }
            }
        }
        Some(result)
    }

    /// Feed a slice; `each` is called for every frame or error it completes.
    pub fn push_slice(&mut self, bytes: &[u8], mut each: impl FnMut(Result<Frame, DecodeError>)) {
        for &b in bytes {
            if let Some(r) = self.push(b) {
                each(r);
            }
        }
    }

    /// Bytes of the frame in progress (not yet delimited).
    pub fn pending(&self) -> usize {
        self.len
    }
}

/// A recorded byte stream without timing (a raw `.bin` recording) cut after every delimiter,
/// piece `k` stamped at `k / rate_hz` s in µs (`rate_hz` 0 counts as 1). Each piece ends
/// with its 0x00 but the last, which holds what follows the last delimiter, if anything; an
/// empty stream has no pieces. A piece is a frame where the stream is intact; damage shows
/// when it is decoded. The pieces are slices of `bytes`, never copies. The simulator's
/// playback and the daemon's replay of raw recordings both cut with this.
pub fn delimited_pieces(bytes: &[u8], rate_hz: u32) -> impl Iterator<Item = (u64, &[u8])> + '_ {
    let rate = u64::from(rate_hz.max(1));
    bytes
        .split_inclusive(|&b| b == 0)
        .enumerate()
        .map(move |(k, piece)| (k as u64 * 1_000_000 / rate, piece))
}

/// Sequence numbers per direction: increments and wraps; gaps on receive are counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sequence {
    next: u16,
}

impl Sequence {
    pub fn next(&mut self) -> u16 {
        let s = self.next;
        self.next = self.next.wrapping_add(1);
        s
    }
}

/// How a received sequence number relates to the previous one (SPEC.md §3.1), from
/// d = (seq − prev) mod 65536.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeqStep {
    /// d = 1.
    InOrder,
    /// 2 ≤ d ≤ 32768: `missing` = d − 1 numbers never arrived (lost, or discarded as
    /// damaged); the receiver moves on to `seq`.
    Gap { missing: u16 },
    /// d = 0: the same number again.
    Duplicate,
    /// 32769 ≤ d ≤ 65535: an older frame (reordered or replayed); the receiver keeps `prev`.
    Older,
}

impl SeqStep {
    /// Whether the receiver's `prev` becomes `seq` (in order or after a gap).
    pub fn advances(self) -> bool {
        matches!(self, Self::InOrder | Self::Gap { .. })
    }
}

/// Classify `seq` against the previous accepted sequence number (SPEC.md §3.1).
pub fn sequence_step(prev: u16, seq: u16) -> SeqStep {
    match seq.wrapping_sub(prev) {
        0 => SeqStep::Duplicate,
        1 => SeqStep::InOrder,
        d @ 2..=0x8000 => SeqStep::Gap { missing: d - 1 },
        _ => SeqStep::Older,
    }
}

/// Frames missing between two received sequence numbers (0 for consecutive ones, wrap
/// included; a repeat or an older frame counts as 0 missing). [`sequence_step`] tells the
/// cases apart.
pub fn sequence_gap(previous: u16, current: u16) -> u16 {
    match sequence_step(previous, current) {
        SeqStep::Gap { missing } => missing,
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_parameters_match_the_spec() {
        assert_eq!(CRC.checksum(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn sequence_wrap_and_gaps() {
        let mut s = Sequence { next: 65534 };
        assert_eq!([s.next(), s.next(), s.next()], [65534, 65535, 0]);
        assert_eq!(sequence_gap(65535, 0), 0);
        assert_eq!(sequence_gap(65534, 1), 2);
        assert_eq!(sequence_gap(10, 10), 0);
        assert_eq!(sequence_gap(10, 9), 0);
        assert_eq!(sequence_step(0, 0x8000), SeqStep::Gap { missing: 0x7FFF });
        assert_eq!(sequence_step(0, 0x8001), SeqStep::Older);
        assert_eq!(sequence_step(0, 0xFFFF), SeqStep::Older);
        assert!(!SeqStep::Older.advances() && SeqStep::Gap { missing: 1 }.advances());
    }
}
