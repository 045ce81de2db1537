// The prelude of the tissue and tube shaders (src/render/shaders.rs puts it first): the
// frame's uniform and the light at the tip. WGSL has no include; the composition is plain
// concatenation, and tests/render.rs validates every composition with naga.

struct Frame {
    clip_from_world: mat4x4<f32>,
    // xyz: camera (= light) position in the world, mm; w: collision threshold, mm
    camera: vec4<f32>,
    // x: light intensity, y: near clamp (mm), z: falloff reference distance (mm), w: Z-line blend (mm)
    light: vec4<f32>,
    ambient: vec4<f32>,
    diffuse: vec4<f32>,
    // rgb: specular colour, a: shininess η
    specular: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

// the light at the tip: inverse square, clamped near the lens; twin: render::twin::falloff
fn falloff(d_mm: f32, near_mm: f32, ref_mm: f32) -> f32 {
    let d = max(d_mm, near_mm);
    return (ref_mm * ref_mm) / (d * d);
}
