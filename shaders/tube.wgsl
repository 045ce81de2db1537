// The endoscope's own tube (§4.7), swept along the scope model's tube curve and drawn in the
// tissue pass's depth buffer: black plastic lit by the light at the tip, with the frame's exposure, so a retroflexed
// camera sees the shaft coming in through the cardia. Composed after shaders/common.wgsl.

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) from_tip_mm: f32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) from_tip_mm: f32,
};

@vertex
fn vs_tube(v: VertexIn) -> VertexOut {
    var o: VertexOut;
    o.clip = frame.clip_from_world * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    o.from_tip_mm = v.from_tip_mm;
    return o;
}

// the shaft's printed markings (issue 21): a white band every 50 mm from the tip, 2 mm wide,
// past the black bending section (the first 100 mm carry none); twin: render::twin::tube_band
fn tube_band(from_tip_mm: f32) -> f32 {
    // a little softness, a tenth of a millimetre or a pixel: printed, not a polygon's edge
    // (the derivative before any branch: it needs uniform control flow)
    let w = fwidth(from_tip_mm) + 0.1;
    let d = abs(from_tip_mm - 50.0 * round(from_tip_mm / 50.0));
    return select(1.0 - smoothstep(1.0 - w, 1.0 + w, d), 0.0, from_tip_mm < 100.0);
}

// black plastic, a convex cylinder: its side toward the lens lit, its silhouette dark, a
// narrow specular line along it where its normal faces the light at the tip, and its
// printed bands; twin: render::twin::tube_radiance
fn tube_colour(i: VertexOut) -> vec4<f32> {
    let to_light = frame.camera.xyz - i.world;
    let d = length(to_light);
    let l = to_light / max(d, 1e-6);
    // the sweep's normals face out: a fragment facing away from the light is the tube's
    // inside, seen through its cut end near the lens, which the light does not reach (c = 0:
    // black, as the scope's solid end would look)
    let n = normalize(i.normal);
    let atten = frame.light.x * falloff(d, frame.light.y, frame.light.z);
    let c = max(dot(n, l), 0.0);
    let band = tube_band(i.from_tip_mm);
    let plastic = mix(vec3<f32>(0.0006, 0.00065, 0.0007), vec3<f32>(0.45, 0.45, 0.42), band);
    let radiance = atten * (plastic * c + vec3<f32>(0.35) * pow(c, 90.0));
    return vec4<f32>(expose(radiance + frame.ambient.rgb * plastic), 1.0);
}

@fragment
fn fs_tube(i: VertexOut) -> @location(0) vec4<f32> {
    return tube_colour(i);
}

@fragment
fn fs_tube_collision(i: VertexOut) -> TubeTargets {
    var o: TubeTargets;
    o.colour = tube_colour(i);
    // the scope's own tube is never a wall contact
    o.collision = vec4<f32>(1.0);
    return o;
}

struct TubeTargets {
    @location(0) colour: vec4<f32>,
    @location(1) collision: vec4<f32>,
};
