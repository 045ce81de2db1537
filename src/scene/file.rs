//! Scene files (TOML): which mesh or phantom, the seed, and every bake and shading parameter,
//! including which effects the scene enables. Unknown keys are errors, so a typo is reported
//! with its line instead of silently falling back to a default.

use crate::scene::centerline::CenterlineParams;
use crate::scene::lapped::LappedParams;
use crate::scene::phantom::PhantomParams;
use crate::scene::textures::TextureParams;
use crate::scene::topology::Orientation;
use crate::scene::zline::ZlineParams;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The built-in scene: the phantom with every effect on.
pub const DEFAULT_SCENE: &str = include_str!("../../assets/scenes/phantom.toml");

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {msg}")]
    Toml { file: String, msg: String },
    #[error("{file}: {msg}")]
    Invalid { file: String, msg: String },
}

/// A mesh from a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSource {
    /// OFF, OBJ, STL or ESFF; relative to the scene file.
    pub path: String,
    /// Merge coincident vertices (default: only for STL, which has no shared vertices).
    pub weld: Option<bool>,
    /// Weld distance as a fraction of the bounding-box diagonal.
    #[serde(default = "default_weld")]
    pub weld_tolerance: f64,
    #[serde(default)]
    pub orientation: Orientation,
    /// Split every edge longer than this at bake, onto the round wall its normals imply
    /// (issue 21: a coarse mesh's silhouettes drew straight runs of 40-64 px at 1280×1024);
    /// 0 keeps the mesh as it is.
    #[serde(default = "default_max_edge")]
    pub max_edge_mm: f64,
}

fn default_weld() -> f64 {
    1e-6
}

fn default_max_edge() -> f64 {
    2.0
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MucousParams {
    /// §4.5: chance that a patch carries mucous.
    pub probability: f64,
}

impl Default for MucousParams {
    fn default() -> Self {
        Self { probability: 0.04 }
    }
}

/// Blinn-Phong material (§3.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    pub ambient: [f32; 3],
    pub diffuse: [f32; 3],
    pub specular: [f32; 3],
    /// Shininess η (the thesis shows 24 and 40).
    pub shininess: f32,
    /// Which gloss map masks the sharp glints: 1 or 2 (§4.4).
    pub gloss_map: u8,
    /// The scene's own tissue, where no Z-line says otherwise: every mesh is textured.
    pub tissue: Tissue,
    /// The wet film's broad sheen where the wall faces the lens: strength and shininess.
    pub sheen: f32,
    pub sheen_shininess: f32,
    /// How much of the tissue a mucous film hides where it is thickest, 0 to 1.
    pub mucous_opacity: f32,
}

/// A tissue with a texture of its own.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Tissue {
    #[default]
    Stomach,
    Oesophagus,
}

impl Material {
    /// The texture of the scene's own tissue: the stomach's below a Z-line (the oesophagus's
    /// is then the other one), else the material's tissue.
    pub fn tissue_texture(&self, effects: &Effects) -> &'static str {
        use crate::scene::textures::{OESOPHAGUS, STOMACH};
        match (effects.has(Effect::Zline), self.tissue) {
            (false, Tissue::Oesophagus) => OESOPHAGUS,
            _ => STOMACH,
        }
    }
}

impl Default for Material {
    fn default() -> Self {
        Self {
            // the light scattered in the lumen: very little, the tip's lamp is the light (the
            // exposure's gain multiplies it: more lifted the far lumen to the near wall's level)
            ambient: [0.0004, 0.0003, 0.0003],
            diffuse: [1.0, 1.0, 1.0],
            // the wet film's highlights: brighter than the lit tissue, so they clip to white
            specular: [8.0, 8.0, 8.0],
            shininess: 200.0,
            gloss_map: 1,
            tissue: Tissue::Stomach,
            // a faint broad sheen: a strong one painted the near wall milky white
            sheen: 0.02,
            sheen_shininess: 20.0,
            mucous_opacity: 0.5,
        }
    }
}

/// Effects a scene can enable; anything not listed costs nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Effect {
    LappedBlending,
    NormalMap,
    Gloss,
    Mucous,
    Zline,
    Tube,
    Redout,
    LensDistortion,
    Vignette,
    /// The video processor's automatic exposure (src/render/exposure.rs).
    AutoExposure,
    /// Gastric folds baked into any mesh as geometry (src/scene/rugae.rs, `[rugae]`).
    Rugae,
    /// The video processor (issue 21, shaders/post.wgsl): the sensor's noise, changing every
    /// frame.
    SensorNoise,
    /// The video processor's edge enhancement (an unsharp mask).
    Sharpen,
    /// The wide-angle lens's colour fringes, growing toward the rim.
    ChromaticAberration,
}

