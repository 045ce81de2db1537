// §4.8: the stomach's tissue across the Z-line.
// Bound only when the scene enables it (src/render/shaders.rs); the disabled twin,
// effect/zline_off.wgsl, declares no texture, so none is bound.
@group(0) @binding(3) var t_stomach: texture_2d<f32>;

fn sample_stomach(uv: vec2<f32>) -> vec3<f32> {
    return textureSample(t_stomach, samp, uv).rgb;
}
