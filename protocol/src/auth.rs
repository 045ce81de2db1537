//! The optional authenticated mode of SPEC.md §9, for links on a network: a shared 32-byte
//! key, a 16-byte tag (truncated HMAC-SHA256) on every frame, a per-handshake nonce and a
//! strictly increasing `time_us` against replay. Pure: it signs and checks bytes; the link
//! supervisor decides when a session starts (it picks the nonce, or reads it from HelloAck).
//!
//! In the data flow it sits inside the codec: [`crate::Decoder`] and
//! [`crate::can::Reassembler`] given a [`LinkAuth`] refuse every frame that is unsigned,
//! forged, reflected or replayed before it can reach the haptic path, and
//! [`LinkAuth::encode`] signs what the link sends back.

use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::{DecodeError, EncodeError, Frame, Message, header_flags, messages, parse_body};

/// Bytes of the tag that ends a signed body.
pub const TAG_LEN: usize = 16;
/// Largest payload of a signed frame: the tag takes 16 of the 240 so that the wire limit
/// stays 263 bytes.
pub const MAX_SIGNED_PAYLOAD: usize = crate::MAX_PAYLOAD - TAG_LEN;

/// The 32-byte key both ends are configured with (key files hold 64 hex digits). Its
/// `Debug` does not print it.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

/// Why a key could not be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("a signing key is 64 hex digits, found {found} characters")]
    Length { found: usize },
    #[error("character {at} of the signing key is not a hex digit")]
    NotHex { at: usize },
}

impl SigningKey {
    pub const fn from_bytes(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    /// 64 hex digits, either case; surrounding whitespace (a key file's newline) is ignored.
    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        let t = text.trim();
        if t.len() != 64 {
            return Err(KeyError::Length {
                found: t.chars().count(),
            });
        }
        let mut k = [0u8; 32];
        let digit = |i: usize| -> Result<u8, KeyError> {
            let c = t.as_bytes()[i];
            (c as char)
                .to_digit(16)
                .map(|d| d as u8)
                .ok_or(KeyError::NotHex { at: i })
        };
        for (i, byte) in k.iter_mut().enumerate() {
            *byte = (digit(2 * i)? << 4) | digit(2 * i + 1)?;
        }
        Ok(Self(k))
    }

    pub fn as_bytes(&self) -> &[u8; 32] {
        &self.0
    }
}

impl core::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

/// Which end of the link: the host sets `FROM_HOST` in the flags of what it signs, so that a
/// frame reflected back to its sender is refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Host,
    Device,
}

/// Why a frame failed authentication (all of them: discard, count, move no motor).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AuthError {
    /// An unsigned frame on a link configured with a key.
    #[error("unsigned frame on an authenticated link")]
    Unsigned,
    /// The tag does not match (forged, damaged past its CRC, another key or another nonce).
    #[error("authentication tag does not match")]
    BadTag,
    /// A signed frame on a link without a key.
    #[error("signed frame on a link without a key")]
    Unexpected,
    /// A frame that needs the session nonce before there is a session.
    #[error("signed frame before the handshake gave a session nonce")]
    NoSession,
    /// A frame whose FROM_HOST bit says it came from this side: reflected back.
    #[error("frame signed by this side came back (reflected)")]
    Reflected,
    /// A valid tag, but `time_us` is not after the last accepted frame's: a replay.
    #[error("replayed frame: time {time_us} µs is not after {last_us} µs")]
    Replay { time_us: u64, last_us: u64 },
}

type HmacSha256 = Hmac<Sha256>;

fn mac(key: &SigningKey, nonce: u64, signed: &[u8]) -> HmacSha256 {
    // HMAC takes keys of any length: new_from_slice cannot fail
    let mut m = match HmacSha256::new_from_slice(key.as_bytes()) {
        Ok(m) => m,
        Err(_) => unreachable!("HMAC accepts any key length"),
    };
    m.update(&nonce.to_le_bytes());
    m.update(signed);
    m
}

/// The tag of a signed body: the first 16 bytes of
/// HMAC-SHA256(key, nonce_u64_le ‖ header ‖ payload ‖ crc32c).
pub fn tag(key: &SigningKey, nonce: u64, header_payload_crc: &[u8]) -> [u8; TAG_LEN] {
    let full = mac(key, nonce, header_payload_crc).finalize().into_bytes();
    let mut t = [0u8; TAG_LEN];
    t.copy_from_slice(&full[..TAG_LEN]);
    t
}

/// The nonce a frame of message `id` is signed with (SPEC.md §9.3): 0 for Hello and
/// HelloRequest, the device's `hello_nonce` for HelloAck, the session nonce for every other
/// message (`None` before there is a session).
pub fn nonce_for(id: u8, session_nonce: Option<u64>, hello_nonce: u64) -> Option<u64> {
    match id {
        messages::ID_HELLO | messages::ID_HELLO_REQUEST => Some(0),
        messages::ID_HELLO_ACK => Some(hello_nonce),
        _ => session_nonce,
    }
}

