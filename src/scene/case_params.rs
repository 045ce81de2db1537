//! The case's and the assessment's parameters as the scene file gives them (`[insufflation]`,
//! `[lens]`, `[peristalsis]`, `[lake]`, `[assessment]`) and the baked scene carries them
//! ([`super::SceneMeta`]); `crate::case` runs the first four over a session, `crate::assess`
//! judges by the last. Here, beside the scene file's parsing, so that neither the file nor the
//! bake reads a module above them (docs/ARCHITECTURE.md, "Layers").

use serde::{Deserialize, Serialize};

/// `[insufflation]`: what the air and suction buttons do to the stomach.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Insufflation {
    /// Distension at the session's start, 0 (collapsed) to 1 (fully distended).
    pub start: f64,
    /// How fast the air button distends, per second (1 = from collapsed to full in 1 s).
    pub air_per_s: f64,
    /// How fast suction collapses it, per second.
    pub suction_per_s: f64,
    /// The air the stomach loses by itself, per second.
    pub leak_per_s: f64,
    /// How much wider the stomach's lumen is at full distension than collapsed (0.3: 30%).
    pub widening: f64,
    /// Over how many mm past the junction the oesophagus gives way to the distending stomach.
    pub transition_mm: f64,
    /// How much of the folds' height (the rugae) is gone at full distension (0.8: a fifth
    /// of it stands).
    pub flatten: f64,
}

impl Default for Insufflation {
    fn default() -> Self {
        Self {
            start: 0.3,
            air_per_s: 0.12,
            suction_per_s: 0.25,
            leak_per_s: 0.004,
            widening: 0.3,
            transition_mm: 25.0,
            flatten: 0.8,
        }
    }
}

/// `[lens]`: a touch of the wall smears the lens, the water button washes it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lens {
    /// How fast the smear builds while the tip touches the wall, per second.
    pub soil_per_s: f64,
    /// How fast the water button clears it, per second.
    pub wash_per_s: f64,
}

impl Default for Lens {
    fn default() -> Self {
        Self {
            soil_per_s: 2.0,
            wash_per_s: 1.5,
        }
    }
}

/// `[peristalsis]`: a ring contraction travelling down the antrum to the pylorus.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Peristalsis {
    /// Where the wave starts and ends, arc length along the centre line (mm); by default
    /// from 90 mm before the pylorus to 5 mm before it where the mesh knows its pylorus (the
    /// phantom), else from 120 mm before the line's end to 30 mm before it.
    pub from_mm: Option<f64>,
    pub to_mm: Option<f64>,
    /// One wave every this many seconds (about three a minute).
    pub period_s: f64,
    /// How long a wave takes from start to end.
    pub travel_s: f64,
    /// How much of the lumen's radius the ring takes at its deepest (0.4: the radius shrinks
    /// to 60%).
    pub depth: f64,
    /// The ring's width along the line (mm, its Gaussian's σ).
    pub width_mm: f64,
}

impl Default for Peristalsis {
    fn default() -> Self {
        Self {
            from_mm: None,
            to_mm: None,
            period_s: 20.0,
            travel_s: 12.0,
            depth: 0.4,
            width_mm: 12.0,
        }
    }
}

/// `[lake]`: the gastric lake, fluid at the lowest part of the stomach with respect to
/// gravity (`[patient] down`); suction with the tip in it drains it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lake {
    /// How deep the fluid stands over the stomach's lowest point at the start, mm.
    pub level_mm: f64,
    /// How fast suction lowers it while the tip is under its surface, mm a second.
    pub suction_mm_per_s: f64,
}

impl Default for Lake {
    fn default() -> Self {
        Self {
            level_mm: 15.0,
            suction_mm_per_s: 2.0,
        }
    }
}

/// Everything of the case that changes over a session, as the scene lists it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CaseParams {
    pub insufflation: Option<Insufflation>,
    pub lens: Option<Lens>,
    pub peristalsis: Option<Peristalsis>,
    #[serde(default)]
    pub lake: Option<Lake>,
}