impl Effect {
    pub const ALL: [Effect; 14] = [
        Effect::LappedBlending,
        Effect::NormalMap,
        Effect::Gloss,
        Effect::Mucous,
        Effect::Zline,
        Effect::Tube,
        Effect::Redout,
        Effect::LensDistortion,
        Effect::Vignette,
        Effect::AutoExposure,
        Effect::Rugae,
        Effect::SensorNoise,
        Effect::Sharpen,
        Effect::ChromaticAberration,
    ];
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Effects {
    pub enabled: Vec<Effect>,
    /// The scene file names no `[effects]`: these are the defaults, not the scene's choice
    /// (an effect the mesh cannot have, the Z-line without a known junction, is then left
    /// out with a note instead of failing the bake).
    #[serde(skip)]
    pub defaulted: bool,
}

impl Default for Effects {
    /// Every frame effect; not `rugae`, the folds baked into a mesh, which the phantom has of
    /// its own (a scene file without `[effects]` got them twice).
    fn default() -> Self {
        Self {
            enabled: Effect::ALL
                .into_iter()
                .filter(|e| *e != Effect::Rugae)
                .collect(),
            defaulted: true,
        }
    }
}

impl Effects {
    pub fn has(&self, e: Effect) -> bool {
        self.enabled.contains(&e)
    }
}

/// A scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Drives every random choice (patch order and frames, mucous, textures).
    #[serde(default)]
    pub seed: u64,
    pub mesh: Option<MeshSource>,
    pub phantom: Option<PhantomParams>,
    #[serde(default)]
    pub lapped: LappedParams,
    #[serde(default)]
    pub mucous: MucousParams,
    #[serde(default)]
    pub centerline: CenterlineParams,
    #[serde(default)]
    pub zline: ZlineParams,
    #[serde(default)]
    pub rugae: crate::scene::rugae::RugaeParams,
    #[serde(default)]
    pub material: Material,
    #[serde(default)]
    pub textures: TextureParams,
    #[serde(default)]
    pub effects: Effects,
    /// The lesions of the case (issue 13 §1): geometry or colour on the wall.
    #[serde(default)]
    pub lesions: Vec<crate::scene::lesions::Lesion>,
    /// How hard each region of the wall pushes back (issue 13 §2).
    #[serde(default)]
    pub stiffness: Stiffness,
    /// How the patient lies (which way gravity pulls).
    #[serde(default)]
    pub patient: crate::scene::lesions::Patient,
    /// What the air and suction buttons do (issue 13 §2); absent: the stomach never moves.
    pub insufflation: Option<crate::scene::case_params::Insufflation>,
    /// The lens's smear and wash; absent: the lens stays clean.
    pub lens: Option<crate::scene::case_params::Lens>,
    /// A ring contraction down the antrum; absent: none.
    pub peristalsis: Option<crate::scene::case_params::Peristalsis>,
    /// The gastric lake; absent: a dry stomach.
    pub lake: Option<crate::scene::case_params::Lake>,
    /// The thresholds a session's report judges by (issue 14).
    #[serde(default)]
    pub assessment: crate::scene::case_params::Params,
}

impl SceneFile {
    /// What changes over a session, as this scene lists it.
    pub fn case(&self) -> crate::scene::case_params::CaseParams {
        crate::scene::case_params::CaseParams {
            insufflation: self.insufflation,
            lens: self.lens,
            peristalsis: self.peristalsis,
            lake: self.lake,
        }
    }
}

/// The wall's stiffness per region, N/mm: a region not given takes the daemon's
/// `[force] stiffness_n_per_mm`. The regions come from the anatomy (the gastro-oesophageal
/// junction's position along the centre line, and the lesions' footprints), never from an
/// effect: a scene without the Z-line effect still has an oesophagus and a stomach.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Stiffness {
    pub oesophagus_n_per_mm: Option<f64>,
    pub stomach_n_per_mm: Option<f64>,
    pub lesion_n_per_mm: Option<f64>,
}

/// The stiffest wall a scene may ask for: 15 mm of it reach the force limit of any rig.
pub const MAX_STIFFNESS_N_PER_MM: f64 = 5.0;

impl Stiffness {
    /// Each region's stiffness (indexed by `scene::regions::Region`), the default where the
    /// scene gives none.
    pub fn resolve(&self, default_n_per_mm: f64) -> [f64; 3] {
        [
            self.oesophagus_n_per_mm.unwrap_or(default_n_per_mm),
            self.stomach_n_per_mm.unwrap_or(default_n_per_mm),
            self.lesion_n_per_mm.unwrap_or(default_n_per_mm),
        ]
    }

