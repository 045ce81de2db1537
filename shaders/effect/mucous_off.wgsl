// The effect is off: no texture is declared, so none is bound (the pipeline's override
// constant folds the branch that would call this away; it is never reached).
fn sample_mucous(uv: vec2<f32>) -> vec4<f32> {
    return vec4<f32>(0.0);
}
