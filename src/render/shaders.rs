//! The WGSL the renderer loads, composed from the files in shaders/ by concatenation (WGSL has
//! no include). The tissue shader is the prelude (common.wgsl), one piece per texture effect
//! (shaders/effect/: the effect's texture and its sampling function, or, when the scene does
//! not enable it, a stub that declares no texture), then scene.wgsl. So a disabled effect has
//! no texture bound and, with the pipeline's `override` constants, no branch per fragment.

use crate::scene::file::{Effect, Effects};

const COMMON: &str = include_str!("../../shaders/common.wgsl");
const SCENE: &str = include_str!("../../shaders/scene.wgsl");
const TUBE: &str = include_str!("../../shaders/tube.wgsl");
const LAKE: &str = include_str!("../../shaders/lake.wgsl");
/// The lens post pass (distortion, vignette); stands alone.
pub const POST: &str = include_str!("../../shaders/post.wgsl");

/// An effect with a texture of its own: the effect, its texture's binding in group 0, the
/// piece when enabled and when disabled.
pub struct TexturePiece {
    pub effect: Effect,
    pub binding: u32,
    pub on: &'static str,
    pub off: &'static str,
}

/// A [`TexturePiece`] for `Effect::$effect` at `binding`, its pieces
/// `shaders/effect/{$file}.wgsl` and `{$file}_off.wgsl`.
macro_rules! piece {
    ($effect:ident, $binding:literal, $file:literal) => {
        TexturePiece {
            effect: Effect::$effect,
            binding: $binding,
            on: include_str!(concat!("../../shaders/effect/", $file, ".wgsl")),
            off: include_str!(concat!("../../shaders/effect/", $file, "_off.wgsl")),
        }
    };
}

/// The effects that bind a texture, in binding order (the scene's own tissue, binding 2, is
/// always bound; the Z-line adds the oesophagus's above it).
pub const TEXTURE_PIECES: [TexturePiece; 4] = [
    piece!(Zline, 3, "zline"),
    piece!(Mucous, 4, "mucous"),
    piece!(NormalMap, 5, "normal_map"),
    piece!(Gloss, 6, "gloss"),
];

/// The lesions' piece (a uniform at binding 7) when the scene places any, and its stub.
pub const LESIONS_ON: &str = include_str!("../../shaders/effect/lesions.wgsl");
pub const LESIONS_OFF: &str = include_str!("../../shaders/effect/lesions_off.wgsl");
/// The binding of the lesions' uniform in group 0.
pub const LESIONS_BINDING: u32 = 7;

/// The tissue shader for a scene's effects, with the lesions' piece when it places any.
pub fn scene(effects: &Effects, lesions: bool) -> String {
    let mut s = String::from(COMMON);
    for p in &TEXTURE_PIECES {
        s.push_str(if effects.has(p.effect) { p.on } else { p.off });
    }
    s.push_str(if lesions { LESIONS_ON } else { LESIONS_OFF });
    s.push_str(SCENE);
    s
}

/// The tube's shader (§4.7).
pub fn tube() -> String {
    format!("{COMMON}{TUBE}")
}

/// The gastric lake's surface (issue 13).
pub fn lake() -> String {
    format!("{COMMON}{LAKE}")
}

/// Every file of shaders/ that [`scene`], [`tube`] and [`POST`] use (for the test that no
/// WGSL file is left out of the validation).
pub const FILES: [&str; 16] = [
    "common.wgsl",
    "idbuffer.wgsl",
    "scene.wgsl",
    "tube.wgsl",
    "lake.wgsl",
    "post.wgsl",
    "effect/zline.wgsl",
    "effect/zline_off.wgsl",
    "effect/mucous.wgsl",
    "effect/mucous_off.wgsl",
    "effect/normal_map.wgsl",
    "effect/normal_map_off.wgsl",
    "effect/gloss.wgsl",
    "effect/gloss_off.wgsl",
    "effect/lesions.wgsl",
    "effect/lesions_off.wgsl",
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disabled_effect_declares_no_texture() {
        let none = Effects {
            enabled: vec![],
            defaulted: false,
        };
        let s = scene(&none, false);
        for t in ["t_oesophagus", "t_mucous", "t_normal", "t_gloss"] {
            assert!(!s.contains(t), "{t} declared with every effect off");
        }
        // the scene's own tissue is always bound: every mesh is textured
        assert!(s.contains("@binding(2) var t_tissue"));
        let all = Effects {
            defaulted: false,
            enabled: Effect::ALL.to_vec(),
        };
        let s = scene(&all, false);
        // no lesion placed: no uniform for them
        assert!(!s.contains("var<uniform> lesions"));
        assert!(scene(&all, true).contains("@binding(7) var<uniform> lesions"));
        for (p, t) in TEXTURE_PIECES
            .iter()
            .zip(["t_oesophagus", "t_mucous", "t_normal", "t_gloss"])
        {
            assert!(
                s.contains(&format!("@binding({}) var {t}", p.binding)),
                "{t} at {}",
                p.binding
            );
        }
    }
}