    pub fn validate(&self) -> Result<(), String> {
        for (k, v) in [
            ("oesophagus_n_per_mm", self.oesophagus_n_per_mm),
            ("stomach_n_per_mm", self.stomach_n_per_mm),
            ("lesion_n_per_mm", self.lesion_n_per_mm),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && (0.0..=MAX_STIFFNESS_N_PER_MM).contains(&v))
            {
                return Err(format!(
                    "[stiffness] {k} = {v} must be in 0..{MAX_STIFFNESS_N_PER_MM} N/mm"
                ));
            }
        }
        Ok(())
    }
}

/// A parsed scene and the folder its relative paths start from.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub file: SceneFile,
    pub base_dir: PathBuf,
    /// Where it came from, for messages.
    pub name: String,
}

/// A configuration file from disk (the scene file, the daemon's configuration): its name for
/// messages, its text, and the folder its relative paths are taken from.
pub fn read_file(path: &Path) -> Result<(String, String, &Path), ConfigError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        file: name.clone(),
        source,
    })?;
    Ok((name, text, path.parent().unwrap_or(Path::new("."))))
}

/// Read a configuration file's TOML as `T` (the scene file, the daemon's configuration),
/// finding every mistake in one run: a mistake's line (or an unknown table) is taken out and
/// the text read again, up to 32 mistakes. None where not even the rest could be read.
pub fn read_toml<T: serde::de::DeserializeOwned>(text: &str) -> (Option<T>, Vec<String>) {
    let mut errors: Vec<String> = Vec::new();
    let mut text = text.to_string();
    // the keys whose lines were taken out: a table that then misses one of them is the same
    // mistake again, not a second one (an unknown effect's name made `[effects]` miss
    // `enabled`)
    let mut taken: Vec<String> = Vec::new();
    for _ in 0..64 {
        match toml::from_str::<T>(&text) {
            Ok(f) => return (Some(f), errors),
            Err(e) => {
                let again = taken
                    .iter()
                    .any(|k| e.message() == format!("missing field `{k}`"));
                if !again {
                    errors.push(e.to_string().trim_end().into());
                }
                let more = errors.len() < 32
                    && e.span()
                        .is_some_and(|sp| take_out(&mut text, sp, &mut taken));
                if !more {
                    break;
                }
            }
        }
    }
    (None, errors)
}

/// Comment out what a TOML error points at (the key's line, a value's lines, or a whole
/// unknown table), so that the rest of the file is still read and its other mistakes found.
/// False when there is nothing left to take out there.
fn take_out(text: &mut String, span: std::ops::Range<usize>, taken: &mut Vec<String>) -> bool {
    let start = text[..span.start.min(text.len())]
        .rfind('\n')
        .map_or(0, |i| i + 1);
    let first = text[start..].lines().next().unwrap_or("").trim_start();
    if first.starts_with('#') || first.is_empty() {
        return false;
    }
    if let Some((key, _)) = first.split_once('=') {
        taken.push(key.trim().trim_matches('"').to_string());
    }
    // a table header: the table and its keys, up to the next header
    let end = if first.starts_with('[') {
        let mut at = start
            + text[start..]
                .find('\n')
                .map_or(text.len() - start, |i| i + 1);
        while at < text.len() && !text[at..].trim_start().starts_with('[') {
            at += text[at..].find('\n').map_or(text.len() - at, |i| i + 1);
        }
        at
    } else {
        let e = span.end.max(span.start).min(text.len());
        e + text[e..].find('\n').unwrap_or(text.len() - e)
    };
    let cut: String = text[start..end]
        .split_inclusive('\n')
        .map(|l| format!("#{l}"))
        .collect();
    text.replace_range(start..end, &cut);
    true
}

