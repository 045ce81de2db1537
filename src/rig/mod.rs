//! IO edge between the cabinet's electronics and the pure core: transports behind one trait
//! ([`transport`]), link supervision ([`link`], pure), per-rig calibration ([`calibration`],
//! pure), and the handshake kept across restarts ([`keep`]). Decoding and encoding are
//! the `endobridge-protocol` crate's.

pub mod calibration;
pub mod can;
pub mod hid;
pub mod keep;
pub mod link;
pub mod transport;
