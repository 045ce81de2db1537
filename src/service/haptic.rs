//! The haptic path of one sample, as one synchronous call: calibration, input filter,
//! kinematics, contact, force, and the `Contact` answer. The rig task calls it between decode
//! and encode (DESIGN.md: no await, no frame in between); replay calls the very same code on
//! the recording's clock, which is what makes a replay give the same contacts as live.

use crate::case::{Case, CaseParams, CaseState, Deform, Shape};
use crate::contact::Wall;
use crate::contact::{Contact, ForceModel, ForceParams, Probe};
use crate::load::ServiceError;
use crate::rig::calibration::{Calibration, Calibrator};
use crate::rig::transport::FrameContext;
use crate::scene::BakedScene;
use crate::scene::regions::Region;
use crate::scope::filter::{InputFilter, OneEuroParams};
use crate::scope::{Endoscope, ScopePose};
use crate::service::config::DaemonConfig;
use endobridge_protocol::{Message, RigSample, contact_flags, status};

pub use crate::pose::FramePose;

/// Counts kept by the haptic path (the metrics).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HapticStats {
    pub samples: u64,
    /// Samples answered in contact, and how many separate touches (rising edges) they were.
    pub in_contact: u64,
    pub touches: u64,
    /// Samples answered with force inhibited (link starting or stale, or a rig fault).
    pub inhibited: u64,
    /// Samples whose status reported an emergency stop, a motor fault or an encoder fault.
    pub rig_faults: u64,
    pub max_force_n: f64,
    pub max_depth_mm: f64,
}

pub struct HapticPath {
    pub calibrator: Calibrator,
    pub filter: InputFilter,
    pub scope: Endoscope,
    pub probe: Probe,
    pub force: ForceModel,
    pub stats: HapticStats,
    pub last: Option<FramePose>,
    /// Each wall triangle's region, and each region's stiffness (N/mm, by `Region as usize`).
    regions: Vec<u8>,
    stiffness: [f64; 3],
    /// The case's state over the session (buttons, insufflation, the lens, peristalsis), and
    /// the centre line the moving wall is mapped by (None: the scene's wall never moves).
    pub case: Case,
    deform: Option<Deform>,
    /// The wall vertices' relative fold heights, for a case that flattens them.
    folds: Vec<f32>,
    line_length_mm: f64,
    junction_mm: Option<f64>,
    tip_touched: bool,
    was_in_contact: bool,
    epoch: u64,
}

fn q15(x: f64) -> i16 {
    (x.clamp(-1.0, 1.0) * 32767.0).round() as i16
}

impl HapticPath {
    pub fn new(
        calibration: Calibration,
        filter: OneEuroParams,
        scope: Endoscope,
        probe: Probe,
        force: ForceParams,
    ) -> Self {
        Self {
            calibrator: Calibrator::new(calibration),
            filter: InputFilter::new(filter),
            scope,
            probe,
            force: ForceModel::new(force),
            stats: HapticStats::default(),
            last: None,
            regions: Vec::new(),
            stiffness: [force.stiffness_n_per_mm; 3],
            case: Case::new(CaseParams::default()),
            deform: None,
            folds: Vec::new(),
            line_length_mm: 0.0,
            junction_mm: None,
            tip_touched: false,
            was_in_contact: false,
            epoch: 0,
        }
    }

    /// The wall's regions (one per triangle of the probe's wall) and each region's stiffness.
    pub fn with_regions(mut self, regions: Vec<u8>, stiffness: [f64; 3]) -> Self {
        self.regions = regions;
        self.stiffness = stiffness;
        self
    }

    /// The case the scene lists (its state starts over), over the scene's centre line: the
    /// wall moves only when the case deforms it.
    pub fn with_case(
        mut self,
        params: CaseParams,
        line: &crate::scene::centerline::Centerline,
        junction_mm: Option<f64>,
    ) -> Self {
        self.case = Case::new(params);
        self.deform = if params.deforms() {
            Deform::new(line)
        } else {
            None
        };
        self.line_length_mm = line.length_mm();
        self.junction_mm = junction_mm;
        self
    }

    /// The folds insufflation flattens: each wall vertex's height into the lumen (the bake's
    /// `vertex_fold_mm`, one per vertex of the probe's wall; empty: none).
    pub fn with_folds(mut self, positions: &[[f32; 3]], fold_mm: &[f32]) -> Self {
        if let Some(d) = &self.deform
            && fold_mm.len() == positions.len()
        {
            self.folds = d.relative_folds(positions, fold_mm);
        }
        self
    }

    /// Where the scene's gastric lake lies (its bottom and the way up), for a case with one.
    pub fn with_lake(mut self, bottom: Option<[f64; 3]>, down: glam::DVec3) -> Self {
        if let Some(b) = bottom {
            self.case = self
                .case
                .clone()
                .with_lake_plane(glam::DVec3::from_array(b), -down);
        }
        self
    }