impl Scene {
    /// Parse scene TOML; `name` is used in messages.
    pub fn parse(name: &str, text: &str, base_dir: &Path) -> Result<Self, ConfigError> {
        // every mistake of the file in one error, one line each, as the daemon's configuration
        // (TOML's own first, then the values of what the rest of the file gave)
        let (file, toml_errors) = read_toml::<SceneFile>(text);
        let joined = |errors: Vec<String>| errors.join(&format!("\n{name}: "));
        let Some(file) = file else {
            return Err(ConfigError::Toml {
                file: name.to_string(),
                msg: joined(toml_errors),
            });
        };
        let toml_mistakes = toml_errors.len();
        let mut errors: Vec<String> = toml_errors;
        let mut invalid = |msg: String| errors.push(msg);
        if file.mesh.is_some() && file.phantom.is_some() {
            invalid("give either [mesh] or [phantom], not both".into());
        }
        let l = &file.lapped;
        if !(0.0..90.0).contains(&l.angle_tolerance_deg) {
            invalid(format!(
                "[lapped] angle_tolerance_deg = {} must be in 0..90",
                l.angle_tolerance_deg
            ));
        }
        if !(l.texels_per_mm > 0.0 && l.texels_per_mm.is_finite()) {
            invalid("[lapped] texels_per_mm must be a positive number".into());
        }
        if l.blend_rings > 2 {
            invalid(format!(
                "[lapped] blend_rings = {} must be 0, 1 or 2",
                l.blend_rings
            ));
        }
        if !(0.0..=1.0).contains(&file.mucous.probability) {
            invalid("[mucous] probability must be in 0..1".into());
        }
        let r = &file.rugae;
        if !(r.height_mm >= 0.0 && r.height_mm.is_finite()) {
            invalid(format!(
                "[rugae] height_mm = {} must be a number of 0 or more",
                r.height_mm
            ));
        }
        if !(r.spacing_mm > 0.0 && r.spacing_mm.is_finite()) {
            invalid(format!(
                "[rugae] spacing_mm = {} must be a positive number",
                r.spacing_mm
            ));
        }
        if !(0.0..=1.0).contains(&r.distension) {
            invalid(format!(
                "[rugae] distension = {} must be in 0..1 (0 collapsed, 1 flat)",
                r.distension
            ));
        }
        if !(file.centerline.step_mm > 0.0 && file.centerline.sample_mm > 0.0) {
            invalid("[centerline] step_mm and sample_mm must be positive".into());
        }
        if !(4..=8192).contains(&file.textures.size) {
            invalid(format!(
                "[textures] size = {} must be in 4..8192",
                file.textures.size
            ));
        }
        if !(1..=2).contains(&file.material.gloss_map) {
            invalid("[material] gloss_map must be 1 or 2".into());
        }
        if let Err(e) = file.stiffness.validate() {
            invalid(e);
        }
        if let Err(e) = file.patient.validate() {
            invalid(e);
        }
        if let Err(e) = file.assessment.validate() {
            invalid(e);
        }
        if let Err(e) = file.case().validate() {
            invalid(e);
        }
        if file.lesions.len() > crate::scene::lesions::MAX_LESIONS {
            invalid(format!(
                "{} [[lesions]]: a scene places at most {}",
                file.lesions.len(),
                crate::scene::lesions::MAX_LESIONS
            ));
        }
        for (k, l) in file.lesions.iter().enumerate() {
            if let Err(e) = l.validate(k) {
                invalid(e);
            }
        }
        if let Some(p) = &file.phantom
            && !(200..=20_000_000).contains(&p.triangles)
        {
            invalid(format!(
                "[phantom] triangles = {} must be in 200..20000000",
                p.triangles
            ));
        }
        if toml_mistakes > 0 {
            return Err(ConfigError::Toml {
                file: name.to_string(),
                msg: joined(errors),
            });
        }
        if !errors.is_empty() {
            return Err(ConfigError::Invalid {
                file: name.to_string(),
                msg: joined(errors),
            });
        }
        Ok(Self {
            file,
            base_dir: base_dir.to_path_buf(),
            name: name.to_string(),
        })
    }

