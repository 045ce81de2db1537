//! Message payloads (SPEC.md §4): fixed layouts, little-endian. A payload shorter than its
//! 1.0 layout (an older minor) is read as if zero-filled; a longer one (a newer minor that
//! appended fields) is accepted and the extra bytes ignored.
//!
//! The message structs are `#[repr(C)]`: in memory they are the C reference's `ebp_hello`,
//! `ebp_hello_ack`, `ebp_rig_sample`, `ebp_contact`, `ebp_time_pong` and `ebp_error`
//! (`protocol/c/endobridge_protocol.h`), so its tests hand them to C as they are. The wire
//! layout is not the memory layout: the codec writes every field at its SPEC offset.

use crate::{DecodeError, MAX_PAYLOAD};

pub const ID_HELLO: u8 = 0x01;
pub const ID_HELLO_ACK: u8 = 0x02;
/// Host → device (1.1): "send me your Hello" (SPEC.md §4.8).
pub const ID_HELLO_REQUEST: u8 = 0x03;
pub const ID_RIG_SAMPLE: u8 = 0x10;
pub const ID_CONTACT: u8 = 0x20;
pub const ID_HEARTBEAT: u8 = 0x30;
pub const ID_TIME_PING: u8 = 0x40;
pub const ID_TIME_PONG: u8 = 0x41;
pub const ID_ERROR: u8 = 0x7F;

/// Capability bits of `Hello`.
pub mod caps {
    pub const SERIAL: u32 = 1 << 0;
    pub const CAN: u32 = 1 << 1;
    pub const HID: u32 = 1 << 2;
    pub const FORCE_FEEDBACK: u32 = 1 << 3;
    pub const BUTTONS: u32 = 1 << 4;
}

/// Button bits of `RigSample`.
pub mod buttons {
    pub const AIR: u16 = 1 << 0;
    pub const WATER: u16 = 1 << 1;
    pub const SUCTION: u16 = 1 << 2;
}

/// Status bits of `RigSample`. While any of [`status::INHIBITS_FORCE`] is set the host answers
/// with zero force and `FORCE_INHIBITED` (SPEC.md §4.3).
pub mod status {
    pub const ENCODER_FAULT: u16 = 1 << 0;
    pub const MOTOR_FAULT: u16 = 1 << 1;
    pub const EMERGENCY_STOP: u16 = 1 << 2;
    pub const HOMED: u16 = 1 << 3;
    /// Encoder fault (a wrong pose), motor fault, emergency stop.
    pub const INHIBITS_FORCE: u16 = ENCODER_FAULT | MOTOR_FAULT | EMERGENCY_STOP;
}

/// Flag bits of `Contact`.
pub mod contact_flags {
    pub const IN_CONTACT: u8 = 1 << 0;
    /// The host commands zero force on purpose (no handshake, stale link, a fault or
    /// emergency-stop status bit, the host stopping: SPEC.md §4.4).
    pub const FORCE_INHIBITED: u8 = 1 << 1;
}

/// Error codes of `Error`.
pub mod error_codes {
    pub const UNSUPPORTED_VERSION: u16 = 1;
    pub const UNKNOWN_MESSAGE: u16 = 2;
    pub const BAD_PAYLOAD: u16 = 3;
    pub const OTHER: u16 = 0xFFFF;
}

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Hello {
    pub device_id: u32,
    /// 0x00MMmmpp: major, minor, patch.
    pub firmware_version: u32,
    pub capabilities: u32,
    pub max_rate_hz: u16,
    /// 1.1, authenticated mode (SPEC.md §9.3): a value this device has not used before with
    /// its key; the HelloAck that answers is signed with it. 0 on an unsigned link.
    pub hello_nonce: u64,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct HelloAck {
    /// 0x00MMmmpp of the host *software* (informational: the protocol version is the
    /// header's major and minor).
    pub host_version: u32,
    pub accepted_capabilities: u32,
    pub sample_rate_hz: u16,
    /// 1.1: the host declares the link stale after this long without a valid frame (0 from a
    /// 1.0 host: not stated, assume 50 ms).
    pub stale_after_ms: u16,
    /// 1.1, authenticated mode (SPEC.md §9.3): the nonce every later frame of this session is
    /// signed with, both ways. 0 on an unsigned link.
    pub session_nonce: u64,
}

/// One reading of the rig, in raw encoder counts (SPEC.md §4.3 says why counts).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RigSample {
    pub insertion_counts: i32,
    pub roll_counts: i32,
    pub knob_ud_counts: i32,
    pub knob_lr_counts: i32,
    pub buttons: u16,
    pub status: u16,
}

