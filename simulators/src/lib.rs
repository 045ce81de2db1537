//! endobridge-sim: rig emulator, haptic-device emulator and fault injection. Arrives with the
//! rig-link issue; this crate is the empty skeleton that the workspace builds today.

/// Name of the simulator binary to come.
pub const BINARY: &str = "endobridge-sim";
