// §4.4: the gloss mask.
// Bound only when the scene enables it (src/render/shaders.rs); the disabled twin,
// effect/gloss_off.wgsl, declares no texture, so none is bound.
@group(0) @binding(6) var t_gloss: texture_2d<f32>;

fn sample_gloss(uv: vec2<f32>) -> f32 {
    return textureSample(t_gloss, samp, uv).r;
}
