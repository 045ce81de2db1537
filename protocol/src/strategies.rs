//! proptest strategies for arbitrary protocol messages, one set for every property test that
//! needs them: this crate's own (`tests/props.rs`, `tests/auth_props.rs`) and the C reference's
//! (`c-check`). Test support only, behind the `strategies` feature, which is off by default: a
//! normal build of the codec pulls no proptest and stays `no_std`.
//!
//! Every field ranges over its whole type; an error's text is 0 to 80 characters of
//! `[a-z0-9 ]`, so that texts longer than [`ERROR_TEXT_MAX`] are cut.

extern crate std;

use crate::messages::*;
use proptest::prelude::*;
use std::vec::Vec;

/// Any [`Hello`].
pub fn hello() -> impl Strategy<Value = Hello> {
    (
        any::<u32>(),
        any::<u32>(),
        any::<u32>(),
        any::<u16>(),
        any::<u64>(),
    )
        .prop_map(|(a, b, c, d, n)| Hello {
            device_id: a,
            firmware_version: b,
            capabilities: c,
            max_rate_hz: d,
            hello_nonce: n,
        })
}

/// Any [`HelloAck`].
pub fn hello_ack() -> impl Strategy<Value = HelloAck> {
    (
        any::<u32>(),
        any::<u32>(),
        any::<u16>(),
        any::<u16>(),
        any::<u64>(),
    )
        .prop_map(|(a, b, c, d, n)| HelloAck {
            host_version: a,
            accepted_capabilities: b,
            sample_rate_hz: c,
            stale_after_ms: d,
            session_nonce: n,
        })
}

/// Any [`RigSample`].
pub fn rig_sample() -> impl Strategy<Value = RigSample> {
    (any::<[i32; 4]>(), any::<u16>(), any::<u16>()).prop_map(|(c, b, s)| RigSample {
        insertion_counts: c[0],
        roll_counts: c[1],
        knob_ud_counts: c[2],
        knob_lr_counts: c[3],
        buttons: b,
        status: s,
    })
}

/// Any [`Contact`].
pub fn contact() -> impl Strategy<Value = Contact> {
    (
        any::<u16>(),
        any::<u8>(),
        any::<i32>(),
        any::<[i16; 3]>(),
        any::<u32>(),
    )
        .prop_map(|(a, f, d, n, m)| Contact {
            answers_seq: a,
            flags: f,
            depth_um: d,
            normal_q15: n,
            force_mn: m,
        })
}

/// Any [`Heartbeat`].
pub fn heartbeat() -> impl Strategy<Value = Heartbeat> {
    any::<u32>().prop_map(|u| Heartbeat { uptime_ms: u })
}

/// Any [`TimePing`].
pub fn time_ping() -> impl Strategy<Value = TimePing> {
    any::<u64>().prop_map(|t| TimePing { host_t0_us: t })
}

/// Any [`TimePong`].
pub fn time_pong() -> impl Strategy<Value = TimePong> {
    any::<[u64; 3]>().prop_map(|t| TimePong {
        host_t0_us: t[0],
        device_rx_us: t[1],
        device_tx_us: t[2],
    })
}

/// An [`ErrorMsg`] of any code, its text built from up to 80 characters (cut to
/// [`ERROR_TEXT_MAX`] by [`ErrorMsg::new`]).
pub fn error_msg() -> impl Strategy<Value = ErrorMsg> {
    (any::<u16>(), "[a-z0-9 ]{0,80}").prop_map(|(c, t)| ErrorMsg::new(c, &t))
}

/// Any [`Message`] of protocol 1.1, every kind equally likely.
// The order of the kinds is part of what a seed in a `*.proptest-regressions` file replays:
// keep it.
pub fn message() -> impl Strategy<Value = Message> {
    prop_oneof![
        hello().prop_map(Message::Hello),
        hello_ack().prop_map(Message::HelloAck),
        Just(Message::HelloRequest),
        rig_sample().prop_map(Message::RigSample),
        contact().prop_map(Message::Contact),
        heartbeat().prop_map(Message::Heartbeat),
        time_ping().prop_map(Message::TimePing),
        time_pong().prop_map(Message::TimePong),
        error_msg().prop_map(Message::Error),
    ]
}

/// Everything a fresh [`crate::Decoder`] (checking `auth`, where given) makes of `bytes`, in
/// order: what the property tests compare.
pub fn decode_all(
    auth: Option<crate::auth::LinkAuth>,
    bytes: &[u8],
) -> Vec<Result<crate::Frame, crate::DecodeError>> {
    let mut d = crate::Decoder::new();
    d.set_auth(auth);
    let mut out = Vec::new();
    d.push_slice(bytes, |r| out.push(r));
    out
}
