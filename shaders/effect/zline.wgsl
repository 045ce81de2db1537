// §4.8: the oesophagus's tissue above the Z-line (the scene's own tissue, binding 2, is
// below it). Bound only when the scene enables it (src/render/shaders.rs); the disabled
// twin, effect/zline_off.wgsl, declares no texture, so none is bound.
@group(0) @binding(3) var t_oesophagus: texture_2d<f32>;

fn sample_oesophagus(uv: vec2<f32>) -> vec3<f32> {
    return textureSample(t_oesophagus, samp, uv).rgb;
}