/// The host's answer to a sample: what the motors should push.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Contact {
    /// Sequence number of the `RigSample` this answers (latency is measured on it).
    pub answers_seq: u16,
    pub flags: u8,
    /// Penetration depth in µm (0 when not in contact).
    pub depth_um: i32,
    /// Contact normal in the tip frame, Q15 (32767 = 1.0).
    pub normal_q15: [i16; 3],
    /// Commanded force in mN.
    pub force_mn: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Heartbeat {
    pub uptime_ms: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct TimePing {
    pub host_t0_us: u64,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct TimePong {
    pub host_t0_us: u64,
    pub device_rx_us: u64,
    pub device_tx_us: u64,
}

impl TimePong {
    /// Clock offset (device − host) and round trip, in µs, given the host's receive time
    /// (NTP's formulas: offset = ((t1 − t0) + (t2 − t3)) / 2 rounded toward zero, as C's
    /// integer division does; round trip = (t3 − t0) − (t2 − t1); SPEC.md §4.6).
    pub fn offset_and_round_trip(&self, host_t3_us: u64) -> (i64, i64) {
        let (t0, t1, t2, t3) = (
            self.host_t0_us as i128,
            self.device_rx_us as i128,
            self.device_tx_us as i128,
            host_t3_us as i128,
        );
        (
            (((t1 - t0) + (t2 - t3)) / 2) as i64,
            ((t3 - t0) - (t2 - t1)) as i64,
        )
    }
}

/// Longest error text.
pub const ERROR_TEXT_MAX: usize = 64;

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ErrorMsg {
    pub code: u16,
    pub len: u8,
    pub text: [u8; ERROR_TEXT_MAX],
}

impl ErrorMsg {
    /// An error with `text` cut to [`ERROR_TEXT_MAX`] bytes (at a character boundary).
    pub fn new(code: u16, text: &str) -> Self {
        let mut n = text.len().min(ERROR_TEXT_MAX);
        while !text.is_char_boundary(n) {
            n -= 1;
        }
        let mut t = [0u8; ERROR_TEXT_MAX];
        t[..n].copy_from_slice(&text.as_bytes()[..n]);
        Self {
            code,
            len: n as u8,
            text: t,
        }
    }
    pub fn text(&self) -> &str {
        core::str::from_utf8(&self.text[..self.len as usize]).unwrap_or("<not UTF-8>")
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    Hello(Hello),
    HelloAck(HelloAck),
    /// 1.1, host → device: answer with a Hello now (a host that restarted while the device
    /// kept streaming has no handshake).
    HelloRequest,
    RigSample(RigSample),
    Contact(Contact),
    Heartbeat(Heartbeat),
    TimePing(TimePing),
    TimePong(TimePong),
    Error(ErrorMsg),
}

/// Little-endian reads from a payload zero-filled to its 1.0 length.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.b.get(self.at + i).copied().unwrap_or(0);
        }
        self.at += N;
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
}

struct Writer<'a> {
    b: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.b[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
    }
}

impl Message {
    pub fn id(&self) -> u8 {
        match self {
            Self::Hello(_) => ID_HELLO,
            Self::HelloAck(_) => ID_HELLO_ACK,
            Self::HelloRequest => ID_HELLO_REQUEST,
            Self::RigSample(_) => ID_RIG_SAMPLE,
            Self::Contact(_) => ID_CONTACT,
            Self::Heartbeat(_) => ID_HEARTBEAT,
            Self::TimePing(_) => ID_TIME_PING,
            Self::TimePong(_) => ID_TIME_PONG,
            Self::Error(_) => ID_ERROR,
        }
    }

    /// Payload length in protocol 1.1, the lengths the encoder writes (an Error adds its
    /// text): 1.1 appended `hello_nonce` to Hello and `session_nonce` to HelloAck.
    pub fn len_v1_1(id: u8) -> Option<usize> {
        Some(match id {
            ID_HELLO => 24,
            ID_HELLO_ACK => 20,
            other => return Self::len_v1_0(other),
        })
    }

    /// Payload length in protocol 1.0 (HelloRequest, which 1.0 lacks: 0).
    pub fn len_v1_0(id: u8) -> Option<usize> {
        Some(match id {
            ID_HELLO => 16,
            ID_HELLO_ACK => 12,
            ID_HELLO_REQUEST => 0,
            ID_RIG_SAMPLE => 20,
            ID_CONTACT => 20,
            ID_HEARTBEAT => 4,
            ID_TIME_PING => 8,
            ID_TIME_PONG => 24,
            ID_ERROR => 4,
            _ => return None,
        })
    }