    /// What the scope sees and touches for an input, in the case's state as it stands (not
    /// advanced): the pose, the contact with the wall as it has moved, the state (whether
    /// the tip is under the lake's surface) and the wall's shape. The CLI's single frames.
    pub fn view(
        &mut self,
        input: &crate::rig::calibration::ScopeInput,
    ) -> (ScopePose, Contact, CaseState, Shape) {
        let pose = self.scope.pose(input);
        let mut state = self.case.state;
        state.submerged = self.case.is_submerged(pose.tip_mm());
        let shape = self.case.shape(self.line_length_mm, self.junction_mm);
        let contact = self.contact_in(&pose, &shape);
        (pose, contact, state, shape)
    }

    /// The contact of a pose with the wall as `shape` has moved it (at rest: the plain probe).
    fn contact_in(&self, pose: &ScopePose, shape: &Shape) -> Contact {
        match &self.deform {
            Some(d) if !shape.at_rest() => self.probe.contact_mapped(
                pose,
                &crate::case::Moved {
                    deform: d,
                    shape: *shape,
                    folds: &self.folds,
                },
            ),
            _ => self.probe.contact(pose),
        }
    }

    /// The region of a wall triangle.
    pub fn region_of(&self, triangle: u32) -> Option<Region> {
        self.regions
            .get(triangle as usize)
            .and_then(|&r| Region::from_code(r))
    }

    /// One sample: the answer for the rig and the pose for the frame loop.
    pub fn sample(
        &mut self,
        seq: u16,
        device_us: u64,
        s: &RigSample,
        link_allows_force: bool,
    ) -> (endobridge_protocol::Contact, FramePose) {
        let raw = self.calibrator.apply(s);
        let input = self.filter.apply(device_us, raw);
        let pose = self.scope.pose(&input);
        // the case first: the buttons move the wall the contact is measured against
        let case = self
            .case
            .update_at(device_us, s.buttons, self.tip_touched, pose.tip_mm());
        let shape = self.case.shape(self.line_length_mm, self.junction_mm);
        let contact = self.contact_in(&pose, &shape);
        self.tip_touched = contact
            .tip_distance_mm
            .is_some_and(|d| d < self.probe.radius_mm);
        // a broken encoder means a wrong pose: no force on it (SPEC.md §4.3, 1.1)
        let fault =
            s.status & (status::ENCODER_FAULT | status::EMERGENCY_STOP | status::MOTOR_FAULT) != 0;
        let allowed = link_allows_force && !fault;
        let region = contact.triangle.and_then(|t| self.region_of(t));
        let k = region
            .map(|r| self.stiffness[r as usize])
            .unwrap_or(self.force.params.stiffness_n_per_mm);
        let force_n = self
            .force
            .force_n_with(device_us, contact.depth_mm, k, allowed);
        let st = &mut self.stats;
        st.samples += 1;
        st.rig_faults += fault as u64;
        st.inhibited += (!allowed) as u64;
        if contact.in_contact {
            st.in_contact += 1;
            st.touches += (!self.was_in_contact) as u64;
            st.max_depth_mm = st.max_depth_mm.max(contact.depth_mm);
        }
        st.max_force_n = st.max_force_n.max(force_n);
        self.was_in_contact = contact.in_contact;
        // the normal goes to the rig in the tip's frame: the motors act on the scope's axes
        let n_tip = pose.world_from_tip.matrix3.transpose() * contact.normal_world;
        let mut flags = 0;
        if contact.in_contact {
            flags |= contact_flags::IN_CONTACT;
        }
        if !allowed {
            flags |= contact_flags::FORCE_INHIBITED;
        }
        let answer = endobridge_protocol::Contact {
            answers_seq: seq,
            flags,
            depth_um: (contact.depth_mm * 1000.0)
                .round()
                .clamp(0.0, i32::MAX as f64) as i32,
            normal_q15: [q15(n_tip.x), q15(n_tip.y), q15(n_tip.z)],
            force_mn: (force_n * 1000.0).round().clamp(0.0, u32::MAX as f64) as u32,
        };
        let fp = FramePose {
            pose,
            contact,
            force_n,
            seq,
            device_us,
            host_us: 0,
            input,
            region,
            case,
            shape,
        };
        self.last = Some(fp);
        (answer, fp)
    }

    /// The runner's callback: a `Contact` for every `RigSample`, nothing for other frames.
    pub fn answer(&mut self, ctx: &FrameContext) -> Option<Message> {
        let Message::RigSample(s) = ctx.frame.message else {
            return None;
        };
        if ctx.epoch != self.epoch {
            // the link went stale or was lost since the last sample: ramp in again
            self.epoch = ctx.epoch;
            self.force.reset();
        }
        let (c, _) = self.sample(
            ctx.frame.header.seq,
            ctx.frame.header.time_us,
            &s,
            ctx.force_allowed,
        );
        Some(Message::Contact(c))
    }
}

