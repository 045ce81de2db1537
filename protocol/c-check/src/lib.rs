//! FFI to the C reference of the rig protocol (`protocol/c/`), for tests only: the C code is
//! held to the same golden vectors as the Rust codec and checked against it both ways.

use std::os::raw::c_int;

pub const EBP_MAX_FRAME: usize = 260 + 260 / 254 + 2;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Header {
    pub major: u8,
    pub minor: u8,
    pub id: u8,
    pub flags: u8,
    pub seq: u16,
    pub len: u16,
    pub time_us: u64,
}

/// `ebp_status`.
pub const OK: c_int = 0;
pub const ERR_COBS: c_int = 1;
pub const ERR_TRUNCATED: c_int = 2;
pub const ERR_CRC: c_int = 3;
pub const ERR_LENGTH: c_int = 4;
pub const ERR_VERSION: c_int = 5;
pub const ERR_OVERLONG: c_int = 6;

#[repr(C)]
pub struct Decoder {
    raw: [u8; EBP_MAX_FRAME],
    body: [u8; EBP_MAX_FRAME],
    len: usize,
    overlong: c_int,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RigSample {
    pub insertion_counts: i32,
    pub roll_counts: i32,
    pub knob_ud_counts: i32,
    pub knob_lr_counts: i32,
    pub buttons: u16,
    pub status: u16,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Contact {
    pub answers_seq: u16,
    pub flags: u8,
    pub depth_um: i32,
    pub normal_q15: [i16; 3],
    pub force_mn: u32,
}

unsafe extern "C" {
    pub fn ebp_crc32c(data: *const u8, len: usize) -> u32;
    pub fn ebp_encode_frame(
        id: u8,
        seq: u16,
        time_us: u64,
        payload: *const u8,
        len: u16,
        out: *mut u8,
        cap: usize,
    ) -> usize;
    pub fn ebp_decoder_init(d: *mut Decoder);
    pub fn ebp_decoder_push(
        d: *mut Decoder,
        byte: u8,
        st: *mut c_int,
        h: *mut Header,
        payload: *mut *const u8,
    ) -> c_int;
    pub fn ebp_pack_rig_sample(s: *const RigSample, out: *mut u8);
    pub fn ebp_unpack_rig_sample(p: *const u8, len: u16, s: *mut RigSample);
    pub fn ebp_pack_contact(c: *const Contact, out: *mut u8);
    pub fn ebp_unpack_contact(p: *const u8, len: u16, c: *mut Contact);
}

/// One decoded frame as the C decoder reports it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CResult {
    Ok(Header, Vec<u8>),
    Err(c_int),
}

/// Run bytes through the C streaming decoder.
pub fn c_decode_all(bytes: &[u8]) -> Vec<CResult> {
    let mut d: Box<Decoder> = Box::new(Decoder {
        raw: [0; EBP_MAX_FRAME],
        body: [0; EBP_MAX_FRAME],
        len: 0,
        overlong: 0,
    });
    unsafe { ebp_decoder_init(&mut *d) };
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

/// Encode a frame with the C reference.
pub fn c_encode(id: u8, seq: u16, time_us: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; EBP_MAX_FRAME + 8];
    let n = unsafe {
        ebp_encode_frame(
            id,
            seq,
            time_us,
            payload.as_ptr(),
            payload.len() as u16,
            out.as_mut_ptr(),
            out.len(),
        )
    };
    out.truncate(n);
    out
}
