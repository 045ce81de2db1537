//! endobridge: the hardware-in-the-loop core of an endoscopy training simulator.
//!
//! The map (docs/ARCHITECTURE.md draws the data flow and the threads; README.md says how to
//! run it):
//! - [`scene::file`] (also `config`): scene files (TOML), their types and their parsing.
//! - [`scene`] (pure): meshes in, baked scenes out: topology, normals, lapped-texture
//!   patches, tangents, centre line, Z-line, textures, the binary cache.
//! - [`scope`] (pure): endoscope kinematics, [`scope::ScopeInput`] in, the tip's pose and the
//!   tube's curve out; the One-Euro input filter.
//! - [`contact`] (pure): distance queries against the lumen wall, contact events, the force
//!   law and its safety rules (clamp, ramp, inhibit).
//! - [`case`] (pure): the case's state over a session from the rig's buttons (insufflation,
//!   the lens's smear and wash, peristalsis) and the wall's shape it gives, which the
//!   renderer draws and the contact model touches alike.
//! - [`pose`] (pure): [`pose::FramePose`], the newest sample as the frame loop, the
//!   renderer's callers and the assessment read it.
//! - [`look`] (pure): a picture measured as gastroscopy photographs are (colour,
//!   saturation, highlights, fine contrast, depth), and the gallery's views it is held to.
//! - [`preview`]: CPU pictures of a baked scene for people (patches, tissues, centre line).
//! - [`rig`] (IO): transports behind one trait, the link runner (its own real-time thread
//!   in the daemon), link supervision (pure), calibration; the protocol itself is the
//!   `endobridge-protocol` crate.
//! - [`session`] (IO): MCAP recording of rig sessions, beside the haptic path, and replay.
//! - [`render`] (IO, wgpu): the scope camera's frame, headless or in the cabinet's window.
//! - [`assess`]: a session's assessment (coverage of the mucosa from an ID buffer, landmarks,
//!   times, forces; pure) and its report (PNG, HTML, JSON, the summary CSV; IO at the edge).
//! - [`load`]: a daemon configuration's scene (its cache, or baked) and calibration, for
//!   the daemon, `report`, `replay`, `render` and the assessment alike.
//! - [`service`] (IO): the daemon: the haptic path per sample, the rig thread, the frame
//!   loop, systemd's notify protocol, metrics; replay on a virtual clock; the demo's tour.

pub mod assess;
pub mod case;
/// The scene file's types and parsing: [`scene::file`], by its older name.
pub use scene::file as config;
pub mod contact;
pub mod load;
pub mod look;
pub mod pose;
pub mod preview;
pub mod render;
pub mod rig;
pub mod scene;
pub mod scope;
pub mod service;
pub mod session;
