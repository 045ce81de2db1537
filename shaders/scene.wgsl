// The tissue of the GI tract as the scope camera sees it (thesis §4.9 step 3): lapped
// textures with two UV sets and a blend factor (§4.2.3-4.2.4), the tissue switched across the
// Z-line (§4.8), mucous (§4.5), Blinn-Phong (§3.2) with the normal map in tangent space
// (§4.3.3) masked by the gloss map (§4.4), the light at the tip with inverse-square falloff,
// and the §4.6 collision target; beyond it, the wet sheen, translucent mucous and the video
// processor's exposure (shaders/common.wgsl). Each effect is an `override` constant fixed when the
// pipeline is made: a disabled effect's branch is folded away, never taken per fragment;
// and its texture is not even declared (src/render/shaders.rs composes this file after
// shaders/common.wgsl and the pieces in shaders/effect/ the scene enables).
// The CPU twins of the maths are in src/render/twin.rs.

override LAPPED: bool = true;
override NORMAL_MAP: bool = true;
override GLOSS: bool = true;
override MUCOUS: bool = true;
override ZLINE: bool = true;
// the part's triangles lie where a lesion's colour reaches (shaders/effect/lesions.wgsl),
// and which lesion that is (255: every one; the part's triangles reach more than one)
override LESIONS: bool = false;
override LESION_ONLY: u32 = 255u;
// the tissue where ZLINE is folded away is the oesophagus's squamous lining (a part wholly
// above the Z-line's band, or a scene whose own tissue is the oesophagus): smoother, fewer
// droplets (issue 21)
override SQUAMOUS: bool = false;
// past the pylorus the duodenum's lining (issue 21), from DUODENUM_MM on in the vertices'
// Z-line coordinate (SceneMeta::duodenum_from_zline_mm); DUODENUM only for the parts that
// reach it (src/render/layout.rs splits the parts at DUODENUM_MM: the stomach's fragments
// never weigh it)
override DUODENUM: bool = false;
override DUODENUM_MM: f32 = 1e9;

// What the frame shows instead of the shading, for the tests that hold the GPU to the CPU
// twins (tests/render.rs): 0 the shading; 1 the §4.2.4 blend factor as interpolated; 2 the
// §4.8 Z-line weight; 3 the light's falloff over its value at the near clamp; 4 the lighting
// (falloff, diffuse, wet specular, exposure) of white tissue, red channel; 5 the bumped normal
// of the own patch, 6 its gloss map, 7 the blended shading normal (each N·L or the value).
override DEBUG_VIEW: u32 = 0u;

@group(0) @binding(1) var samp: sampler;
// the scene's own tissue (stomach unless its [material] says otherwise): every mesh is textured
@group(0) @binding(2) var t_tissue: texture_2d<f32>;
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

// The moving wall (issue 13): each vertex's offset from its centre-line point (xyz) and that
// point's arc length (w), in a second vertex buffer only a scene with insufflation or
// peristalsis uploads
struct DeformIn {
    @location(8) offset_arc: vec4<f32>,
    // the fold's height here over the distance from the line (0 off the folds)
    @location(9) fold: f32,
};

