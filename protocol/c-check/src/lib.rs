//! FFI to the C reference of the rig protocol (`protocol/c/`), for tests only: the C code is
//! held to the same golden vectors as the Rust codec and checked against it both ways. The
//! `#[repr(C)]` types (the protocol crate's messages, and the decoder's and signer's state
//! here) are laid out as `endobridge_protocol.h`'s.

use std::os::raw::c_int;

/// `EBP_MAX_COBS`: most COBS bytes between two delimiters.
pub const EBP_MAX_COBS: usize = 262;
/// `EBP_MAX_FRAME`: the largest wire frame, delimiter included.
pub const EBP_MAX_FRAME: usize = EBP_MAX_COBS + 1;
pub const EBP_ERROR_TEXT_MAX: usize = endobridge_protocol::ERROR_TEXT_MAX;

/// The frame header and the messages are the protocol crate's own types: they are
/// `#[repr(C)]`, laid out as `ebp_header`, `ebp_hello` and the rest.
pub use endobridge_protocol::{Contact, ErrorMsg, Header, Hello, HelloAck, RigSample, TimePong};

/// `ebp_status`.
pub const OK: c_int = 0;
pub const ERR_COBS: c_int = 1;
pub const ERR_TRUNCATED: c_int = 2;
pub const ERR_CRC: c_int = 3;
pub const ERR_LENGTH: c_int = 4;
pub const ERR_VERSION: c_int = 5;
pub const ERR_OVERLONG: c_int = 6;
pub const ERR_BAD_PAYLOAD: c_int = 7;
pub const ERR_AUTH: c_int = 8;
pub const ERR_AUTH_UNEXPECTED: c_int = 9;
pub const ERR_REPLAY: c_int = 10;

/// `ebp_side`.
pub const SIDE_HOST: c_int = 0;
pub const SIDE_DEVICE: c_int = 1;

/// `ebp_auth`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Auth {
    pub key: [u8; 32],
    pub side: c_int,
    pub has_session: c_int,
    pub session_nonce: u64,
    pub hello_nonce: u64,
    pub has_last: c_int,
    pub last_time_us: u64,
}

impl Auth {
    /// A C `ebp_auth` for `side` with `key`, a session when given, and `hello_nonce`.
    pub fn new(key: &[u8; 32], side: c_int, session: Option<u64>, hello_nonce: u64) -> Self {
        let mut a = Auth::default();
        unsafe {
            ebp_auth_init(&mut a, key.as_ptr(), side);
            if let Some(n) = session {
                ebp_auth_start_session(&mut a, n);
            }
        }
        a.hello_nonce = hello_nonce;
        a
    }
}

/// `ebp_seq_step`.
pub const SEQ_IN_ORDER: c_int = 0;
pub const SEQ_GAP: c_int = 1;
pub const SEQ_DUPLICATE: c_int = 2;
pub const SEQ_OLDER: c_int = 3;

#[repr(C)]
pub struct Decoder {
    raw: [u8; EBP_MAX_COBS],
    body: [u8; EBP_MAX_COBS],
    len: usize,
    overlong: c_int,
    auth: *mut Auth,
}

