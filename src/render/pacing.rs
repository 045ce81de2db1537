//! PURE: dynamic resolution (issue 23 §2). The frame loop tells the controller how long each
//! frame took; the controller answers with the fraction of the output's width and height the
//! next frame renders at ([`super::Renderer::set_render_scale`]), scaled up to the output by
//! the lens pass. It holds the configured frame rate when the machine cannot.
//!
//! **The cost model**: a frame costs `a + b·s²` at scale `s`, a part that does not shrink with
//! the size (the vertices, the pass at the output's size, the read-back) and a part per pixel
//! drawn. The two are fitted to the frames seen, by least squares with forgetting, once frames
//! at two sizes have been seen; before that the whole cost is taken to go as `s²`. On lavapipe
//! the fixed part is a third or more of a small frame: a model of `s²` alone would cut far
//! below the size that fits.
//!
//! - **Down at once.** A frame over the budget (the period less a margin) cuts the scale to
//!   what the cost model says fits, in one step, and then waits a few frames for the new size's
//!   cost to show before it cuts again.
//! - **Up slowly, and only when it fits.** After a run of frames well under the budget it
//!   grows by one step, and only if the cost the model predicts at the larger size is still
//!   under the budget less the hysteresis: it never grows into a size it would cut again.
//! - **Bounded** by `[service] min_render_scale` and 1; a frame time that is not a finite
//!   positive number is ignored.

/// The controller's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PacingParams {
    /// The frame period to hold, ms.
    pub period_ms: f64,
    /// The smallest scale (of the output's width and height), 0.1 to 1.
    pub min_scale: f64,
    /// The largest, at most 1.
    pub max_scale: f64,
    /// The budget: this fraction of the period (the rest is the loop's own and the noise's).
    pub budget: f64,
    /// Grow only while the predicted cost stays under `budget × (1 − hysteresis)` of the
    /// period.
    pub hysteresis: f64,
    /// The step a growth takes, of the scale.
    pub step: f64,
    /// Frames under the budget before a growth, and frames after any change before the next.
    pub settle_frames: u32,
    /// The first frames, not counted: a renderer's first frames compile pipelines and fill
    /// caches (265 ms where the next took 50 on lavapipe).
    pub warmup_frames: u32,
}

impl PacingParams {
    /// The defaults for a frame rate and a smallest scale.
    pub fn holding(frame_hz: f64, min_scale: f64) -> Self {
        Self {
            period_ms: 1e3 / frame_hz,
            min_scale: min_scale.clamp(0.1, 1.0),
            max_scale: 1.0,
            budget: 0.9,
            hysteresis: 0.2,
            step: 0.05,
            settle_frames: 8,
            warmup_frames: 3,
        }
    }
}

/// The controller's state.
#[derive(Clone, Debug)]
pub struct Pacing {
    pub params: PacingParams,
    scale: f64,
    /// The smoothed frame time at the current scale, ms (None: nothing measured yet at it).
    smoothed_ms: Option<f64>,
    /// Frames since the last change.
    since_change: u32,
    /// Frames in a row under the growth's threshold.
    under: u32,
    /// Changes made (up or down).
    pub changes: u64,
    /// Frames seen (the warm-up's included).
    seen: u32,
    /// The model's sums with forgetting: weight, x = s², y = ms, x², x·y.
    sums: [f64; 5],
    /// The last fit (a, b), once two sizes were seen.
    fit: Option<(f64, f64)>,
}

impl Pacing {
    /// Starts at the largest scale: a machine that holds the rate keeps the full size.
    pub fn new(params: PacingParams) -> Self {
        Self {
            scale: params.max_scale,
            params,
            smoothed_ms: None,
            since_change: 0,
            under: 0,
            changes: 0,
            seen: 0,
            sums: [0.0; 5],
            fit: None,
        }
    }

    /// The cost model's fixed part and its part per unit of s², ms (None: one size seen).
    pub fn model(&self) -> Option<(f64, f64)> {
        self.fit
    }

    /// The cost per unit of s² at the current scale: the fit's, else all of it.
    fn per_pixel(&self, smoothed: f64) -> f64 {
        let x = self.scale * self.scale;
        match self.fit {
            Some((_, b)) => b,
            None => smoothed / x,
        }
    }

    /// A frame of `ms` at the current scale into the model's sums (forgetting 1 % a frame).
    fn learn(&mut self, ms: f64) {
        let x = self.scale * self.scale;
        for v in &mut self.sums {
            *v *= 0.99;
        }
        let [w, sx, sy, sxx, sxy] = &mut self.sums;
        *w += 1.0;
        *sx += x;
        *sy += ms;
        *sxx += x * x;
        *sxy += x * ms;
        let var = *sxx / *w - (*sx / *w).powi(2);
        // two sizes apart enough to tell the parts (a step of 0.05 near 0.5 is 0.05 in s²)
        if var > 1e-4 {
            let b = (*w * *sxy - *sx * *sy) / (*w * *sxx - *sx * *sx);
            let a = (*sy - b * *sx) / *w;
            self.fit = Some(if b <= 0.0 {
                // no cost per pixel seen (noise): take a little, so that a cut still helps
                (a.max(0.0), 0.05 * *sy / *sx)
            } else if a < 0.0 {
                (0.0, *sxy / *sxx)
            } else {
                (a, b)
            });
        }
    }

