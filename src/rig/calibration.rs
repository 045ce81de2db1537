//! Per-rig calibration (TOML): raw encoder counts of a `RigSample` become the scope input in
//! millimetres and radians. Each channel has a scale, an offset, a direction and limits; a
//! value outside the limits is clamped, a value that is not finite (a broken scale, an
//! overflow) is replaced by the last good one, and both are counted per channel so the
//! supervisor can report them. Nothing out of range or non-finite is passed on.

use endobridge_protocol::RigSample;
use serde::{Deserialize, Serialize};

/// One encoder channel: `value = direction * (counts - offset_counts) * units_per_count`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Channel {
    pub units_per_count: f64,
    #[serde(default)]
    pub offset_counts: i64,
    /// +1 or −1.
    #[serde(default = "plus_one")]
    pub direction: i8,
    pub min: f64,
    pub max: f64,
}

fn plus_one() -> i8 {
    1
}

/// A rig's calibration file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Free text: which rig, when, by whom.
    #[serde(default)]
    pub rig: String,
    /// Insertion depth in mm.
    pub insertion_mm: Channel,
    /// Roll about the scope's axis in rad (not wrapped: turns accumulate).
    pub roll_rad: Channel,
    /// Up/down bending knob in rad (up positive).
    pub bend_ud_rad: Channel,
    /// Left/right bending knob in rad (right positive).
    pub bend_lr_rad: Channel,
}

/// What calibration produces is the pure scope model's input; it is defined there.
pub use crate::scope::ScopeInput;

/// Warnings counted per channel (insertion, roll, up/down, left/right).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CalibrationCounters {
    pub clamped: [u64; 4],
    pub nonfinite: [u64; 4],
}

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("{file}: {msg}")]
    Invalid { file: String, msg: String },
}

impl Calibration {
    /// A plausible gastroscope rig: 0.01 mm per count over 0..1500 mm, 4096 counts per turn
    /// of roll, and knobs of 0.001 rad per count within the typical limits (up 210°,
    /// down 90°, left/right 100°).
    pub fn example() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            rig: "example gastroscope rig".into(),
            insertion_mm: Channel {
                units_per_count: 0.01,
                offset_counts: 0,
                direction: 1,
                min: 0.0,
                max: 1500.0,
            },
            roll_rad: Channel {
                units_per_count: std::f64::consts::TAU / 4096.0,
                offset_counts: 0,
                direction: 1,
                min: -200.0 * std::f64::consts::TAU,
                max: 200.0 * std::f64::consts::TAU,
            },
            bend_ud_rad: Channel {
                units_per_count: 0.001,
                offset_counts: 0,
                direction: 1,
                min: -90.0 * deg,
                max: 210.0 * deg,
            },
            bend_lr_rad: Channel {
                units_per_count: 0.001,
                offset_counts: 0,
                direction: 1,
                min: -100.0 * deg,
                max: 100.0 * deg,
            },
        }
    }

    pub fn parse(file: &str, text: &str) -> Result<Self, CalibrationError> {
        let c: Self = toml::from_str(text).map_err(|e| CalibrationError::Invalid {
            file: file.into(),
            msg: e.to_string().trim_end().into(),
        })?;
        for (name, ch) in c.channels() {
            let bad = |msg: String| CalibrationError::Invalid {
                file: file.into(),
                msg: format!("[{name}] {msg}"),
            };
            if !(ch.units_per_count.is_finite() && ch.units_per_count != 0.0) {
                return Err(bad(format!(
                    "units_per_count = {} must be a non-zero number",
                    ch.units_per_count
                )));
            }
            if ch.direction != 1 && ch.direction != -1 {
                return Err(bad(format!("direction = {} must be 1 or -1", ch.direction)));
            }
            if !(ch.min.is_finite() && ch.max.is_finite() && ch.min < ch.max) {
                return Err(bad(format!(
                    "min = {} and max = {} must be numbers with min < max",
                    ch.min, ch.max
                )));
            }
        }
        Ok(c)
    }

    pub fn load(path: &std::path::Path) -> Result<Self, CalibrationError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| CalibrationError::Invalid {
            file: file.clone(),
            msg: format!("cannot read: {e}"),
        })?;
        Self::parse(&file, &text)
    }

    fn channels(&self) -> [(&'static str, &Channel); 4] {
        [
            ("insertion_mm", &self.insertion_mm),
            ("roll_rad", &self.roll_rad),
            ("bend_ud_rad", &self.bend_ud_rad),
            ("bend_lr_rad", &self.bend_lr_rad),
        ]
    }
}

