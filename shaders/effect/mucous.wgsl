// §4.5: the mucous texture.
// Bound only when the scene enables it (src/render/shaders.rs); the disabled twin,
// effect/mucous_off.wgsl, declares no texture, so none is bound.
@group(0) @binding(4) var t_mucous: texture_2d<f32>;

fn sample_mucous(uv: vec2<f32>) -> vec4<f32> {
    return textureSample(t_mucous, samp, uv);
}
