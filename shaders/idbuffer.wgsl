// The assessment's ID buffer (issue 14, src/render/idbuffer.rs): each pixel the index + 1 of
// the nearest triangle, with flags the CPU reads (src/assess/mod.rs has the same constants):
// bit 31 legible (near enough and facing the lens enough to be read), bit 30 nearer the lens
// than the collision threshold (red-out, as scene.wgsl's fs_collision decides it), bit 29
// the wall's outer side (the lumen's normals face into it: the lens is through the wall).

struct View {
    clip_from_world: mat4x4<f32>,
    // xyz: the lens, relative to the scene's origin (as the positions are)
    eye: vec4<f32>,
    // x: legible distance (mm), y: cosine of the legible angle, z: collision threshold (mm)
    limits: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

const LEGIBLE: u32 = 0x80000000u;
const NEAR: u32 = 0x40000000u;
const OUTSIDE: u32 = 0x20000000u;

struct In {
    @location(0) position: vec3<f32>,
    @location(1) id: u32,
    @location(2) normal: vec3<f32>,
};

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) @interpolate(flat) id: u32,
    @location(2) @interpolate(flat) normal: vec3<f32>,
};

@vertex
fn vs_id(i: In) -> Out {
    var o: Out;
    o.clip = view.clip_from_world * vec4<f32>(i.position, 1.0);
    o.world = i.position;
    o.id = i.id;
    o.normal = i.normal;
    return o;
}

@fragment
fn fs_id(o: Out) -> @location(0) u32 {
    let to_eye = view.eye.xyz - o.world;
    let d = max(length(to_eye), 1e-6);
    let facing = dot(o.normal, to_eye) / d;
    var v = o.id + 1u;
    if facing < 0.0 {
        v = v | OUTSIDE;
    } else if d <= view.limits.x && facing >= view.limits.y {
        v = v | LEGIBLE;
    }
    if d < view.limits.z {
        v = v | NEAR;
    }
    return v;
}
