// The gastric lake (issue 13 §2): the flat surface of the fluid standing at the stomach's
// lowest part with respect to gravity, drawn after the wall into the same depth buffer
// (tested, not written) and blended over it: a thin film of gastric juice where the lens
// looks down into it, a mirror of the lit wall round it at grazing angles (Schlick's
// Fresnel), and the lamp's own glint where the surface faces the lens. Only a scene with
// `[lake]` makes this pipeline. Composed after shaders/common.wgsl. Twin: render::twin::lake_fresnel.

struct LakeIn {
    @location(0) position: vec3<f32>,
};

struct LakeOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_lake(v: LakeIn) -> LakeOut {
    var o: LakeOut;
    o.clip = frame.clip_from_world * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    return o;
}

// Schlick's approximation for water (n = 1.33: 2% at normal incidence); twin:
// render::twin::lake_fresnel
fn lake_fresnel(cos_theta: f32) -> f32 {
    return 0.02 + 0.98 * pow(1.0 - clamp(cos_theta, 0.0, 1.0), 5.0);
}

fn lake_colour(world: vec3<f32>) -> vec4<f32> {
    let up = frame.lake.xyz;
    let to_camera = frame.camera.xyz - world;
    let d = length(to_camera);
    let v = to_camera / max(d, 1e-6);
    let c = abs(dot(up, v));
    let fresnel = lake_fresnel(c);
    let atten = frame.light.x * falloff(d, frame.light.y, frame.light.z);
    // the light is at the lens: the mirror sends it back where the surface faces the lens
    let glint = pow(c, 400.0) * 3.0 + pow(c, 40.0) * 0.1;
    // bile-stained juice, yellow-green (issue 21), and the orange wall it mirrors
    let juice = vec3<f32>(0.30, 0.40, 0.08);
    let wall = vec3<f32>(0.75, 0.17, 0.08);
    // the lamp's glint in white, of its own strength (the tissue's specular colour is the wet
    // film's, bright enough to clip on the mucosa)
    let radiance = atten
        * (juice * 0.35 * (1.0 - fresnel) + wall * 0.6 * fresnel + vec3<f32>(0.9) * glint);
    return vec4<f32>(expose(radiance), mix(0.5, 0.95, fresnel));
}

@fragment
fn fs_lake(i: LakeOut) -> @location(0) vec4<f32> {
    return lake_colour(i.world);
}

// the fluid is not the wall: its pipeline masks the collision target (a wall seen through the
// fluid keeps its own collision pixel)
@fragment
fn fs_lake_collision(i: LakeOut) -> WithCollision {
    var o: WithCollision;
    o.colour = lake_colour(i.world);
    o.collision = vec4<f32>(1.0, 0.0, 0.0, 1.0);
    return o;
}
