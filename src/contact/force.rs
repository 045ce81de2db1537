//! The force the rig's motors command for a penetration: a spring-damper, clamped, ramped in
//! softly, and zero whenever the link may not command force. These are safety rules of a
//! device that pushes on a person's hands; each has a test.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceParams {
    /// Spring: newtons per millimetre of penetration.
    pub stiffness_n_per_mm: f64,
    /// Damper: newtons per millimetre per second of penetration speed (only while pressing
    /// in: the damper never pulls the scope toward the wall).
    pub damping_n_s_per_mm: f64,
    /// The most the motors are ever told to push.
    pub max_force_n: f64,
    /// After the link comes up (start, reconnect, recovery from stale) force rises from zero
    /// to full over this long, so a scope already against the wall is not kicked.
    pub ramp_ms: f64,
}

impl Default for ForceParams {
    fn default() -> Self {
        Self {
            stiffness_n_per_mm: 0.6,
            damping_n_s_per_mm: 0.004,
            max_force_n: 3.0,
            ramp_ms: 500.0,
        }
    }
}

impl ForceParams {
    /// The range a rig can use, per key (issue 20): outside it is an error naming the range.
    pub const RANGES: [(&'static str, f64, f64); 4] = [
        // 10 N/mm: a 0.3 mm touch at the 3 N default clamp; stiffer is no tissue
        ("stiffness_n_per_mm", 0.0, 10.0),
        // 0.1 N·s/mm: 10 N at 100 mm/s of pressing in (the clamp holds it anyway)
        ("damping_n_s_per_mm", 0.0, 0.1),
        ("max_force_n", 0.0, 20.0),
        // five seconds of ramp after every reconnect is as slow as a rig should feel
        ("ramp_ms", 0.0, 5000.0),
    ];

    fn values(&self) -> [f64; 4] {
        [
            self.stiffness_n_per_mm,
            self.damping_n_s_per_mm,
            self.max_force_n,
            self.ramp_ms,
        ]
    }

    /// Every value out of its range, each naming its key and the range.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        for ((k, lo, hi), v) in Self::RANGES.into_iter().zip(self.values()) {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                let why = if k == "max_force_n" && v > hi {
                    ": no training rig should push that hard"
                } else {
                    ""
                };
                out.push(format!(
                    "[force] {k} = {v} must be between {lo} and {hi}{why}"
                ));
            }
        }
        out
    }

    /// Settings that pass but switch a function off (force feedback, the ramp).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.stiffness_n_per_mm == 0.0 {
            out.push(
                "[force] stiffness_n_per_mm = 0: the rig never pushes back (force feedback is off; \
                 the scene's [stiffness] regions still apply)"
                    .to_string(),
            );
        }
        if self.max_force_n == 0.0 {
            out.push(
                "[force] max_force_n = 0: every force is clamped to zero (force feedback is off)"
                    .into(),
            );
        }
        if self.ramp_ms == 0.0 {
            out.push(
                "[force] ramp_ms = 0: after every (re)connect the force comes back at full \
                 strength at once, and a scope already against the wall is kicked"
                    .into(),
            );
        }
        out
    }

    /// The first of [`Self::problems`].
    pub fn validate(&self) -> Result<(), String> {
        self.problems().into_iter().next().map_or(Ok(()), Err)
    }
}

/// State of the force law across samples (time in device µs, so a replay gives the same
/// forces as the live session did).
#[derive(Clone, Debug, Default)]
pub struct ForceModel {
    pub params: ForceParams,
    ramp_from_us: Option<u64>,
    last: Option<(u64, f64)>,
}

impl ForceModel {
    pub fn new(params: ForceParams) -> Self {
        Self {
            params,
            ramp_from_us: None,
            last: None,
        }
    }

    /// Force off until the next allowed sample, which starts the ramp again.
    pub fn reset(&mut self) {
        self.ramp_from_us = None;
        self.last = None;
    }

    /// Force in newtons for a penetration `depth_mm` at device time `t_us`; `allowed` is
    /// false while the link is starting or stale, and then the force is zero.
    pub fn force_n(&mut self, t_us: u64, depth_mm: f64, allowed: bool) -> f64 {
        let k = self.params.stiffness_n_per_mm;
        self.force_n_with(t_us, depth_mm, k, allowed)
    }

