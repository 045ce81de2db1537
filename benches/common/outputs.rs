//! The output sizes a render bench runs at (`#[path = "common/outputs.rs"] mod outputs;`):
//! its own, or those `ENDOBRIDGE_BENCH_SIZES` lists (`640x512,1280x1024,1920x1080`; what
//! benches/gpu.sh sets).

/// `ENDOBRIDGE_BENCH_SIZES` when it is set (a size that does not read as `WxH` stops the bench,
/// naming it), else `default`.
pub fn outputs(default: &[(u32, u32)]) -> Vec<(u32, u32)> {
    let Ok(list) = std::env::var("ENDOBRIDGE_BENCH_SIZES") else {
        return default.to_vec();
    };
    list.split(',')
        .map(|s| {
            s.trim()
                .split_once('x')
                .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                .unwrap_or_else(|| panic!("ENDOBRIDGE_BENCH_SIZES: {s:?} is not WxH (640x512)"))
        })
        .collect()
}
