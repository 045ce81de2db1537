// Beyond the thesis, the optics of a real endoscope as a post pass over the tissue pass:
// the wide-angle lens's barrel distortion and the field's mask (round, or the octagon of a
// video processor). Each is an `override`
// constant; a scene with neither never runs this pass. CPU twins: src/render/twin.rs
// (`distort_source`, `vignette`, `field_radius`).

override DISTORT: bool = true;
override VIGNETTE: bool = true;
// the case's lens smear (issue 13, `[lens]`): a touch of the wall leaves mucus and blood on
// the lens, the water button washes it (src/case.rs); off, nothing of it runs
override SMEAR: bool = false;
// the video processor (issue 21): the sensor's noise, the processor's sharpening, the lens's
// colour fringes at the rim; each off unless the scene enables it
override NOISE: bool = false;
override SHARPEN: bool = false;
override CHROMA: bool = false;
// the field's shape (issue 21): the octagon of a real video processor's mask, or a circle
override OCTAGON: bool = false;
// red-out (§4.6), where the scene enables it: the frame is the glow of the wall against the
// lens (`post.smear.z` 1) inside the field's mask
override REDOUT: bool = false;
const OCTAGON_WIDTH: f32 = 1.18;
const OCTAGON_CORNER: f32 = 1.75;

struct Post {
    // x: barrel coefficient k, y: aspect (width / height), z: vignette radius, w: vignette
    // edge width (both in half-heights from the centre)
    lens: vec4<f32>,
    // x: how much of the lens is smeared, 0 to 1; y: 1 when the lens is under the gastric
    // lake's surface; z: 1 for red-out
    smear: vec4<f32>,
    // x: the noise's standard deviation (of the encoded signal), y: the sharpening's amount,
    // z: the colour fringe at the rim (pixels), w: the frame's noise seed
    video: vec4<f32>,
    // xy: the part of the source the tissue pass drew, from its top left corner (dynamic
    // resolution, issue 23 §2: 1, 1 unless it drew smaller); the pass scales it to the target
    view: vec4<f32>,
};
@group(0) @binding(0) var<uniform> post: Post;
@group(0) @binding(1) var src: texture_2d<f32>;
@group(0) @binding(2) var samp: sampler;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// one triangle over the whole target
@vertex
fn vs_full(@builtin(vertex_index) i: u32) -> VertexOut {
    var o: VertexOut;
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    o.clip = vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
    o.uv = vec2<f32>(x, y);
    return o;
}

// where an output point (centred, in half-heights) takes its colour from: r·(1 + k r²/d²),
// d the half-diagonal, so the corners move by k of their radius
fn distort_source(p: vec2<f32>, k: f32, aspect: f32) -> vec2<f32> {
    let d2 = aspect * aspect + 1.0;
    return p * (1.0 + k * dot(p, p) / d2);
}

// how far out in the field a centred point lies, 1 on the edge of a field of radius 1; twin:
// render::twin::field_radius
fn field_radius(p: vec2<f32>) -> f32 {
    if (!OCTAGON) {
        return length(p);
    }
    let a = abs(p);
    return max(max(a.y, a.x / OCTAGON_WIDTH), (a.x + a.y) / OCTAGON_CORNER);
}

fn vignette(r: f32, radius: f32, edge: f32) -> f32 {
    return 1.0 - smoothstep(radius - edge, radius, r);
}

// red-out (§4.6: "make the screen red"): the lens against the wall sees the lit mucosa out of
// focus, one red (render::REDOUT_RGBA's linear light) brightest in the field's middle, where
// the light falls, REDOUT_FALLOFF darker at its edge (`r` the field radius); twin:
// render::twin::redout_glow
const REDOUT_LINEAR: vec3<f32> = vec3<f32>(0.434154, 0.005182, 0.003677);
const REDOUT_FALLOFF: f32 = 0.45;
fn redout_glow(r: f32) -> vec3<f32> {
    return REDOUT_LINEAR * (1.0 - REDOUT_FALLOFF * min(r * r, 1.0));
}

fn smear_hash(p: vec2<f32>) -> f32 {
    return fract(sin(dot(p, vec2<f32>(41.3, 289.1))) * 15731.7);
}

fn smear_noise(p: vec2<f32>) -> f32 {
    let i = floor(p);
    let f = fract(p);
    let u = f * f * (3.0 - 2.0 * f);
    return mix(
        mix(smear_hash(i), smear_hash(i + vec2<f32>(1.0, 0.0)), u.x),
        mix(smear_hash(i + vec2<f32>(0.0, 1.0)), smear_hash(i + vec2<f32>(1.0, 1.0)), u.x),
        u.y,
    );
}

// where the smear lies on the lens (centred, in half-heights): streaks wiped across it, more
// of the lens covered as the smear grows; twin: render::twin::smear_cover
fn smear_cover(p: vec2<f32>, amount: f32) -> f32 {
    let streak = smear_noise(vec2<f32>(p.x * 1.6 + p.y * 0.7, p.y * 5.0 - p.x * 1.1) * 1.5);
    let blot = smear_noise(p * 2.2 + vec2<f32>(7.0, 3.0));
    let n = 0.6 * streak + 0.4 * blot;
    return smoothstep(1.0 - amount, 1.15 - 0.6 * amount, n) * min(amount * 2.0, 1.0);
}