/// Write a signed frame body (header with SIGNED, payload, CRC, tag) into `out`.
pub fn encode_body_signed(
    seq: u16,
    time_us: u64,
    message: &Message,
    key: &SigningKey,
    nonce: u64,
    from: Side,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let flags = header_flags::SIGNED
        | match from {
            Side::Host => header_flags::FROM_HOST,
            Side::Device => 0,
        };
    let n = crate::encode_body_with_flags(seq, time_us, message, flags, MAX_SIGNED_PAYLOAD, out)?;
    if out.len() < n + TAG_LEN {
        return Err(EncodeError::BufferTooSmall {
            needed: n + TAG_LEN,
        });
    }
    let t = tag(key, nonce, &out[..n]);
    out[n..n + TAG_LEN].copy_from_slice(&t);
    Ok(n + TAG_LEN)
}

/// Encode a whole signed wire frame, `COBS(body) 0x00`, into `out` ([`crate::MAX_FRAME`]
/// always suffices).
pub fn encode_signed(
    seq: u16,
    time_us: u64,
    message: &Message,
    key: &SigningKey,
    nonce: u64,
    from: Side,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut body = [0u8; crate::MAX_BODY];
    let n = encode_body_signed(seq, time_us, message, key, nonce, from, &mut body)?;
    crate::cobs_frame(&body[..n], out)
}

/// Check a signed body's tag with `nonce` and decode it. Refuses an unsigned body
/// ([`AuthError::Unsigned`]). Checks neither the direction nor replay: [`LinkAuth::verify`]
/// does the whole of SPEC.md §9.4.
pub fn decode_body_signed(body: &[u8], key: &SigningKey, nonce: u64) -> Result<Frame, DecodeError> {
    let p = parse_body(body)?;
    let Some(t) = p.tag else {
        return Err(DecodeError::Auth(AuthError::Unsigned));
    };
    if mac(key, nonce, p.signed).verify_truncated_left(t).is_err() {
        return Err(DecodeError::Auth(AuthError::BadTag));
    }
    let message = Message::decode(p.header.id, p.header.seq, p.payload)?;
    Ok(Frame {
        header: p.header,
        message,
    })
}

/// Replay protection within a session (SPEC.md §9.4): a frame is accepted only if its
/// `time_us` is greater than the last accepted one's from that sender.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplayGuard {
    last_us: Option<u64>,
}

impl ReplayGuard {
    pub const fn new() -> Self {
        Self { last_us: None }
    }

    /// Accept `time_us` (and remember it) if it is after the last accepted one.
    pub fn check(&mut self, time_us: u64) -> Result<(), AuthError> {
        match self.last_us {
            Some(last_us) if time_us <= last_us => Err(AuthError::Replay { time_us, last_us }),
            _ => {
                self.last_us = Some(time_us);
                Ok(())
            }
        }
    }

    /// A new session: any time is accepted next.
    pub fn reset(&mut self) {
        self.last_us = None;
    }

    pub fn last_us(&self) -> Option<u64> {
        self.last_us
    }
}

/// One end's authentication state for one link: the key, which side this is, the session
/// nonce (from the HelloAck this host sent or this device accepted), the device's current
/// `hello_nonce`, and the replay guard for what the other side sends.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LinkAuth {
    key: SigningKey,
    side: Side,
    session_nonce: Option<u64>,
    hello_nonce: u64,
    guard: ReplayGuard,
}

impl LinkAuth {
    /// No session yet: only Hello, HelloRequest and (on a device, with its `hello_nonce`)
    /// HelloAck can be verified.
    pub fn new(key: SigningKey, side: Side) -> Self {
        Self {
            key,
            side,
            session_nonce: None,
            hello_nonce: 0,
            guard: ReplayGuard::new(),
        }
    }

    /// A new session with `nonce` (host: the one it sends in HelloAck; device: the one it
    /// accepted): the replay guard starts over.
    pub fn start_session(&mut self, nonce: u64) {
        self.session_nonce = Some(nonce);
        self.guard.reset();
    }

    /// Forget the session (disconnect): only handshake frames verify until the next one.
    pub fn end_session(&mut self) {
        self.session_nonce = None;
        self.guard.reset();
    }

    /// The `hello_nonce` a HelloAck is checked (device) or signed (host) with: on a device its
    /// own latest Hello's, on a host the one of the Hello it answers.
    pub fn set_hello_nonce(&mut self, nonce: u64) {
        self.hello_nonce = nonce;
    }

    pub fn session_nonce(&self) -> Option<u64> {
        self.session_nonce
    }

    pub fn hello_nonce(&self) -> u64 {
        self.hello_nonce
    }

    pub fn side(&self) -> Side {
        self.side
    }

    pub fn key(&self) -> &SigningKey {
        &self.key
    }