    /// Read a scene file from disk.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let (name, text, base) = read_file(path)?;
        Self::parse(&name, &text, base)
    }

    /// A scene from what a user names: `phantom`, a scene file (.toml) or a mesh file,
    /// with the phantom's size overridden when `triangles` is given. Relative paths are
    /// taken from `base_dir`.
    pub fn from_source(
        input: &str,
        triangles: Option<usize>,
        base_dir: &Path,
    ) -> Result<Self, ConfigError> {
        let invalid = |msg: String| ConfigError::Invalid {
            file: input.to_string(),
            msg,
        };
        let mut s = if input == "phantom" {
            Self::builtin()
        } else {
            let p = base_dir.join(input);
            if !p.exists() {
                return Err(invalid(
                    "no such file (give a scene .toml, a mesh .off/.obj/.stl/.esff, a baked .ebscene, or `phantom`)"
                        .into(),
                ));
            }
            if p.extension().and_then(|e| e.to_str()) == Some("toml") {
                Self::load(&p)?
            } else {
                Self::for_mesh(&p)
            }
        };
        if let Some(n) = triangles {
            if s.file.mesh.is_some() {
                return Err(invalid(
                    "a triangle count applies to the phantom, but this names a mesh file".into(),
                ));
            }
            if !(200..=20_000_000).contains(&n) {
                return Err(invalid(format!("triangles = {n} must be in 200..20000000")));
            }
            s.file
                .phantom
                .get_or_insert_with(Default::default)
                .triangles = n;
        }
        Ok(s)
    }

    /// The built-in phantom scene.
    pub fn builtin() -> Self {
        Self::parse("builtin:phantom", DEFAULT_SCENE, Path::new("."))
            .expect("the built-in scene parses")
    }

    /// A scene around a bare mesh file: defaults, and no Z-line (a mesh has no known junction).
    pub fn for_mesh(path: &Path) -> Self {
        let mut s = Self::builtin();
        s.file.phantom = None;
        s.file.mesh = Some(MeshSource {
            path: path.display().to_string(),
            weld: None,
            weld_tolerance: default_weld(),
            orientation: Orientation::Auto,
            max_edge_mm: default_max_edge(),
        });
        s.file.effects.enabled.retain(|e| *e != Effect::Zline);
        s.base_dir = PathBuf::from(".");
        s.name = path.display().to_string();
        s
    }

    pub fn resolve(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_parses_with_every_effect() {
        let s = Scene::builtin();
        assert!(s.file.phantom.is_some());
        // every effect but the folds baked into a mesh: the phantom's are its own geometry
        // ([phantom] rugae_mm)
        for e in Effect::ALL {
            assert_eq!(s.file.effects.has(e), e != Effect::Rugae, "{e:?}");
        }
    }

    #[test]
    fn a_scene_without_effects_gets_every_frame_effect_but_not_the_baked_folds() {
        let s = Scene::parse("s.toml", "[phantom]\n", Path::new(".")).unwrap();
        for e in Effect::ALL {
            assert_eq!(s.file.effects.has(e), e != Effect::Rugae, "{e:?}");
        }
    }

    /// What parsing `text` as the scene file s.toml refuses, as a user reads it.
    fn mistakes(text: &str) -> String {
        Scene::parse("s.toml", text, Path::new("."))
            .unwrap_err()
            .to_string()
    }

    /// Issue 22: the scene file is read as the daemon's configuration is: every mistake in
    /// one run, TOML's own (with their lines) and the values out of range alike.
    #[test]
    fn every_mistake_of_a_scene_file_is_named_in_one_run() {
        let e = mistakes("[lapped]\nangle_tolerance = 3\n[nonsense]\nx = 1\n");
        assert!(e.contains("angle_tolerance") && e.contains("line 2"), "{e}");
        assert!(e.contains("nonsense") && e.contains("line 3"), "{e}");
        assert_eq!(e.matches("s.toml: ").count(), 2, "{e}");
        let e = mistakes(
            "[lapped]\nblend_rings = 3\n[textures]\nsize = 2\n[mucous]\nprobability = 2\n",
        );
        for key in ["blend_rings", "[textures] size", "[mucous] probability"] {
            assert!(e.contains(key), "{key}: {e}");
        }
        assert_eq!(e.lines().count(), 3, "{e}");
        // an unknown effect is one mistake: the table it leaves without `enabled` is not a
        // second (it was one more, "missing field `enabled`", pointing at `[effects]`)
        let e = mistakes("[effects]\nenabled = [\"lapped-blending\", \"glos\"]\n");
        assert!(e.contains("glos") && e.contains("line 2"), "{e}");
        assert!(!e.contains("missing field"), "{e}");
        assert_eq!(e.matches("s.toml: ").count(), 1, "{e}");
        // a TOML mistake does not hide a value's
        let e = mistakes("[lapped]\nangle_tolerance = 3\nblend_rings = 3\n");
        assert!(
            e.contains("angle_tolerance") && e.contains("blend_rings"),
            "{e}"
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        for (text, says) in [
            (
                "seed = 1\n[lapped]\nangle_tolerance = 3\n",
                &["s.toml", "angle_tolerance", "line 3"][..],
            ),
            ("[effects]\nenabled = [\"sparkles\"]\n", &["sparkles"]),
            ("[mesh]\npath = \"a.off\"\n[phantom]\n", &["not both"]),
            ("[lapped]\nblend_rings = 3\n", &["blend_rings"]),
        ] {
            let e = mistakes(text);
            assert!(says.iter().all(|w| e.contains(w)), "{text:?}: {e}");
        }
    }
}
