// The tissue of the GI tract as the scope camera sees it (thesis §4.9 step 3): lapped
// textures with two UV sets and a blend factor (§4.2.3-4.2.4), the tissue switched across the
// Z-line (§4.8), mucous (§4.5), Blinn-Phong (§3.2) with the normal map in tangent space
// (§4.3.3) masked by the gloss map (§4.4), the light at the tip with inverse-square falloff,
// and the §4.6 collision target. Each effect is an `override` constant fixed when the
// pipeline is made: a disabled effect's branch is folded away, never taken per fragment;
// and its texture is not even declared (src/render/shaders.rs composes this file after
// shaders/common.wgsl and the pieces in shaders/effect/ the scene enables).
// The CPU twins of the maths are in src/render/twin.rs.

override LAPPED: bool = true;
override NORMAL_MAP: bool = true;
override GLOSS: bool = true;
override MUCOUS: bool = true;
override ZLINE: bool = true;

// What the frame shows instead of the shading, for the tests that hold the GPU to the CPU
// twins (tests/render.rs): 0 the shading; 1 the §4.2.4 blend factor as interpolated; 2 the
// §4.8 Z-line weight; 3 the light's falloff over its value at the near clamp.
override DEBUG_VIEW: u32 = 0u;

@group(0) @binding(1) var samp: sampler;
@group(0) @binding(2) var t_oesophagus: texture_2d<f32>;
// the other textures (bindings 3 to 6) are declared by the effect pieces the scene enables:
// shaders/effect/*.wgsl

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv0: vec2<f32>,
    @location(4) uv1: vec2<f32>,
    @location(5) blend: f32,
    @location(6) mucous: f32,
    @location(7) zline_mm: f32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv0: vec2<f32>,
    @location(4) uv1: vec2<f32>,
    @location(5) blend: f32,
    @location(6) mucous: f32,
    @location(7) zline_mm: f32,
};

// §5.1's two-pass layout: the triangles off the patch borders are drawn from slim vertices
// without the second UV set and the blend factor (own patch only)
struct VertexSlim {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv0: vec2<f32>,
    @location(6) mucous: f32,
    @location(7) zline_mm: f32,
};

fn vertex_out(
    position: vec3<f32>,
    normal: vec3<f32>,
    tangent: vec4<f32>,
    uv0: vec2<f32>,
    uv1: vec2<f32>,
    blend: f32,
    mucous: f32,
    zline_mm: f32,
) -> VertexOut {
    var o: VertexOut;
    o.clip = frame.clip_from_world * vec4<f32>(position, 1.0);
    o.world = position;
    o.normal = normal;
    o.tangent = tangent;
    o.uv0 = uv0;
    o.uv1 = uv1;
    o.blend = blend;
    o.mucous = mucous;
    o.zline_mm = zline_mm;
    return o;
}

// the own patch only: the second UV set is the first, weighted 0
@vertex
fn vs_slim(v: VertexSlim) -> VertexOut {
    return vertex_out(v.position, v.normal, v.tangent, v.uv0, v.uv0, 1.0, v.mucous, v.zline_mm);
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    return vertex_out(v.position, v.normal, v.tangent, v.uv0, v.uv1, v.blend, v.mucous, v.zline_mm);
}

// §4.8: weight of the stomach texture; twin: scene::zline::zline_weight
fn zline_weight(coord_mm: f32, blend_mm: f32) -> f32 {
    if (blend_mm <= 0.0) {
        return select(0.0, 1.0, coord_mm >= 0.0);
    }
    let t = clamp(coord_mm / blend_mm + 0.5, 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

fn tissue(uv: vec2<f32>, w_stomach: f32) -> vec3<f32> {
    let oes = textureSample(t_oesophagus, samp, uv).rgb;
    if (!ZLINE) {
        return oes;
    }
    let sto = sample_stomach(uv);
    return mix(oes, sto, w_stomach);
}

fn shade(i: VertexOut) -> vec3<f32> {
    var w_stomach = 0.0;
    if (ZLINE) {
        w_stomach = zline_weight(i.zline_mm, frame.light.w);
    }
    // §4.2.4: the own patch's texture weighted by α, the neighbour's by 1 − α
    var albedo = tissue(i.uv0, w_stomach);
    if (LAPPED) {
        albedo = mix(tissue(i.uv1, w_stomach), albedo, i.blend);
    }
    // §4.5: mucous patches half mucous (sampled everywhere: textureSample needs uniform
    // control flow, and the patch flag varies per fragment)
    if (MUCOUS) {
        let m = sample_mucous(i.uv0);
        albedo = mix(albedo, m, select(0.0, 0.5, i.mucous > 0.5));
    }
    // §4.9 3(c)iii: N, T re-orthogonalised, B = N × T with the baked handedness
    var n = normalize(i.normal);
    if (NORMAL_MAP) {
        let t = normalize(i.tangent.xyz - n * dot(n, i.tangent.xyz));
        let b = cross(n, t) * i.tangent.w;
        let m = sample_normal(i.uv0);
        n = normalize(t * m.x + b * m.y + n * m.z);
    }
    let to_light = frame.camera.xyz - i.world;
    let d = length(to_light);
    let l = to_light / max(d, 1e-6);
    // the light is at the camera: V = L, H = L
    let h = l;
    let atten = frame.light.x * falloff(d, frame.light.y, frame.light.z);
    let diff = max(dot(n, l), 0.0);
    var spec = 0.0;
    if (diff > 0.0) {
        spec = pow(max(dot(n, h), 0.0), frame.specular.a);
    }
    if (GLOSS) {
        spec = spec * sample_gloss(i.uv0);
    }
    return frame.ambient.rgb * albedo
        + atten * (frame.diffuse.rgb * albedo * diff + frame.specular.rgb * spec);
}

// DEBUG_VIEW's value in red (the target is sRGB: the tests decode it)
fn debug_value(i: VertexOut) -> f32 {
    switch DEBUG_VIEW {
        case 1u: {
            return i.blend;
        }
        case 2u: {
            return zline_weight(i.zline_mm, frame.light.w);
        }
        default: {
            let d = distance(frame.camera.xyz, i.world);
            return falloff(d, frame.light.y, frame.light.z)
                / falloff(frame.light.y, frame.light.y, frame.light.z);
        }
    }
}

fn colour(i: VertexOut) -> vec4<f32> {
    if (DEBUG_VIEW != 0u) {
        return vec4<f32>(debug_value(i), 0.0, 0.0, 1.0);
    }
    return vec4<f32>(shade(i), 1.0);
}

@fragment
fn fs_main(i: VertexOut) -> @location(0) vec4<f32> {
    return colour(i);
}

struct TwoTargets {
    @location(0) colour: vec4<f32>,
    // §4.6: black where the fragment is nearer the camera than the threshold, else white
    @location(1) collision: vec4<f32>,
};

@fragment
fn fs_collision(i: VertexOut) -> TwoTargets {
    var o: TwoTargets;
    o.colour = colour(i);
    let near = distance(frame.camera.xyz, i.world) < frame.camera.w;
    o.collision = select(vec4<f32>(1.0), vec4<f32>(0.0, 0.0, 0.0, 1.0), near);
    return o;
}