/// Applies a calibration sample by sample, keeping the last good value per channel.
#[derive(Clone, Debug)]
pub struct Calibrator {
    pub calibration: Calibration,
    pub counters: CalibrationCounters,
    last: [f64; 4],
}

impl Calibrator {
    pub fn new(calibration: Calibration) -> Self {
        let last = calibration
            .channels()
            .map(|(_, c)| 0f64.clamp(c.min, c.max));
        Self {
            calibration,
            counters: CalibrationCounters::default(),
            last,
        }
    }

    pub fn apply(&mut self, s: &RigSample) -> ScopeInput {
        let counts = [
            s.insertion_counts,
            s.roll_counts,
            s.knob_ud_counts,
            s.knob_lr_counts,
        ];
        let mut out = [0.0; 4];
        for (k, (_, ch)) in self.calibration.channels().into_iter().enumerate() {
            let v = ch.direction as f64
                * (counts[k] as i64 - ch.offset_counts) as f64
                * ch.units_per_count;
            out[k] = if !v.is_finite() {
                self.counters.nonfinite[k] += 1;
                self.last[k]
            } else if v < ch.min || v > ch.max {
                self.counters.clamped[k] += 1;
                v.clamp(ch.min, ch.max)
            } else {
                v
            };
            self.last[k] = out[k];
        }
        ScopeInput {
            insertion_mm: out[0],
            roll_rad: out[1],
            bend_ud_rad: out[2],
            bend_lr_rad: out[3],
            buttons: s.buttons,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(i: i32, r: i32, ud: i32, lr: i32) -> RigSample {
        RigSample {
            insertion_counts: i,
            roll_counts: r,
            knob_ud_counts: ud,
            knob_lr_counts: lr,
            buttons: 3,
            status: 0,
        }
    }

    #[test]
    fn counts_become_units_with_offset_direction_and_clamps() {
        let mut c = Calibration::example();
        c.insertion_mm.offset_counts = 1000;
        c.bend_lr_rad.direction = -1;
        let mut cal = Calibrator::new(c);
        let s = cal.apply(&sample(26_000, 4096, 500, 200));
        assert!((s.insertion_mm - 250.0).abs() < 1e-12);
        assert!((s.roll_rad - std::f64::consts::TAU).abs() < 1e-12);
        assert!((s.bend_ud_rad - 0.5).abs() < 1e-12);
        assert!((s.bend_lr_rad + 0.2).abs() < 1e-12);
        assert_eq!(s.buttons, 3);
        // beyond the limits: clamped and counted
        let s = cal.apply(&sample(i32::MAX, 0, 10_000, -10_000));
        assert_eq!(s.insertion_mm, 1500.0);
        assert!((s.bend_ud_rad - 210f64.to_radians()).abs() < 1e-12);
        assert!((s.bend_lr_rad - 100f64.to_radians()).abs() < 1e-12);
        assert_eq!(cal.counters.clamped, [1, 0, 1, 1]);
        // below zero insertion
        let s = cal.apply(&sample(-5_000, 0, 0, 0));
        assert_eq!(s.insertion_mm, 0.0);
    }

    #[test]
    fn file_errors_are_named() {
        let good = toml::to_string(&Calibration::example()).unwrap();
        assert!(Calibration::parse("rig.toml", &good).is_ok());
        let bad = good.replace("direction = 1", "direction = 2");
        let e = Calibration::parse("rig.toml", &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("rig.toml") && e.contains("direction = 2"), "{e}");
        let e = Calibration::parse("rig.toml", "rig = 1")
            .unwrap_err()
            .to_string();
        assert!(e.contains("rig.toml"), "{e}");
    }

    #[test]
    fn nonfinite_results_keep_the_last_good_value() {
        let mut c = Calibration::example();
        c.insertion_mm.units_per_count = 1e308;
        c.insertion_mm.max = f64::MAX;
        let mut cal = Calibrator::new(c);
        let a = cal.apply(&sample(1, 0, 0, 0));
        assert_eq!(a.insertion_mm, 1e308);
        let b = cal.apply(&sample(1000, 0, 0, 0)); // 1e311 overflows to infinity
        assert_eq!(b.insertion_mm, 1e308);
        assert_eq!(cal.counters.nonfinite[0], 1);
    }
}