unsafe extern "C" {
    pub fn ebp_crc32c(data: *const u8, len: usize) -> u32;
    pub fn ebp_cobs_encode(input: *const u8, len: usize, out: *mut u8) -> usize;
    pub fn ebp_cobs_decode(
        input: *const u8,
        len: usize,
        out: *mut u8,
        cap: usize,
        out_len: *mut usize,
    ) -> c_int;
    pub fn ebp_encode_frame(
        id: u8,
        seq: u16,
        time_us: u64,
        payload: *const u8,
        len: u16,
        out: *mut u8,
        cap: usize,
    ) -> usize;
    pub fn ebp_decode_body(
        body: *const u8,
        len: usize,
        h: *mut Header,
        payload: *mut *const u8,
    ) -> c_int;
    pub fn ebp_known_id(id: u8) -> c_int;
    pub fn ebp_sha256(data: *const u8, len: usize, out: *mut u8);
    pub fn ebp_hmac_sha256(
        key: *const u8,
        key_len: usize,
        data: *const u8,
        len: usize,
        out: *mut u8,
    );
    pub fn ebp_tag(key: *const u8, nonce: u64, covered: *const u8, len: usize, out: *mut u8);
    pub fn ebp_auth_init(a: *mut Auth, key: *const u8, side: c_int);
    pub fn ebp_auth_start_session(a: *mut Auth, session_nonce: u64);
    pub fn ebp_nonce_for(a: *const Auth, id: u8, nonce: *mut u64) -> c_int;
    pub fn ebp_encode_frame_signed(
        a: *const Auth,
        id: u8,
        seq: u16,
        time_us: u64,
        payload: *const u8,
        len: u16,
        out: *mut u8,
        cap: usize,
    ) -> usize;
    pub fn ebp_verify_body(
        a: *mut Auth,
        body: *const u8,
        len: usize,
        h: *mut Header,
        payload: *mut *const u8,
    ) -> c_int;
    pub fn ebp_decoder_set_auth(d: *mut Decoder, auth: *mut Auth);
    pub fn ebp_decoder_init(d: *mut Decoder);
    pub fn ebp_decoder_push(
        d: *mut Decoder,
        byte: u8,
        st: *mut c_int,
        h: *mut Header,
        payload: *mut *const u8,
    ) -> c_int;
    pub fn ebp_sequence_step(prev: u16, seq: u16, missing: *mut u16) -> c_int;
    pub fn ebp_time_offset(t0: u64, t1: u64, t2: u64, t3: u64, offset: *mut i64, rtt: *mut i64);
    pub fn ebp_pack_hello(m: *const Hello, out: *mut u8);
    pub fn ebp_unpack_hello(p: *const u8, len: u16, m: *mut Hello);
    pub fn ebp_pack_hello_ack(m: *const HelloAck, out: *mut u8);
    pub fn ebp_unpack_hello_ack(p: *const u8, len: u16, m: *mut HelloAck);
    pub fn ebp_pack_rig_sample(s: *const RigSample, out: *mut u8);
    pub fn ebp_unpack_rig_sample(p: *const u8, len: u16, s: *mut RigSample);
    pub fn ebp_pack_contact(c: *const Contact, out: *mut u8);
    pub fn ebp_unpack_contact(p: *const u8, len: u16, c: *mut Contact);
    pub fn ebp_pack_heartbeat(uptime_ms: u32, out: *mut u8);
    pub fn ebp_unpack_heartbeat(p: *const u8, len: u16) -> u32;
    pub fn ebp_pack_time_ping(host_t0_us: u64, out: *mut u8);
    pub fn ebp_unpack_time_ping(p: *const u8, len: u16) -> u64;
    pub fn ebp_pack_time_pong(m: *const TimePong, out: *mut u8);
    pub fn ebp_unpack_time_pong(p: *const u8, len: u16, m: *mut TimePong);
    pub fn ebp_pack_error(m: *const ErrorMsg, out: *mut u8) -> u16;
    pub fn ebp_unpack_error(p: *const u8, len: u16, m: *mut ErrorMsg) -> c_int;
}

/// One decoded frame as the C decoder reports it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CResult {
    Ok(Header, Vec<u8>),
    Err(c_int),
}

fn new_decoder() -> Box<Decoder> {
    let mut d = Box::new(Decoder {
        raw: [0; EBP_MAX_COBS],
        body: [0; EBP_MAX_COBS],
        len: 0,
        overlong: 0,
        auth: std::ptr::null_mut(),
    });
    unsafe { ebp_decoder_init(&mut *d) };
    d
}

/// Run bytes through the C streaming decoder.
pub fn c_decode_all(bytes: &[u8]) -> Vec<CResult> {
    c_decode_all_with(None, bytes)
}

/// Run bytes through the C streaming decoder of a link with `auth` (or without a key).
pub fn c_decode_all_with(auth: Option<&mut Auth>, bytes: &[u8]) -> Vec<CResult> {
    let mut d = new_decoder();
    if let Some(a) = auth {
        unsafe { ebp_decoder_set_auth(&mut *d, a) };
    }
    let mut out = Vec::new();
    for &b in bytes {
        let (mut st, mut h, mut p) = (0, Header::default(), std::ptr::null());
        if unsafe { ebp_decoder_push(&mut *d, b, &mut st, &mut h, &mut p) } == 1 {
            out.push(if st == OK {
                CResult::Ok(
                    h,
                    unsafe { std::slice::from_raw_parts(p, h.len as usize) }.to_vec(),
                )
            } else {
                CResult::Err(st)
            });
        }
    }
    out
}

/// Check one frame body with the C reference.
pub fn c_decode_body(body: &[u8]) -> CResult {
    let (mut h, mut p) = (Header::default(), std::ptr::null());
    let st = unsafe { ebp_decode_body(body.as_ptr(), body.len(), &mut h, &mut p) };
    if st == OK {
        CResult::Ok(
            h,
            unsafe { std::slice::from_raw_parts(p, h.len as usize) }.to_vec(),
        )
    } else {
        CResult::Err(st)
    }
}

/// Encode a frame with the C reference (empty when C refuses).
pub fn c_encode(id: u8, seq: u16, time_us: u64, payload: &[u8]) -> Vec<u8> {
    c_encode_with(None, id, seq, time_us, payload)
}

/// Encode a signed frame with the C reference from `auth`'s side (empty when C refuses).
pub fn c_encode_signed(auth: &Auth, id: u8, seq: u16, time_us: u64, payload: &[u8]) -> Vec<u8> {
    c_encode_with(Some(auth), id, seq, time_us, payload)
}