/// The haptic path for a baked scene and a configuration.
pub fn haptic_path(
    cfg: &DaemonConfig,
    baked: &BakedScene,
    calibration: Calibration,
) -> Result<HapticPath, ServiceError> {
    let f = &cfg.file;
    // "in the stomach" from the anatomy, not from the Z-line's texture
    let scope = Endoscope::new(f.scope, &baked.meta.centerline, baked.meta.junction_mm);
    let mut probe = Probe::new(
        Wall::from_baked(baked)?,
        f.scope.radius_mm,
        f.contact.method,
    );
    probe.margin_mm = f.contact.margin_mm;
    let stiffness = baked.meta.stiffness.resolve(f.force.stiffness_n_per_mm);
    if stiffness.iter().any(|k| *k != f.force.stiffness_n_per_mm) {
        tracing::debug!(
            "the wall's stiffness by region (the scene's [stiffness]): oesophagus {:.2}, stomach {:.2}, lesion {:.2} N/mm",
            stiffness[0],
            stiffness[1],
            stiffness[2]
        );
    }
    Ok(
        HapticPath::new(calibration, f.filter, scope, probe, f.force)
            .with_regions(baked.triangle_region.clone(), stiffness)
            .with_case(
                baked.meta.case,
                &baked.meta.centerline,
                baked.meta.junction_mm,
            )
            .with_lake(baked.meta.lake_bottom, baked.meta.patient.down())
            .with_folds(
                &baked
                    .vertices
                    .iter()
                    .map(|v| v.position)
                    .collect::<Vec<_>>(),
                &baked.vertex_fold_mm,
            ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::{Method, Wall};
    use crate::scope::ScopeProfile;
    use glam::DVec3;

    /// A straight tube of radius 10 along +Z (inward-facing), its centre line, and the path.
    fn path() -> HapticPath {
        let tube = crate::scene::mesh::Mesh::straight_tube(10.0, 500.0, 100, 64);
        let line =
            crate::scene::centerline::resample(&[DVec3::ZERO, DVec3::new(0.0, 0.0, 500.0)], 2.0);
        let scope = Endoscope::new(ScopeProfile::default(), &line, None);
        let probe = Probe::new(
            Wall::new(&tube.positions, &tube.triangles).unwrap(),
            4.5,
            Method::Candidates,
        );
        HapticPath::new(
            Calibration::example(),
            OneEuroParams::default(),
            scope,
            probe,
            ForceParams::default(),
        )
    }

    fn sample(lr_counts: i32, status: u16) -> RigSample {
        RigSample {
            insertion_counts: 20_000, // 200 mm
            knob_lr_counts: lr_counts,
            status,
            ..Default::default()
        }
    }

    #[test]
    fn a_bend_into_the_wall_pushes_back_after_the_ramp() {
        let mut h = path();
        let (c, _) = h.sample(1, 0, &sample(0, 0), true);
        assert_eq!(c.flags, 0);
        assert_eq!(c.force_mn, 0);
        // 40° left/right: the tip sphere reaches the wall
        let mut last = c;
        for k in 0..800u64 {
            last = h
                .sample(2 + k as u16, 1000 + k * 1000, &sample(700, 0), true)
                .0;
        }
        assert_eq!(last.flags, contact_flags::IN_CONTACT);
        assert!(last.depth_um > 0);
        let expect_mn = (0.6 * last.depth_um as f64).round() as u32; // spring only at rest
        assert!(
            last.force_mn.abs_diff(expect_mn) <= 1,
            "{} vs {expect_mn}",
            last.force_mn
        );
        // bent toward +X of the tip: the wall pushes back toward −X, mostly
        assert!(last.normal_q15[0] < -10_000, "{:?}", last.normal_q15);
        assert_eq!(h.stats.touches, 1);
    }

    #[test]
    fn stale_link_and_rig_faults_command_zero_force() {
        let mut h = path();
        for k in 0..800u64 {
            h.sample(k as u16, k * 1000, &sample(700, 0), true);
        }
        let (c, _) = h.sample(900, 800_000, &sample(700, 0), false);
        assert_eq!(c.force_mn, 0);
        assert_eq!(
            c.flags,
            contact_flags::IN_CONTACT | contact_flags::FORCE_INHIBITED
        );
        assert!(c.depth_um > 0, "the contact is still reported");
        for st in [
            status::EMERGENCY_STOP,
            status::MOTOR_FAULT,
            status::ENCODER_FAULT,
        ] {
            let (c, _) = h.sample(901, 900_000, &sample(700, st), true);
            assert_eq!(c.force_mn, 0);
            assert!(c.flags & contact_flags::FORCE_INHIBITED != 0);
        }
        assert_eq!(h.stats.rig_faults, 3);
        // and back: from zero, up the ramp again
        let (c, _) = h.sample(902, 1_000_000, &sample(700, 0), true);
        assert_eq!(c.force_mn, 0);
    }
}