fn deform_smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    if (e0 == e1) {
        return select(0.0, 1.0, x >= e0);
    }
    let t = clamp((x - e0) / (e1 - e0), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

// how far the wall at arc `s` stands from the centre line, over its rest distance; twin:
// case::Shape::scale
fn deform_scale(s: f32) -> f32 {
    let w = deform_smoothstep(frame.shape.y, frame.shape.y + frame.shape.z, s);
    let d = (s - frame.ring.x) / frame.ring.z;
    let ring = frame.ring.y * exp(-0.5 * d * d);
    return clamp((1.0 + frame.shape.x * w) * (1.0 - ring), 0.2, 2.0);
}

// the wall scaled about its centre-line point, and a fold's height flattened by
// `frame.shape.w` of it; twin: case::Deform::from_rest_folded
fn deformed(position: vec3<f32>, d: DeformIn) -> vec3<f32> {
    let k = deform_scale(d.offset_arc.w) * (1.0 + d.fold * frame.shape.w);
    return position + d.offset_arc.xyz * (k - 1.0);
}

@vertex
fn vs_main_deformed(v: VertexIn, d: DeformIn) -> VertexOut {
    return vertex_out(deformed(v.position, d), v.normal, v.tangent, v.uv0, v.uv1, v.blend, v.mucous, v.zline_mm);
}

@vertex
fn vs_slim_deformed(v: VertexSlim, d: DeformIn) -> VertexOut {
    return vertex_out(deformed(v.position, d), v.normal, v.tangent, v.uv0, v.uv0, 1.0, v.mucous, v.zline_mm);
}

// §4.8: weight of the stomach texture; twin: scene::zline::zline_weight
fn zline_weight(coord_mm: f32, blend_mm: f32) -> f32 {
    if (blend_mm <= 0.0) {
        return select(0.0, 1.0, coord_mm >= 0.0);
    }
    let t = clamp(coord_mm / blend_mm + 0.5, 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

// §4.8: below the Z-line the scene's tissue, above it the oesophagus's
fn tissue(uv: vec2<f32>, w_stomach: f32) -> vec3<f32> {
    let own = textureSample(t_tissue, samp, uv).rgb;
    if (!ZLINE) {
        return own;
    }
    return mix(sample_oesophagus(uv), own, w_stomach);
}

// §4.9 3(c)iii: the normal map at the own patch's UV in the baked tangent frame: N, T
// re-orthogonalised, B = N × T with the baked handedness; twin: tests/render.rs
fn bumped_normal(i: VertexOut) -> vec3<f32> {
    let n = normalize(i.normal);
    let t = normalize(i.tangent.xyz - n * dot(n, i.tangent.xyz));
    let b = cross(n, t) * i.tangent.w;
    let m = sample_normal(i.uv0);
    return normalize(t * m.x + b * m.y + n * m.z);
}

// A tangent frame for a UV set from the screen derivatives (no baked tangent: the second UV
// set's patch has its own frame); columns T, B, N
fn derivative_frame(n: vec3<f32>, p: vec3<f32>, uv: vec2<f32>) -> mat3x3<f32> {
    let dp1 = dpdx(p);
    let dp2 = dpdy(p);
    let duv1 = dpdx(uv);
    let duv2 = dpdy(uv);
    let dp2perp = cross(dp2, n);
    let dp1perp = cross(n, dp1);
    let t = dp2perp * duv1.x + dp1perp * duv2.x;
    let b = dp2perp * duv1.y + dp1perp * duv2.y;
    let s = inverseSqrt(max(max(dot(t, t), dot(b, b)), 1e-20));
    return mat3x3<f32>(t * s, b * s, n);
}

// §4.5 beyond the thesis: how much mucous covers the fragment, 0 to 1. The baked weight
// (each patch's flag, blended across its border like the colour) is thresholded against the
// film's thickness (the mucous texture's alpha), so the edge is soft and follows the
// texture's noise over the surface, never a triangle's outline; twin: render::twin::mucous_cover
fn mucous_cover(baked: f32, thickness: f32) -> f32 {
    // none where nothing was baked (src/render/layout.rs then folds the film away)
    if (baked <= 0.0) {
        return 0.0;
    }
    return smoothstep(0.25, 0.75, baked + (thickness - 0.5) * 0.6);
}

// What the light falls on at a fragment: the blended colour, the shading and the smooth
// normals, the gloss and how much the wet film shines
struct Surface {
    albedo: vec3<f32>,
    n: vec3<f32>,
    n_smooth: vec3<f32>,
    gloss: f32,
    sheen: f32,
    // how much of a droplet of the gloss map stands here (its dome glints at any angle)
    droplet: f32,
};

const OESOPHAGUS_BUMP: f32 = 0.2;

// The duodenum's lining (issue 21) over the stomach's colour: paler and pinker-grey (the
// bulb's mucosa beside a real one, GastroVision's duodenal bulb: R/G 1.47, B/R 0.62,
// saturation 0.40 against the stomach's 1.75, 0.43, 0.58), matte between its drops (its villi
// scatter the light: a velvet, no wet sheen but at the lamp), and without the areae gastricae's
// mosaic.
const DUODENUM_BLEND_MM: f32 = 6.0;
const DUODENUM_TINT: vec3<f32> = vec3<f32>(1.0, 1.32, 1.6);
const DUODENUM_PALE: f32 = 0.4;
const DUODENUM_GLOSS: f32 = 0.3;
const DUODENUM_BUMP: f32 = 0.15;
const DUODENUM_BLUR: f32 = 4.0;
fn duodenal(a: vec3<f32>) -> vec3<f32> {
    let y = dot(a, vec3<f32>(0.2126, 0.7152, 0.0722));
    return mix(a * DUODENUM_TINT, vec3<f32>(1.4, 1.0, 1.0) * y, DUODENUM_PALE);
}

fn surface(i: VertexOut) -> Surface {
    // how much of the fragment is the stomach's glandular mucosa (0: the oesophagus's)
    var w_stomach = select(1.0, 0.0, SQUAMOUS);
    if (ZLINE) {
        w_stomach = zline_weight(i.zline_mm, frame.light.w);
    }
    // §4.2.4: the own patch's texture weighted by α, the neighbour's by 1 − α; the normal
    // and gloss maps blended the same way, so no map draws a seam along a patch border
    var albedo = tissue(i.uv0, w_stomach);
    let n_smooth = normalize(i.normal);
    var n = n_smooth;
    var gloss = 1.0;
    if (GLOSS) {
        gloss = sample_gloss(i.uv0);
    }
    if (NORMAL_MAP) {
        n = bumped_normal(i);
    }
    if (LAPPED) {
        albedo = mix(tissue(i.uv1, w_stomach), albedo, i.blend);
        if (NORMAL_MAP) {
            let m1 = derivative_frame(n_smooth, i.world, i.uv1) * sample_normal(i.uv1);
            n = mix(m1, n, i.blend);
        }
        if (GLOSS) {
            gloss = mix(sample_gloss(i.uv1), gloss, i.blend);
        }
    }
    // issue 21: the squamous lining above the Z-line is smooth (the relief is the stomach's
    // mosaic): it keeps OESOPHAGUS_BUMP of the map's tilt
    if (NORMAL_MAP) {
        n = mix(n_smooth, n, mix(OESOPHAGUS_BUMP, 1.0, w_stomach));
    }
    if (DUODENUM) {
        let w_duodenum = smoothstep(DUODENUM_MM, DUODENUM_MM + DUODENUM_BLEND_MM, i.zline_mm);
        // the stomach texture's mosaic blurred away (its coarse mip level), the colour kept
        var plain = textureSampleBias(t_tissue, samp, i.uv0, DUODENUM_BLUR).rgb;
        if (LAPPED) {
            let plain1 = textureSampleBias(t_tissue, samp, i.uv1, DUODENUM_BLUR).rgb;
            plain = mix(plain1, plain, i.blend);
        }
        albedo = mix(albedo, duodenal(mix(albedo, plain, 0.85)), w_duodenum);
        // the velvet is matte between the drops; the drops on it still glint (issue 21: the
        // real bulb's small white glints, 0.77 % of its field)
        let drop = smoothstep(0.7, 1.0, gloss);
        gloss = gloss * mix(1.0, DUODENUM_GLOSS, w_duodenum * (1.0 - drop));
        if (NORMAL_MAP) {
            n = mix(n, n_smooth, (1.0 - DUODENUM_BUMP) * w_duodenum);
        }
    }
    // the case's lesions (issue 13): their colour, gloss and smoothness over the tissue
    var lesion_sheen = 1.0;
    if (LESIONS) {
        let l = lesion_look(i.world, albedo, gloss, frame.wet.w);
        albedo = l.albedo;
        gloss = l.gloss;
        n = mix(n_smooth, n, l.bump);
        lesion_sheen = l.sheen;
    }
    n = normalize(n);
    // §4.5: mucous, a translucent film (sampled everywhere: textureSample needs uniform
    // control flow, and the cover varies per fragment); it glistens: full gloss under it
    var sheen = 1.0;
    if (MUCOUS) {
        // the film, blended across patch borders like the colour: its edge lies near a patch
        // border, where the own patch's texture alone would jump
        var m = sample_mucous(i.uv0);
        if (LAPPED) {
            m = mix(sample_mucous(i.uv1), m, i.blend);
        }
        let cover = mucous_cover(i.mucous, m.a) * frame.wet.y;
        // a white translucent film (issue 21): the tissue shows through it, whitened; its
        // foam's bubble rims and its strands whiter than the film, and they glint (the
        // texture's white: its blue, which the film's cream lacks), not the whole film at
        // once (a film all gloss blew a patch at the lens out to a white sheet)
        // the foam's rims and the strands (the texture's white) all but hide the tissue: white
        // flecks and froth, where the thin film only veils it
        let white = smoothstep(0.90, 0.97, m.b);
        // (the film scatters light of its own: a veil that brightens, milky, not a grey that
        // only desaturates the tissue, which beside orange read as a blue-grey stain)
        albedo = mix(albedo, m.rgb, cover * mix(0.3, 0.9, white)) + m.rgb * (0.3 * cover);
        gloss = max(gloss, cover * (0.25 + 0.75 * white));
        sheen = 1.0 + 0.8 * cover;
    }
    // droplets stand on the stomach's mucus; the oesophagus's thin lining carries few (real
    // oesophagus frames glint only where the wall faces the lens)
    let droplet = select(0.0, gloss, GLOSS) * mix(0.85, 1.0, w_stomach);
    return Surface(albedo, n, n_smooth, gloss, sheen * lesion_sheen, droplet);
}

fn shade(i: VertexOut) -> vec3<f32> {
    let s = surface(i);
    return light(s.albedo, s.n, s.n_smooth, s.gloss, s.sheen, s.droplet, i.world);
}

// The light at the tip on a surface point, through the exposure: the ambient, the diffuse
// term and the wet specular (`sheen` scales it), then the gain and the shoulder
fn light(
    albedo: vec3<f32>,
    n: vec3<f32>,
    n_smooth: vec3<f32>,
    gloss: f32,
    sheen: f32,
    droplet: f32,
    world: vec3<f32>,
) -> vec3<f32> {
    let to_light = frame.camera.xyz - world;
    let d = length(to_light);
    let l = to_light / max(d, 1e-6);
    let atten = frame.light.x * falloff(d, frame.light.y, frame.light.z);
    let diff = max(dot(n, l), 0.0);
    let spec = wet_specular(n, n_smooth, l, gloss, droplet) * sheen;
    let radiance = frame.ambient.rgb * albedo
        + atten * (frame.diffuse.rgb * albedo * diff + frame.specular.rgb * spec);
    return expose(radiance);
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
        case 4u: {
            // the lighting alone: white tissue, the smooth normal, full gloss
            let n = normalize(i.normal);
            return light(vec3<f32>(1.0), n, n, 1.0, 1.0, select(0.0, 1.0, GLOSS), i.world).r;
        }
        case 5u: {
            // §4.9 3(c)iii: the normal map in the baked tangent frame (own patch), facing the lens
            return max(dot(bumped_normal(i), normalize(frame.camera.xyz - i.world)), 0.0);
        }
        case 6u: {
            // §4.4: the gloss map (own patch)
            return sample_gloss(i.uv0);
        }
        case 7u: {
            // the shading normal as the frame uses it (both UV sets blended), facing the lens:
            // continuous across patch borders
            return max(dot(surface(i).n, normalize(frame.camera.xyz - i.world)), 0.0);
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

@fragment
fn fs_collision(i: VertexOut) -> WithCollision {
    var o: WithCollision;
    o.colour = colour(i);
    // black where the wall is nearer than the threshold; grey where the lens sees the wall's
    // outer side (the lumen's normals face into it): the lens is through the wall
    let to_camera = frame.camera.xyz - i.world;
    let near = length(to_camera) < frame.camera.w;
    let outside = dot(i.normal, to_camera) < 0.0;
    o.collision = vec4<f32>(select(select(1.0, 0.5, outside), 0.0, near), 0.0, 0.0, 1.0);
    return o;
}
