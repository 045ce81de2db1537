// Beyond the thesis, the optics of a real endoscope as a post pass over the tissue pass:
// the wide-angle lens's barrel distortion and its circular vignette. Each is an `override`
// constant; a scene with neither never runs this pass. CPU twins: src/render/twin.rs
// (`distort_source`, `vignette`).

override DISTORT: bool = true;
override VIGNETTE: bool = true;

// x: barrel coefficient k, y: aspect (width / height), z: vignette radius, w: vignette edge
// width (both in half-heights from the centre)
@group(0) @binding(0) var<uniform> post: vec4<f32>;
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

fn vignette(r: f32, radius: f32, edge: f32) -> f32 {
    return 1.0 - smoothstep(radius - edge, radius, r);
}

@fragment
fn fs_post(i: VertexOut) -> @location(0) vec4<f32> {
    let aspect = post.y;
    let p = vec2<f32>((i.uv.x * 2.0 - 1.0) * aspect, i.uv.y * 2.0 - 1.0);
    var q = p;
    if (DISTORT) {
        q = distort_source(p, post.x, aspect);
    }
    let uv = vec2<f32>(q.x / aspect, q.y) * 0.5 + 0.5;
    let inside = all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0));
    var c = textureSampleLevel(src, samp, clamp(uv, vec2<f32>(0.0), vec2<f32>(1.0)), 0.0).rgb;
    c = select(vec3<f32>(0.0), c, inside);
    if (VIGNETTE) {
        c = c * vignette(length(p), post.z, post.w);
    }
    return vec4<f32>(c, 1.0);
}