    /// The scale the next frame renders at.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The smoothed frame time at the current scale, ms.
    pub fn smoothed_ms(&self) -> Option<f64> {
        self.smoothed_ms
    }

    /// A frame rendered at [`Self::scale`] took `ms`; returns the scale for the next one.
    pub fn frame(&mut self, ms: f64) -> f64 {
        if !(ms.is_finite() && ms > 0.0) {
            return self.scale;
        }
        let p = self.params;
        if self.seen < p.warmup_frames {
            self.seen += 1;
            return self.scale;
        }
        let budget = p.period_ms * p.budget;
        // a spike counts at once (the trainee sees it); a fast frame is averaged in
        let smoothed = match self.smoothed_ms {
            Some(s) if ms < s => 0.75 * s + 0.25 * ms,
            Some(s) => 0.5 * s + 0.5 * ms,
            None => ms,
        };
        self.smoothed_ms = Some(smoothed);
        self.learn(ms);
        self.since_change = self.since_change.saturating_add(1);
        let at = |s: f64| s.clamp(p.min_scale, p.max_scale);
        // the cost at scale s, from the smoothed cost here and the model's part per pixel
        let b = self.per_pixel(smoothed);
        let x = self.scale * self.scale;
        let predict = |s: f64| smoothed + b * (s * s - x);
        if smoothed > budget && self.scale > p.min_scale {
            // wait for a cut's new size to show its cost, unless this frame alone is far over
            if self.since_change > 2 || ms > 2.0 * budget {
                let fits = (x - (smoothed - 0.97 * budget) / b).max(0.0).sqrt();
                return self.change(at(quantise_down(fits)));
            }
            self.under = 0;
            return self.scale;
        }
        let grow_below = budget * (1.0 - p.hysteresis);
        let next = at(self.scale + p.step);
        if next > self.scale && predict(next) < grow_below {
            self.under += 1;
            if self.under >= p.settle_frames && self.since_change >= p.settle_frames {
                return self.change(next);
            }
        } else {
            self.under = 0;
        }
        self.scale
    }

    fn change(&mut self, to: f64) -> f64 {
        if to != self.scale {
            // the smoothed time carried over to the new size by the model
            let x = self.scale * self.scale;
            self.smoothed_ms = self
                .smoothed_ms
                .map(|s| (s + self.per_pixel(s) * (to * to - x)).max(0.0));
            self.scale = to;
            self.changes += 1;
            self.since_change = 0;
        }
        self.under = 0;
        self.scale
    }
}

/// Down to a multiple of 1/40 (so that the sizes are few and a cut is a real one).
fn quantise_down(s: f64) -> f64 {
    (s * 40.0).floor() / 40.0
}