// the display's gamma, about: the processor works on the signal it sends
fn encode(c: vec3<f32>) -> vec3<f32> {
    return pow(max(c, vec3<f32>(0.0)), vec3<f32>(1.0 / 2.2));
}

fn decode(c: vec3<f32>) -> vec3<f32> {
    return pow(max(c, vec3<f32>(0.0)), vec3<f32>(2.2));
}

// a hash of a pixel and the frame's seed, 0 to 1 (pcg-like integer mixing: no pattern)
fn pixel_hash(p: vec2<u32>, seed: u32, k: u32) -> f32 {
    var h = p.x * 1973u + p.y * 9277u + seed * 26699u + k * 7919u;
    h = (h ^ (h >> 16u)) * 0x45d9f3bu;
    h = (h ^ (h >> 16u)) * 0x45d9f3bu;
    h = h ^ (h >> 16u);
    return f32(h & 0xffffffu) / 16777216.0;
}

// the source's colour at uv (0 to 1 over the part drawn), clamped to its edge: the bilinear
// filter never reaches past the part drawn
fn tap(uv: vec2<f32>) -> vec3<f32> {
    let half = 0.5 / vec2<f32>(textureDimensions(src));
    let at = clamp(uv * post.view.xy, half, post.view.xy - half);
    return textureSampleLevel(src, samp, at, 0.0).rgb;
}

// the size of the part drawn, in texels
fn drawn_size() -> vec2<f32> {
    return vec2<f32>(textureDimensions(src)) * post.view.xy;
}

// the source's colour at uv, with the lens's colour fringe: red and blue sampled a little
// out and in along the radius, by `px` pixels at the rim (r = 1) and as r² inside it
fn fringed(at: vec2<f32>, p: vec2<f32>, aspect: f32, px: f32) -> vec3<f32> {
    let size = drawn_size();
    let dir = vec2<f32>(p.x / aspect, p.y) * 0.5;
    let shift = dir * dot(p, p) * px / (0.5 * size.y);
    return vec3<f32>(tap(at + shift).r, tap(at).g, tap(at - shift).b);
}

@fragment
fn fs_post(i: VertexOut) -> @location(0) vec4<f32> {
    let aspect = post.lens.y;
    let p = vec2<f32>((i.uv.x * 2.0 - 1.0) * aspect, i.uv.y * 2.0 - 1.0);
    var q = p;
    if (DISTORT) {
        q = distort_source(p, post.lens.x, aspect);
    }
    let uv = vec2<f32>(q.x / aspect, q.y) * 0.5 + 0.5;
    let inside = all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0));
    let at = clamp(uv, vec2<f32>(0.0), vec2<f32>(1.0));
    var c = tap(at);
    if (CHROMA) {
        c = fringed(at, q, aspect, post.video.z);
    }
    if (SHARPEN) {
        // an unsharp mask on the encoded signal: the pixel against its four neighbours
        let texel = 1.0 / drawn_size();
        let dx = vec2<f32>(texel.x, 0.0);
        let dy = vec2<f32>(0.0, texel.y);
        let around = tap(at + dx) + tap(at - dx) + tap(at + dy) + tap(at - dy);
        let e = encode(c);
        c = decode(e + (e - encode(around * 0.25)) * post.video.y);
    }
    if (SMEAR) {
        // under the smear the view is blurred (eight taps round a ring) and veiled by the
        // film's own pale, pinkish colour, lit by the scene behind it
        // under the lake: the whole view through the fluid, blurred and tinted yellow-green
        let fluid = post.smear.y > 0.5;
        var m = smear_cover(p, post.smear.x);
        if (fluid) {
            m = 1.0;
        }
        if (m > 0.0) {
            var blur = c;
            let r = select(0.025 * m, 0.05, fluid);
            for (var k = 0; k < 8; k = k + 1) {
                let a = f32(k) * 0.785398;
                let o = vec2<f32>(cos(a) / aspect, sin(a)) * r;
                blur = blur + tap(at + o);
            }
            blur = blur / 9.0;
            let luma = dot(blur, vec3<f32>(0.3, 0.59, 0.11));
            var film = vec3<f32>(0.85, 0.62, 0.55) * (0.35 + 0.9 * luma);
            if (fluid) {
                film = vec3<f32>(0.55, 0.52, 0.22) * (0.3 + 0.8 * luma);
            }
            c = mix(c, mix(blur, film, select(0.45, 0.55, fluid)), m);
        }
    }
    if (REDOUT && post.smear.z > 0.5) {
        c = redout_glow(field_radius(p));
    }
    if (NOISE) {
        // the sensor's noise on the encoded signal: a grain of its own each frame, mostly in
        // the luma, a little in the colour (two uniforms summed: near a Gaussian)
        let px = vec2<u32>(i.clip.xy);
        let seed = u32(post.video.w);
        let n = pixel_hash(px, seed, 0u) + pixel_hash(px, seed, 1u) - 1.0;
        let chroma = pixel_hash(px, seed, 2u) - 0.5;
        let sigma = post.video.x * 2.45;
        let e = encode(c) + vec3<f32>(n + 0.3 * chroma, n, n - 0.3 * chroma) * sigma;
        c = decode(clamp(e, vec3<f32>(0.0), vec3<f32>(1.0)));
    }
    c = select(vec3<f32>(0.0), c, inside);
    if (VIGNETTE) {
        c = c * vignette(field_radius(p), post.lens.z, post.lens.w);
    }
    return vec4<f32>(c, 1.0);
}