/// `ebp_encode_frame_signed` with an `auth`, else `ebp_encode_frame`.
fn c_encode_with(auth: Option<&Auth>, id: u8, seq: u16, time_us: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; EBP_MAX_FRAME];
    let (p, len, o, cap) = (
        payload.as_ptr(),
        payload.len() as u16,
        out.as_mut_ptr(),
        out.len(),
    );
    let n = unsafe {
        match auth {
            Some(a) => ebp_encode_frame_signed(a, id, seq, time_us, p, len, o, cap),
            None => ebp_encode_frame(id, seq, time_us, p, len, o, cap),
        }
    };
    out.truncate(n);
    out
}

/// COBS with the C reference.
pub fn c_cobs_encode(raw: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; raw.len() + raw.len().div_ceil(254) + 1];
    let n = unsafe { ebp_cobs_encode(raw.as_ptr(), raw.len(), out.as_mut_ptr()) };
    out.truncate(n);
    out
}

/// COBS decoding with the C reference (`None` for invalid COBS).
pub fn c_cobs_decode(enc: &[u8]) -> Option<Vec<u8>> {
    let mut out = vec![0u8; enc.len()];
    let mut n = 0;
    let r =
        unsafe { ebp_cobs_decode(enc.as_ptr(), enc.len(), out.as_mut_ptr(), out.len(), &mut n) };
    (r == 0).then(|| {
        out.truncate(n);
        out
    })
}

/// The payload of a message as the C reference packs it, from the Rust message (the test's
/// way of asking "what would the firmware write for this?").
pub fn c_pack(m: &endobridge_protocol::Message) -> Vec<u8> {
    use endobridge_protocol::Message as M;
    let mut out = vec![0u8; 4 + EBP_ERROR_TEXT_MAX];
    let o = out.as_mut_ptr();
    let n = unsafe {
        match m {
            M::Hello(h) => {
                ebp_pack_hello(h, o);
                24
            }
            M::HelloAck(a) => {
                ebp_pack_hello_ack(a, o);
                20
            }
            M::HelloRequest => 0,
            M::RigSample(s) => {
                ebp_pack_rig_sample(s, o);
                20
            }
            M::Contact(k) => {
                ebp_pack_contact(k, o);
                20
            }
            M::Heartbeat(h) => {
                ebp_pack_heartbeat(h.uptime_ms, o);
                4
            }
            M::TimePing(t) => {
                ebp_pack_time_ping(t.host_t0_us, o);
                8
            }
            M::TimePong(t) => {
                ebp_pack_time_pong(t, o);
                24
            }
            M::Error(e) => ebp_pack_error(e, o) as usize,
        }
    };
    out.truncate(n);
    out
}

/// Read a payload with the C reference into the Rust message type (`None` for an id C does
/// not know, or a payload C refuses).
pub fn c_unpack(id: u8, p: &[u8]) -> Option<endobridge_protocol::Message> {
    use endobridge_protocol as ebp;
    let len = p.len() as u16;
    let ptr = p.as_ptr();
    if unsafe { ebp_known_id(id) } == 0 {
        return None;
    }
    // each message as C fills it, in the protocol crate's own (repr(C)) type
    fn filled<T: Default>(f: impl FnOnce(&mut T)) -> T {
        let mut m = T::default();
        f(&mut m);
        m
    }
    Some(unsafe {
        match id {
            ebp::ID_HELLO => ebp::Message::Hello(filled(|m| ebp_unpack_hello(ptr, len, m))),
            ebp::ID_HELLO_ACK => {
                ebp::Message::HelloAck(filled(|m| ebp_unpack_hello_ack(ptr, len, m)))
            }
            ebp::ID_HELLO_REQUEST => ebp::Message::HelloRequest,
            ebp::ID_RIG_SAMPLE => {
                ebp::Message::RigSample(filled(|m| ebp_unpack_rig_sample(ptr, len, m)))
            }
            ebp::ID_CONTACT => ebp::Message::Contact(filled(|m| ebp_unpack_contact(ptr, len, m))),
            ebp::ID_HEARTBEAT => ebp::Message::Heartbeat(ebp::Heartbeat {
                uptime_ms: ebp_unpack_heartbeat(ptr, len),
            }),
            ebp::ID_TIME_PING => ebp::Message::TimePing(ebp::TimePing {
                host_t0_us: ebp_unpack_time_ping(ptr, len),
            }),
            ebp::ID_TIME_PONG => {
                ebp::Message::TimePong(filled(|m| ebp_unpack_time_pong(ptr, len, m)))
            }
            ebp::ID_ERROR => {
                let mut e = ebp::ErrorMsg::new(0, "");
                if ebp_unpack_error(ptr, len, &mut e) != OK {
                    return None;
                }
                ebp::Message::Error(e)
            }
            _ => return None,
        }
    })
}