    /// As [`force_n`](Self::force_n), with the spring of the wall region touched (the scene's
    /// `[stiffness]`): the clamp and the ramp are the same, so a change of region mid-touch
    /// never leaves the envelope.
    pub fn force_n_with(
        &mut self,
        t_us: u64,
        depth_mm: f64,
        stiffness_n_per_mm: f64,
        allowed: bool,
    ) -> f64 {
        if !allowed {
            self.reset();
            return 0.0;
        }
        let depth = if depth_mm.is_finite() {
            depth_mm.max(0.0)
        } else {
            0.0
        };
        // a device clock that went back (a firmware restart) starts the ramp over
        if self.ramp_from_us.is_none_or(|f| t_us < f) {
            self.ramp_from_us = Some(t_us);
            self.last = None;
        }
        let p = &self.params;
        let speed = match self.last {
            Some((t0, d0)) if t_us > t0 => (depth - d0) / ((t_us - t0) as f64 * 1e-6),
            _ => 0.0,
        };
        self.last = Some((t_us, depth));
        if depth <= 0.0 {
            return 0.0;
        }
        let k = if stiffness_n_per_mm.is_finite() {
            stiffness_n_per_mm.max(0.0)
        } else {
            0.0
        };
        let raw = k * depth + p.damping_n_s_per_mm * speed.max(0.0);
        // clamp first, then ramp: during the ramp the force never exceeds
        // `ramp_fraction × max_force_n`, however deep the scope already is (ramping the raw
        // spring force first let 15 mm reach 3 N after a third of the ramp)
        let clamped = if raw.is_finite() {
            raw.clamp(0.0, p.max_force_n)
        } else {
            0.0
        };
        clamped * self.ramp_fraction(t_us)
    }

