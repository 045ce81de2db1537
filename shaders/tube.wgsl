// The endoscope's own tube (§4.7), swept along the scope model's tube curve and drawn in the
// tissue pass's depth buffer: black plastic lit by the light at the tip, with the frame's exposure, so a retroflexed
// camera sees the shaft coming in through the cardia. Composed after shaders/common.wgsl.

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

@vertex
fn vs_tube(v: VertexIn) -> VertexOut {
    var o: VertexOut;
    o.clip = frame.clip_from_world * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    return o;
}

// black plastic, a convex cylinder: its side toward the lens lit, its silhouette dark, and a
// specular line along it where its normal faces the light at the tip; twin: render::twin::tube_radiance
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
    let plastic = vec3<f32>(0.005, 0.0055, 0.006);
    let radiance = atten * (plastic * c + vec3<f32>(0.5) * pow(c, 150.0));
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
