//! The One-Euro filter (Casiez, Roussel and Vogel, CHI 2012) on the calibrated rig inputs,
//! between `rig::Calibration` and the kinematics: an adaptive low-pass whose cut-off rises
//! with speed, so encoder jitter at rest is smoothed while fast knob turns keep little lag.
//! Time comes from the device's own sample clock, so a replay filters exactly as live did.
//! The trade of jitter removed against lag added is measured by `examples/filter_report.rs`
//! (docs/PERFORMANCE.md).

use super::ScopeInput;
use serde::{Deserialize, Serialize};

/// Filter settings; `min_cutoff_hz` sets the smoothing at rest, `beta` how fast the cut-off
/// rises with speed (per unit of the channel per second).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OneEuroParams {
    pub enabled: bool,
    pub min_cutoff_hz: f64,
    pub beta: f64,
    pub d_cutoff_hz: f64,
}

impl Default for OneEuroParams {
    fn default() -> Self {
        Self {
            enabled: false,
            min_cutoff_hz: 5.0,
            beta: 0.05,
            d_cutoff_hz: 1.0,
        }
    }
}

impl OneEuroParams {
    /// Every value out of its range, each naming its key.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (name, v) in [
            ("min_cutoff_hz", self.min_cutoff_hz),
            ("beta", self.beta),
            ("d_cutoff_hz", self.d_cutoff_hz),
        ] {
            if !v.is_finite() || v < 0.0 || (name != "beta" && v == 0.0) {
                out.push(format!("[filter] {name} = {v} must be a positive number"));
            }
        }
        out
    }

    /// The first of [`Self::problems`].
    pub fn validate(&self) -> Result<(), String> {
        self.problems().into_iter().next().map_or(Ok(()), Err)
    }
}

/// One channel.
#[derive(Clone, Copy, Debug, Default)]
pub struct OneEuro {
    x: f64,
    dx: f64,
    t_us: Option<u64>,
}

fn alpha(cutoff_hz: f64, dt_s: f64) -> f64 {
    let tau = 1.0 / (std::f64::consts::TAU * cutoff_hz);
    1.0 / (1.0 + tau / dt_s)
}

impl OneEuro {
    /// Filter one value taken at device time `t_us`. A sample with the same or an older
    /// time (a duplicate, a clock reset) passes the last output; a non-finite value too.
    pub fn filter(&mut self, p: &OneEuroParams, t_us: u64, x: f64) -> f64 {
        let Some(t0) = self.t_us else {
            if x.is_finite() {
                self.x = x;
                self.t_us = Some(t_us);
            }
            return self.x;
        };
        if t_us <= t0 || !x.is_finite() {
            return self.x;
        }
        // a gap (reconnect, stall) longer than a second restarts the filter: no slow glide
        // from where the scope was before
        let dt = (t_us - t0) as f64 * 1e-6;
        self.t_us = Some(t_us);
        if dt > 1.0 {
            *self = Self {
                x,
                dx: 0.0,
                t_us: Some(t_us),
            };
            return x;
        }
        let dx = (x - self.x) / dt;
        self.dx += alpha(p.d_cutoff_hz, dt) * (dx - self.dx);
        let cutoff = p.min_cutoff_hz + p.beta * self.dx.abs();
        self.x += alpha(cutoff, dt) * (x - self.x);
        self.x
    }
}

/// The four channels of a [`ScopeInput`] (buttons pass through).
#[derive(Clone, Debug, Default)]
pub struct InputFilter {
    pub params: OneEuroParams,
    channels: [OneEuro; 4],
}

impl InputFilter {
    pub fn new(params: OneEuroParams) -> Self {
        Self {
            params,
            channels: Default::default(),
        }
    }

    pub fn apply(&mut self, t_us: u64, input: ScopeInput) -> ScopeInput {
        if !self.params.enabled {
            return input;
        }
        let p = self.params;
        let [a, b, c, d] = &mut self.channels;
        ScopeInput {
            insertion_mm: a.filter(&p, t_us, input.insertion_mm),
            roll_rad: b.filter(&p, t_us, input.roll_rad),
            bend_ud_rad: c.filter(&p, t_us, input.bend_ud_rad),
            bend_lr_rad: d.filter(&p, t_us, input.bend_lr_rad),
            buttons: input.buttons,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> OneEuroParams {
        OneEuroParams {
            enabled: true,
            ..Default::default()
        }
    }

    #[test]
    fn smooths_jitter_at_rest_and_follows_a_ramp() {
        let p = params();
        let mut f = OneEuro::default();
        // ±0.05 alternating jitter around 10 at 1 kHz
        let mut worst: f64 = 0.0;
        for i in 0..2000u64 {
            let x = 10.0 + if i % 2 == 0 { 0.05 } else { -0.05 };
            let y = f.filter(&p, i * 1000, x);
            if i > 1000 {
                worst = worst.max((y - 10.0).abs());
            }
        }
        assert!(worst < 0.005, "jitter left {worst}");
        // a 100/s ramp: the output follows with a bounded lag
        let mut g = OneEuro::default();
        let mut last = 0.0;
        for i in 0..2000u64 {
            last = g.filter(&p, i * 1000, i as f64 * 0.1);
        }
        let lag = 199.9 - last;
        assert!(lag > 0.0 && lag < 2.0, "lag {lag}");
    }

    #[test]
    fn duplicates_nonfinite_and_gaps_are_safe() {
        let p = params();
        let mut f = OneEuro::default();
        assert_eq!(f.filter(&p, 0, f64::NAN), 0.0); // nothing yet: 0, not NaN
        assert_eq!(f.filter(&p, 10, 5.0), 5.0);
        assert_eq!(f.filter(&p, 10, 7.0), 5.0); // same time: the last output
        assert_eq!(f.filter(&p, 5, 7.0), 5.0); // older: the last output
        assert_eq!(f.filter(&p, 1000, f64::INFINITY), 5.0);
        assert_eq!(f.filter(&p, 3_000_000, 42.0), 42.0); // after a long gap: no glide
    }

    #[test]
    fn disabled_is_the_identity() {
        let mut f = InputFilter::new(OneEuroParams::default());
        let i = ScopeInput {
            insertion_mm: 1.0,
            roll_rad: 2.0,
            bend_ud_rad: 3.0,
            bend_lr_rad: 4.0,
            buttons: 5,
        };
        assert_eq!(f.apply(0, i), i);
        assert!(params().validate().is_ok());
        let bad = OneEuroParams {
            min_cutoff_hz: 0.0,
            ..params()
        };
        assert!(bad.validate().unwrap_err().contains("min_cutoff_hz"));
    }
}