    /// How far up the ramp the force is at `t_us`: 0 before the first allowed sample, then
    /// rising linearly to 1 over `ramp_ms`. The commanded force never exceeds this times
    /// `max_force_n`.
    pub fn ramp_fraction(&self, t_us: u64) -> f64 {
        let Some(from) = self.ramp_from_us else {
            return 0.0;
        };
        if self.params.ramp_ms > 0.0 {
            (t_us.saturating_sub(from) as f64 / (self.params.ramp_ms * 1e3)).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> ForceModel {
        ForceModel::new(ForceParams::default())
    }

    #[test]
    fn zero_when_not_allowed_even_deep_in_the_wall() {
        let mut m = model();
        for t in 0..1000u64 {
            assert_eq!(m.force_n(t * 1000, 50.0, false), 0.0);
        }
    }

    #[test]
    fn ramps_in_from_zero_and_again_after_a_reconnect() {
        let mut m = model();
        let depth = 2.0; // 1.2 N of spring at full strength
        assert_eq!(
            m.force_n(1_000_000, depth, true),
            0.0,
            "the first sample commands nothing"
        );
        let f_quarter = m.force_n(1_125_000, depth, true);
        assert!((f_quarter - 0.25 * 1.2).abs() < 1e-9, "{f_quarter}");
        let mut prev = f_quarter;
        for k in 1..=100u64 {
            let f = m.force_n(1_125_000 + k * 5000, depth, true);
            assert!(
                f >= prev - 1e-12,
                "the ramp never steps down at constant depth"
            );
            prev = f;
        }
        assert!((prev - 1.2).abs() < 1e-9);
        // stale, then back: from zero again
        assert_eq!(m.force_n(2_000_000, depth, false), 0.0);
        assert_eq!(m.force_n(2_001_000, depth, true), 0.0);
        let f = m.force_n(2_251_000, depth, true);
        assert!((f - 0.6).abs() < 1e-9, "half way up the ramp again: {f}");
    }

    #[test]
    fn clamped_to_the_maximum_however_deep_or_fast() {
        let mut m = model();
        m.force_n(0, 0.0, true);
        for (t, d) in [
            (600_000, 100.0),
            (600_001, 1e9),
            (700_000, f64::MAX),
            (800_000, 4.9),
        ] {
            let f = m.force_n(t, d, true);
            assert!((0.0..=3.0).contains(&f), "{d} mm → {f} N");
        }
        assert_eq!(m.force_n(900_000, 100.0, true), 3.0);
    }

    #[test]
    fn the_damper_pushes_on_the_way_in_and_never_pulls_on_the_way_out() {
        let mut m = model();
        m.force_n(0, 1.0, true);
        m.force_n(600_000, 1.0, true); // ramp done
        let still = m.force_n(601_000, 1.0, true);
        let pressing = m.force_n(602_000, 1.1, true); // 100 mm/s inward
        assert!((still - 0.6).abs() < 1e-9);
        assert!((pressing - (0.66 + 0.4)).abs() < 1e-9, "{pressing}");
        let leaving = m.force_n(603_000, 0.5, true); // fast outward
        assert!(
            (leaving - 0.3).abs() < 1e-9,
            "spring only on the way out: {leaving}"
        );
        assert_eq!(m.force_n(604_000, 0.0, true), 0.0);
        assert_eq!(m.force_n(605_000, -3.0, true), 0.0);
    }

    #[test]
    fn nonfinite_depth_and_a_clock_going_back_are_safe() {
        let mut m = model();
        m.force_n(5_000_000, 1.0, true);
        assert_eq!(m.force_n(6_000_000, f64::NAN, true), 0.0);
        assert_eq!(m.force_n(6_001_000, f64::INFINITY, true), 0.0);
        // the device restarted its clock: ramp again from zero
        assert_eq!(m.force_n(1000, 1.0, true), 0.0);
        assert!(m.force_n(126_000, 1.0, true) < 0.2);
    }

    /// The case: 15 mm deep when the link comes up asks 9 N of the spring; with
    /// `max_force_n` 3 N and a 500 ms ramp, 1 N after 167 ms (not 3 N), 3 N only at 500 ms.
    #[test]
    fn a_deep_push_ramps_in_over_the_whole_ramp_not_a_third_of_it() {
        let mut m = model();
        assert_eq!(m.force_n(0, 15.0, true), 0.0);
        let f = m.force_n(167_000, 15.0, true);
        assert!((f - 3.0 * 167.0 / 500.0).abs() < 1e-9, "{f}");
        let f = m.force_n(250_000, 15.0, true);
        assert!((f - 1.5).abs() < 1e-9, "half way: {f}");
        assert!(m.force_n(499_000, 15.0, true) < 3.0);
        assert_eq!(m.force_n(500_000, 15.0, true), 3.0);
    }

    proptest::proptest! {
        /// The envelope: whatever the depth, its speed, `ramp_ms`, `max_force_n` and the
        /// region's stiffness, changing from sample to sample, the force during a ramp never exceeds `ramp_fraction × max_force_n` (nor `max_force_n` ever),
        /// it is finite, and a link that drops starts the ramp over from zero.
        #[test]
        fn the_force_stays_inside_the_ramp_envelope(
            ramp_ms in 0.0f64..2000.0,
            max_force_n in 0.0f64..20.0,
            stiffness in 0.0f64..5.0,
            damping in 0.0f64..0.1,
            // the scene's stiffness per region (issue 13), the touch moving between them
            regions in proptest::array::uniform3(0.0f64..5.0),
            steps in proptest::collection::vec((0.0f64..60.0, 100u64..20_000, proptest::bool::weighted(0.97), 0usize..4), 1..400),
        ) {
            let mut m = ForceModel::new(ForceParams {
                stiffness_n_per_mm: stiffness,
                damping_n_s_per_mm: damping,
                max_force_n,
                ramp_ms,
            });
            let mut t = 1_000_000u64;
            let mut from: Option<u64> = None;
            for (depth, dt, allowed, region) in steps {
                t += dt;
                // region 3: the daemon's own stiffness (a wall without regions)
                let f = match regions.get(region) {
                    Some(k) => m.force_n_with(t, depth, *k, allowed),
                    None => m.force_n(t, depth, allowed),
                };
                proptest::prop_assert!(f.is_finite() && f >= 0.0);
                if !allowed {
                    proptest::prop_assert_eq!(f, 0.0);
                    from = None;
                    continue;
                }
                let start = *from.get_or_insert(t);
                let fraction = if ramp_ms > 0.0 {
                    ((t - start) as f64 / (ramp_ms * 1e3)).min(1.0)
                } else {
                    1.0
                };
                proptest::prop_assert!(
                    f <= fraction * max_force_n + 1e-9,
                    "{f} N at {} µs into a {ramp_ms} ms ramp (max {max_force_n} N)", t - start
                );
                proptest::prop_assert!((m.ramp_fraction(t) - fraction).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn a_region_s_stiffness_is_the_spring_and_the_clamp_and_ramp_still_hold() {
        let mut m = ForceModel::new(ForceParams {
            damping_n_s_per_mm: 0.0,
            ramp_ms: 100.0,
            ..Default::default()
        });
        // at rest 2 mm deep, past the ramp: the region's spring
        m.force_n_with(0, 2.0, 1.2, true);
        assert!((m.force_n_with(200_000, 2.0, 1.2, true) - 2.4).abs() < 1e-12);
        assert!((m.force_n_with(201_000, 2.0, 0.4, true) - 0.8).abs() < 1e-12);
        // the clamp whatever the stiffness; a bad stiffness pushes with none
        assert_eq!(m.force_n_with(202_000, 10.0, 5.0, true), 3.0);
        assert_eq!(m.force_n_with(203_000, 2.0, f64::NAN, true), 0.0);
        assert_eq!(m.force_n_with(204_000, 2.0, -1.0, true), 0.0);
        // and the ramp: a stiff region touched at the start gets a fraction of the maximum
        let mut m = ForceModel::new(ForceParams::default());
        m.force_n_with(0, 15.0, 5.0, true);
        let f = m.force_n_with(100_000, 15.0, 5.0, true);
        assert!((f - 0.6).abs() < 1e-9, "{f}");
    }

    #[test]
    fn validation_names_the_key_and_refuses_a_dangerous_maximum() {
        assert!(ForceParams::default().validate().is_ok());
        let e = ForceParams {
            max_force_n: 50.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("max_force_n"));
        let e = ForceParams {
            ramp_ms: f64::NAN,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("ramp_ms"));
    }

    /// Issue 20: every safety setting is bounded to what a rig can use, at both edges, and the
    /// settings that switch force feedback or its ramp off pass with a warning.
    #[test]
    fn every_force_setting_has_a_range_and_the_off_switches_warn() {
        let with = |k: &str, v: f64| {
            let mut p = ForceParams::default();
            match k {
                "stiffness_n_per_mm" => p.stiffness_n_per_mm = v,
                "damping_n_s_per_mm" => p.damping_n_s_per_mm = v,
                "max_force_n" => p.max_force_n = v,
                _ => p.ramp_ms = v,
            }
            p
        };
        for (k, lo, hi) in ForceParams::RANGES {
            assert!(with(k, lo).problems().is_empty(), "{k} = {lo}");
            assert!(with(k, hi).problems().is_empty(), "{k} = {hi}");
            for bad in [hi * 1.0001 + 1e-9, lo - 1e-9, f64::NAN, f64::INFINITY] {
                let e = with(k, bad).problems();
                assert_eq!(e.len(), 1, "{k} = {bad}: {e:?}");
                assert!(
                    e[0].contains(k) && e[0].contains(&format!("between {lo} and {hi}")),
                    "{e:?}"
                );
            }
        }
        let all_bad = ForceParams {
            stiffness_n_per_mm: -1.0,
            damping_n_s_per_mm: 1.0,
            max_force_n: 50.0,
            ramp_ms: 1e9,
        };
        assert_eq!(
            all_bad.problems().len(),
            4,
            "every one named, not only the first"
        );
        assert!(ForceParams::default().warnings().is_empty());
        let off = ForceParams {
            stiffness_n_per_mm: 0.0,
            max_force_n: 0.0,
            ramp_ms: 0.0,
            ..Default::default()
        };
        let w = off.warnings();
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(
            w[0].contains("never pushes back") && w[2].contains("kicked"),
            "{w:?}"
        );
    }
}