/// The internal size at `scale` of an output of `width`×`height`: each side rounded to an even
/// number of pixels, at least 16 and at most the output's.
pub fn internal_size(width: u32, height: u32, scale: f64) -> (u32, u32) {
    let side = |n: u32| {
        let s = (n as f64 * scale.clamp(0.0, 1.0) / 2.0).round() as u32 * 2;
        s.clamp(16.min(n), n)
    };
    (side(width), side(height))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A machine whose frame costs `fixed + per_px × pixels` ms, run for `n` frames.
    fn run(p: PacingParams, fixed: f64, full_ms: f64, n: usize) -> (Pacing, Vec<f64>) {
        let mut c = Pacing::new(p);
        let mut scales = Vec::new();
        for _ in 0..n {
            let s = c.scale();
            let ms = fixed + (full_ms - fixed) * s * s;
            c.frame(ms);
            scales.push(c.scale());
        }
        (c, scales)
    }

    #[test]
    fn a_machine_that_holds_the_rate_keeps_the_full_size() {
        let p = PacingParams::holding(60.0, 0.4);
        let (c, scales) = run(p, 2.0, 12.0, 300);
        assert!(scales.iter().all(|&s| s == 1.0));
        assert_eq!(c.changes, 0);
    }

    #[test]
    fn a_slow_machine_settles_under_the_budget_and_stays_there() {
        // 60 ms a frame at full size against a 33 ms period
        let p = PacingParams::holding(30.0, 0.3);
        let (c, scales) = run(p, 5.0, 60.0, 400);
        let s = c.scale();
        let ms = 5.0 + 55.0 * s * s;
        assert!(ms < p.period_ms * p.budget, "{s}: {ms} ms");
        // close to the largest that fits (within two steps)
        let fits = ((p.period_ms * p.budget - 5.0) / 55.0).sqrt();
        assert!(s > fits - 2.0 * p.step && s <= fits, "{s} against {fits}");
        // settled within the first 60 frames, and no change after that
        assert!(scales[60..].iter().all(|&x| x == s), "{:?}", &scales[..80]);
        assert!(c.changes <= 6, "{}", c.changes);
    }

    #[test]
    fn a_large_fixed_cost_is_learnt_and_the_size_stays_as_large_as_fits() {
        // lavapipe at 640×512 with 100k triangles: about 30 ms whatever the size, 100 more at
        // full size; a 50 ms period (45 ms budget) fits at s = √(15 / 100) ≈ 0.39. A model of
        // s² alone would cut to the floor (0.25) and stay there.
        let p = PacingParams::holding(20.0, 0.25);
        let (c, scales) = run(p, 30.0, 130.0, 400);
        let s = c.scale();
        let fits = ((p.period_ms * p.budget - 30.0) / 100.0).sqrt();
        assert!(
            s > fits - 2.0 * p.step && s <= fits + 1e-9,
            "{s} against {fits}"
        );
        assert!(
            scales[100..].iter().all(|&x| x == s),
            "{:?}",
            &scales[..120]
        );
        let (a, b) = c.model().expect("two sizes seen");
        assert!(
            (a - 30.0).abs() < 3.0 && (b - 100.0).abs() < 10.0,
            "{a} + {b} s²"
        );
    }

    #[test]
    fn the_scale_never_leaves_its_bounds() {
        let p = PacingParams::holding(120.0, 0.5);
        // far too slow even at the smallest size: the smallest, not less
        let (c, scales) = run(p, 40.0, 400.0, 200);
        assert_eq!(c.scale(), 0.5);
        assert!(scales.iter().all(|&s| (0.5..=1.0).contains(&s)));
        // bounds out of range are clamped
        assert_eq!(PacingParams::holding(60.0, 0.0).min_scale, 0.1);
        assert_eq!(PacingParams::holding(60.0, 7.0).min_scale, 1.0);
    }

    #[test]
    fn a_spike_cuts_at_once_and_the_size_comes_back_when_it_passes() {
        let p = PacingParams::holding(30.0, 0.3);
        let mut c = Pacing::new(p);
        for _ in 0..50 {
            c.frame(10.0);
        }
        assert_eq!(c.scale(), 1.0);
        // the other core's load: one frame of 90 ms
        let after = c.frame(90.0);
        // smoothed 50 ms against a 30 ms budget: √(30/50) × 0.97, down to a fortieth
        assert_eq!(after, 0.75);
        // and back, in steps, once the frames are fast again (cost ∝ s²)
        for _ in 0..400 {
            let s = c.scale();
            c.frame(10.0 * s * s);
        }
        assert_eq!(c.scale(), 1.0);
    }

    #[test]
    fn it_does_not_oscillate_on_a_noisy_machine() {
        // ±15 % noise round a cost that fits at about 0.7
        let p = PacingParams::holding(30.0, 0.3);
        let mut c = Pacing::new(p);
        let mut x = 12345u64;
        for _ in 0..1000 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = 1.0 + 0.3 * ((x >> 33) as f64 / (1u64 << 31) as f64 - 0.5);
            let s = c.scale();
            c.frame(60.0 * s * s * noise);
        }
        assert!(c.changes < 25, "{} changes in 1000 frames", c.changes);
    }

    #[test]
    fn the_first_frames_warm_up_and_cut_nothing() {
        let mut c = Pacing::new(PacingParams::holding(10.0, 0.25));
        // pipelines compiling: far over the 90 ms budget, then 50 ms frames that fit
        for ms in [265.0, 180.0, 140.0] {
            assert_eq!(c.frame(ms), 1.0);
        }
        for _ in 0..50 {
            assert_eq!(c.frame(50.0), 1.0);
        }
        assert_eq!(c.changes, 0);
    }

    #[test]
    fn a_frame_time_that_is_no_number_is_ignored() {
        let mut c = Pacing::new(PacingParams::holding(60.0, 0.4));
        for ms in [f64::NAN, f64::INFINITY, -3.0, 0.0] {
            assert_eq!(c.frame(ms), 1.0);
        }
        assert_eq!(c.smoothed_ms(), None);
    }

    #[test]
    fn internal_sizes_are_even_and_bounded() {
        assert_eq!(internal_size(640, 512, 1.0), (640, 512));
        assert_eq!(internal_size(640, 512, 0.5), (320, 256));
        assert_eq!(internal_size(640, 512, 0.33), (212, 168));
        assert_eq!(internal_size(640, 512, 0.0), (16, 16));
        assert_eq!(internal_size(640, 512, 3.0), (640, 512));
        assert_eq!(internal_size(8, 8, 0.1), (8, 8));
    }
}
