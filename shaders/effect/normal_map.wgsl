// §4.3.3: the tangent-space normal map, unpacked to -1..1.
// Bound only when the scene enables it (src/render/shaders.rs); the disabled twin,
// effect/normal_map_off.wgsl, declares no texture, so none is bound.
@group(0) @binding(5) var t_normal: texture_2d<f32>;

fn sample_normal(uv: vec2<f32>) -> vec3<f32> {
    return textureSample(t_normal, samp, uv).xyz * 2.0 - 1.0;
}
