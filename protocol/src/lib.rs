//! endobridge-protocol: the wire protocol between the rig and the daemon (`no_std`, no
//! allocation). The specification, codec, golden vectors and C reference arrive with the
//! rig-link issue; this crate is the empty skeleton that the workspace builds today.
#![no_std]

/// Protocol major version this crate will speak.
pub const PROTOCOL_MAJOR: u8 = 1;