    /// Write the payload into `out` (at least [`MAX_PAYLOAD`] bytes); returns its length.
    pub fn encode(&self, out: &mut [u8; MAX_PAYLOAD]) -> usize {
        let mut w = Writer { b: out, at: 0 };
        match self {
            Self::Hello(m) => {
                w.put(&m.device_id.to_le_bytes());
                w.put(&m.firmware_version.to_le_bytes());
                w.put(&m.capabilities.to_le_bytes());
                w.put(&m.max_rate_hz.to_le_bytes());
                w.put(&[0, 0]);
                w.put(&m.hello_nonce.to_le_bytes());
            }
            Self::HelloAck(m) => {
                w.put(&m.host_version.to_le_bytes());
                w.put(&m.accepted_capabilities.to_le_bytes());
                w.put(&m.sample_rate_hz.to_le_bytes());
                w.put(&m.stale_after_ms.to_le_bytes());
                w.put(&m.session_nonce.to_le_bytes());
            }
            Self::HelloRequest => {}
            Self::RigSample(m) => {
                w.put(&m.insertion_counts.to_le_bytes());
                w.put(&m.roll_counts.to_le_bytes());
                w.put(&m.knob_ud_counts.to_le_bytes());
                w.put(&m.knob_lr_counts.to_le_bytes());
                w.put(&m.buttons.to_le_bytes());
                w.put(&m.status.to_le_bytes());
            }
            Self::Contact(m) => {
                w.put(&m.answers_seq.to_le_bytes());
                w.put(&[m.flags, 0]);
                w.put(&m.depth_um.to_le_bytes());
                for c in m.normal_q15 {
                    w.put(&c.to_le_bytes());
                }
                w.put(&[0, 0]);
                w.put(&m.force_mn.to_le_bytes());
            }
            Self::Heartbeat(m) => w.put(&m.uptime_ms.to_le_bytes()),
            Self::TimePing(m) => w.put(&m.host_t0_us.to_le_bytes()),
            Self::TimePong(m) => {
                w.put(&m.host_t0_us.to_le_bytes());
                w.put(&m.device_rx_us.to_le_bytes());
                w.put(&m.device_tx_us.to_le_bytes());
            }
            Self::Error(m) => {
                let n = (m.len as usize).min(ERROR_TEXT_MAX);
                w.put(&m.code.to_le_bytes());
                w.put(&[n as u8, 0]);
                w.put(&m.text[..n]);
            }
        }
        w.at
    }

    /// Read a payload of message `id` (short payloads zero-filled, long ones truncated).
    pub fn decode(id: u8, seq: u16, payload: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader { b: payload, at: 0 };
        Ok(match id {
            ID_HELLO => {
                let device_id = r.u32();
                let firmware_version = r.u32();
                let capabilities = r.u32();
                let max_rate_hz = r.u16();
                let _reserved = r.u16();
                Self::Hello(Hello {
                    device_id,
                    firmware_version,
                    capabilities,
                    max_rate_hz,
                    hello_nonce: r.u64(),
                })
            }
            ID_HELLO_ACK => Self::HelloAck(HelloAck {
                host_version: r.u32(),
                accepted_capabilities: r.u32(),
                sample_rate_hz: r.u16(),
                stale_after_ms: r.u16(),
                session_nonce: r.u64(),
            }),
            ID_HELLO_REQUEST => Self::HelloRequest,
            ID_RIG_SAMPLE => Self::RigSample(RigSample {
                insertion_counts: r.i32(),
                roll_counts: r.i32(),
                knob_ud_counts: r.i32(),
                knob_lr_counts: r.i32(),
                buttons: r.u16(),
                status: r.u16(),
            }),
            ID_CONTACT => {
                let answers_seq = r.u16();
                let flags = r.u8();
                let _ = r.u8();
                let depth_um = r.i32();
                let normal_q15 = [r.i16(), r.i16(), r.i16()];
                let _ = r.u16();
                let force_mn = r.u32();
                Self::Contact(Contact {
                    answers_seq,
                    flags,
                    depth_um,
                    normal_q15,
                    force_mn,
                })
            }
            ID_HEARTBEAT => Self::Heartbeat(Heartbeat { uptime_ms: r.u32() }),
            ID_TIME_PING => Self::TimePing(TimePing {
                host_t0_us: r.u64(),
            }),
            ID_TIME_PONG => Self::TimePong(TimePong {
                host_t0_us: r.u64(),
                device_rx_us: r.u64(),
                device_tx_us: r.u64(),
            }),
            ID_ERROR => {
                let code = r.u16();
                let len = r.u8();
                let _ = r.u8();
                if len as usize > ERROR_TEXT_MAX || 4 + len as usize > payload.len() {
                    return Err(DecodeError::BadPayload { id, seq });
                }
                let mut text = [0u8; ERROR_TEXT_MAX];
                text[..len as usize].copy_from_slice(&payload[4..4 + len as usize]);
                Self::Error(ErrorMsg { code, len, text })
            }
            _ => return Err(DecodeError::UnknownMessage { id, seq }),
        })
    }
}
