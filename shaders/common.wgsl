// The prelude of the tissue and tube shaders (src/render/shaders.rs puts it first): the
// frame's uniform, the light at the tip and the video processor's exposure. WGSL has no
// include; the composition is plain concatenation, and tests/render.rs validates every
// composition with naga. CPU twins: src/render/twin.rs.

struct Frame {
    clip_from_world: mat4x4<f32>,
    // xyz: camera (= light) position in the world, mm; w: collision threshold, mm
    camera: vec4<f32>,
    // x: light intensity, y: near clamp (mm), z: falloff reference distance (mm), w: Z-line blend (mm)
    light: vec4<f32>,
    // rgb: ambient (light scattered in the lumen); a: the exposure's gain
    ambient: vec4<f32>,
    // rgb: diffuse colour; a: strength of the broad wet sheen
    diffuse: vec4<f32>,
    // rgb: specular colour, a: shininess η of the sharp highlight
    specular: vec4<f32>,
    // x: shininess of the broad sheen; y: mucous opacity; z: Z-line serration (mm); w: the
    // session's time, s (what moves on the wall: a bleeding point's trickle)
    wet: vec4<f32>,
    // the moving wall (issue 13, src/case.rs `Shape`): x the stomach's widening, y where the
    // stomach begins (arc, mm), z over how long it takes over, w how much of the folds'
    // height is gone; and the peristaltic ring:
    // x its centre (arc, mm), y its depth, z its width (mm)
    shape: vec4<f32>,
    ring: vec4<f32>,
    // the gastric lake: xyz the way up (against gravity), w 1 when the lens is under it
    lake: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

// what a fragment writes when the frame draws the collision target too (§4.6): its colour,
// and in the second target black where it is nearer the camera than the threshold, else white
struct WithCollision {
    @location(0) colour: vec4<f32>,
    @location(1) collision: vec4<f32>,
};

// the light at the tip: inverse square, clamped near the lens; twin: render::twin::falloff
fn falloff(d_mm: f32, near_mm: f32, ref_mm: f32) -> f32 {
    let d = max(d_mm, near_mm);
    return (ref_mm * ref_mm) / (d * d);
}

// the video processor: the exposure's gain, its tone curve's power (TONE_POWER: under 1 it
// compresses the inverse square's range as a real processor does), then a soft shoulder, so a
// wall at the lens saturates smoothly instead of clipping to white; all on the luminance, one
// factor for the three channels (the hue and saturation keep their ratios: issue 21, a
// shoulder per channel turned the near wall milky), a channel past 1 held there by mixing
// toward the grey of the same luminance; twin: render::twin::expose_rgb
const TONE_POWER: f32 = 0.85;

fn expose(radiance: vec3<f32>) -> vec3<f32> {
    let g = max(radiance * frame.ambient.a, vec3<f32>(0.0));
    let l = dot(g, vec3<f32>(0.2126, 0.7152, 0.0722));
    if (!(l > 0.0)) {
        return vec3<f32>(0.0);
    }
    let k = pow(max(l, 1e-6), TONE_POWER - 1.0);
    let toned = 1.0 - exp(-l * k);
    let c = g * (toned / l);
    let top = max(c.r, max(c.g, c.b));
    if (top <= 1.0) {
        return c;
    }
    return mix(c, vec3<f32>(toned), (top - 1.0) / (top - toned));
}

// Blinn-Phong with the light at the camera (V = L = H): the wet film's broad sheen, on the
// smooth wall wherever it faces the lens, and the crisp highlights of the film where the
// gloss map (§4.4) says it stands (issue 21: a clipped white spot or streak, sharp-edged,
// along fold crests and on mucus). The film is smoother than the tissue under it: its
// normal keeps `FILM_BUMP` of the normal map's tilt, so a highlight is a spot of a few
// millimetres where the film faces the lens, not a salt of single texels; twin:
// render::twin::wet_specular
const FILM_BUMP: f32 = 0.7;

fn film_normal(n_bumped: vec3<f32>, n_smooth: vec3<f32>) -> vec3<f32> {
    return normalize(n_smooth + (n_bumped - n_smooth) * FILM_BUMP);
}

// A droplet of the wet film is a dome: some point of it faces the lamp whatever the angle of
// the wall under it, so a droplet glints on a wall seen obliquely too (issue 21: real
// retroflexion frames glint all over). Where the gloss map says a droplet stands whole (its
// value near 1: a far droplet, averaged by the map's mip levels, falls under and does not
// glint as a speck), the film's normal turns toward the lamp by `DROPLET_TURN`; twin:
// render::twin::droplet_cos
const DROPLET_TURN: f32 = 0.75;

fn drop_normal(n: vec3<f32>, l: vec3<f32>, gloss: f32) -> vec3<f32> {
    return normalize(mix(n, l, smoothstep(0.7, 1.0, gloss) * DROPLET_TURN));
}

// `droplet`: the gloss map's value where the scene has one (no gloss map, no droplets: a
// gloss of 1 then means the film everywhere, not a droplet everywhere)
fn wet_specular(n_bumped: vec3<f32>, n_smooth: vec3<f32>, l: vec3<f32>, gloss: f32, droplet: f32) -> f32 {
    let n_film = drop_normal(film_normal(n_bumped, n_smooth), l, droplet);
    let sharp = pow(max(dot(n_film, l), 0.0), frame.specular.a);
    let broad = pow(max(dot(n_smooth, l), 0.0), frame.wet.x);
    return gloss * sharp + frame.diffuse.a * broad;
}