    /// The last accepted `time_us` of the other side in this session.
    pub fn last_time_us(&self) -> Option<u64> {
        self.guard.last_us()
    }

    /// The whole receive check of SPEC.md §9.4 on one body: framing and CRC as unsigned
    /// (§2), then signed, not reflected, the tag with the nonce its id calls for, and for
    /// session frames a `time_us` after the last accepted one.
    pub fn verify(&mut self, body: &[u8]) -> Result<Frame, DecodeError> {
        let p = parse_body(body)?;
        let auth = |e| Err(DecodeError::Auth(e));
        let Some(t) = p.tag else {
            return auth(AuthError::Unsigned);
        };
        let from_host = p.header.flags & header_flags::FROM_HOST != 0;
        if from_host == (self.side == Side::Host) {
            return auth(AuthError::Reflected);
        }
        let Some(nonce) = nonce_for(p.header.id, self.session_nonce, self.hello_nonce) else {
            return auth(AuthError::NoSession);
        };
        if mac(&self.key, nonce, p.signed)
            .verify_truncated_left(t)
            .is_err()
        {
            return auth(AuthError::BadTag);
        }
        // handshake frames are not time-checked: replaying one can only start a handshake
        // (a HelloAck is bound to its Hello's nonce instead)
        if !is_handshake(p.header.id) {
            self.guard
                .check(p.header.time_us)
                .map_err(DecodeError::Auth)?;
        }
        let message = Message::decode(p.header.id, p.header.seq, p.payload)?;
        Ok(Frame {
            header: p.header,
            message,
        })
    }

    /// Sign and encode a whole wire frame from this side, with the nonce its id calls for.
    pub fn encode(
        &self,
        seq: u16,
        time_us: u64,
        message: &Message,
        out: &mut [u8],
    ) -> Result<usize, EncodeError> {
        let nonce = nonce_for(message.id(), self.session_nonce, self.hello_nonce)
            .ok_or(EncodeError::NoSession)?;
        encode_signed(seq, time_us, message, &self.key, nonce, self.side, out)
    }
}

fn is_handshake(id: u8) -> bool {
    matches!(
        id,
        messages::ID_HELLO | messages::ID_HELLO_REQUEST | messages::ID_HELLO_ACK
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hmac_sha256_matches_rfc_4231_case_2() {
        // key "Jefe", data "what do ya want for nothing?"
        let mut m = match HmacSha256::new_from_slice(b"Jefe") {
            Ok(m) => m,
            Err(_) => unreachable!(),
        };
        m.update(b"what do ya want for nothing?");
        let out = m.finalize().into_bytes();
        assert_eq!(out[..8], [0x5b, 0xdc, 0xc1, 0x46, 0xbf, 0x60, 0x75, 0x4e]);
    }

    #[test]
    fn keys_parse_from_hex_and_do_not_print() {
        let hex = "000102030405060708090a0b0c0d0e0f101112131415161718191A1B1C1D1E1F\n";
        let k = SigningKey::from_hex(hex).unwrap();
        assert_eq!(k.as_bytes()[31], 0x1f);
        assert_eq!(
            SigningKey::from_hex("abc"),
            Err(KeyError::Length { found: 3 })
        );
        let mut bad = [0u8; 64];
        bad.copy_from_slice(hex.trim().as_bytes());
        bad[10] = b'g';
        let bad = core::str::from_utf8(&bad).unwrap();
        assert_eq!(SigningKey::from_hex(bad), Err(KeyError::NotHex { at: 10 }));
        let mut s = alloc_free_string();
        use core::fmt::Write;
        write!(s, "{k:?}").unwrap();
        assert_eq!(s.as_str(), "SigningKey(<redacted>)");
    }

    /// A tiny fixed buffer for formatting in no_std tests.
    struct Buf([u8; 64], usize);
    impl core::fmt::Write for Buf {
        fn write_str(&mut self, s: &str) -> core::fmt::Result {
            let b = s.as_bytes();
            self.0
                .get_mut(self.1..self.1 + b.len())
                .ok_or(core::fmt::Error)?
                .copy_from_slice(b);
            self.1 += b.len();
            Ok(())
        }
    }
    impl Buf {
        fn as_str(&self) -> &str {
            core::str::from_utf8(&self.0[..self.1]).unwrap_or("")
        }
    }
    fn alloc_free_string() -> Buf {
        Buf([0; 64], 0)
    }

    #[test]
    fn replay_guard_wants_time_to_increase() {
        let mut g = ReplayGuard::new();
        assert_eq!(g.check(5), Ok(()));
        assert_eq!(
            g.check(5),
            Err(AuthError::Replay {
                time_us: 5,
                last_us: 5
            })
        );
        assert_eq!(
            g.check(4),
            Err(AuthError::Replay {
                time_us: 4,
                last_us: 5
            })
        );
        assert_eq!(g.check(6), Ok(()));
        g.reset();
        assert_eq!(g.check(1), Ok(()));
    }
}