fn check(name: &str, v: f64, lo: f64, hi: f64) -> Result<(), String> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(format!("{name} = {v} must be in {lo}..{hi}"))
    }
}

impl CaseParams {
    pub fn validate(&self) -> Result<(), String> {
        if let Some(i) = &self.insufflation {
            check("[insufflation] start", i.start, 0.0, 1.0)?;
            check("[insufflation] air_per_s", i.air_per_s, 0.0, 10.0)?;
            check("[insufflation] suction_per_s", i.suction_per_s, 0.0, 10.0)?;
            check("[insufflation] leak_per_s", i.leak_per_s, 0.0, 10.0)?;
            check("[insufflation] widening", i.widening, 0.0, 1.0)?;
            check("[insufflation] transition_mm", i.transition_mm, 0.0, 500.0)?;
            check("[insufflation] flatten", i.flatten, 0.0, 1.0)?;
        }
        if let Some(l) = &self.lens {
            check("[lens] soil_per_s", l.soil_per_s, 0.0, 100.0)?;
            check("[lens] wash_per_s", l.wash_per_s, 0.0, 100.0)?;
        }
        if let Some(l) = &self.lake {
            check("[lake] level_mm", l.level_mm, 0.0, 200.0)?;
            check("[lake] suction_mm_per_s", l.suction_mm_per_s, 0.0, 100.0)?;
        }
        if let Some(p) = &self.peristalsis {
            check("[peristalsis] period_s", p.period_s, 0.5, 600.0)?;
            check("[peristalsis] travel_s", p.travel_s, 0.1, p.period_s)?;
            check("[peristalsis] depth", p.depth, 0.0, 0.8)?;
            check("[peristalsis] width_mm", p.width_mm, 0.5, 200.0)?;
            for (k, v) in [("from_mm", p.from_mm), ("to_mm", p.to_mm)] {
                if let Some(v) = v {
                    check(&format!("[peristalsis] {k}"), v, 0.0, 1e5)?;
                }
            }
            if let (Some(a), Some(b)) = (p.from_mm, p.to_mm)
                && a >= b
            {
                return Err(format!(
                    "[peristalsis] from_mm = {a} must be before to_mm = {b}: the wave runs down the antrum toward the pylorus"
                ));
            }
        }
        Ok(())
    }

    /// Does the wall move (a vertex attribute, a deforming pipeline, a mapped probe)?
    pub fn deforms(&self) -> bool {
        self.insufflation.is_some() || self.peristalsis.is_some()
    }
}

/// `[assessment]` in a scene file: the thresholds the report judges by.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// A force above this is one the patient would feel as discomfort, N.
    pub comfort_n: f64,
    /// Mucosa counts as seen only nearer the lens than this, mm...
    pub legible_mm: f64,
    /// ...and at most this far from face-on (the angle between the line of sight and the
    /// wall's normal), degrees.
    pub legible_deg: f64,
    /// A retroflexion: the head bent at least this much with the tip in the stomach.
    pub retroflexion_deg: f64,
    /// The cardia counts as inspected when at least this share of it was seen while
    /// retroflexed.
    pub cardia_inspected: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            comfort_n: 1.5,
            legible_mm: 40.0,
            legible_deg: 70.0,
            retroflexion_deg: 150.0,
            cardia_inspected: 0.5,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            ("comfort_n", self.comfort_n, 0.0, 20.0),
            ("legible_mm", self.legible_mm, 1.0, 500.0),
            ("legible_deg", self.legible_deg, 1.0, 89.0),
            ("retroflexion_deg", self.retroflexion_deg, 90.0, 270.0),
            ("cardia_inspected", self.cardia_inspected, 0.0, 1.0),
        ];
        for (k, v, lo, hi) in checks {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(format!("[assessment] {k} = {v} must be in {lo}..{hi}"));
            }
        }
        Ok(())
    }
}
