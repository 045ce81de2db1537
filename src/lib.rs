//! endobridge: the hardware-in-the-loop core of an endoscopy training simulator.
//!
//! The map (see DESIGN.md in the project's shared folder and `README.md`):
//! - [`config`]: scene files (TOML).
//! - [`scene`] (pure): meshes in, baked scenes out: topology, normals, lapped-texture
//!   patches, tangents, centre line, Z-line, textures, the binary cache.
//! - [`preview`]: CPU pictures of a baked scene for people (patches, tissues, centre line).
//! - [`rig`] (IO): transports, link supervision, calibration; the protocol itself is the
//!   `endobridge-protocol` crate.
//! - [`session`] (IO): MCAP recording of rig sessions, beside the haptic path, and replay.
//!
//! Kinematics, contact, renderer and service arrive with their issues.

pub mod config;
pub mod contact;
pub mod preview;
pub mod render;
pub mod rig;
pub mod scene;
pub mod scope;
pub mod service;
pub mod session;
