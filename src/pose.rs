//! PURE: what the haptic path hands on each sample to those who read the newest pose (the
//! frame loop and its renderer, the live assessment, the assessment of a recording): below
//! them all, so that none of them reads the daemon for it (docs/ARCHITECTURE.md, "Layers").

use crate::case::{CaseState, Shape};
use crate::contact::Contact;
use crate::scene::regions::Region;
use crate::scope::{ScopeInput, ScopePose};

/// What the frame loop reads: the newest pose and what it touches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FramePose {
    pub pose: ScopePose,
    pub contact: Contact,
    pub force_n: f64,
    pub seq: u16,
    pub device_us: u64,
    /// When the sample arrived, on the link's host clock (µs; 0 where there is no link):
    /// what the recording's frame events are timed by.
    pub host_us: u64,
    pub input: ScopeInput,
    /// The anatomical region of the wall touched (None: no contact, or a wall without
    /// regions).
    pub region: Option<Region>,
    /// The case's state at this sample, and the wall's shape it gives (what the frame draws).
    pub case: CaseState,
    pub shape: Shape,
}
