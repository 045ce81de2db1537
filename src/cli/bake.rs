//! `endobridge bake`: a scene or mesh baked into the versioned cache, with stats, ESFF and a
//! preview on request.

use super::*;

pub(crate) fn bake(
    input: String,
    out: Option<PathBuf>,
    stats: Option<PathBuf>,
    triangles: Option<usize>,
    pic: Option<PathBuf>,
    esff: Option<PathBuf>,
) -> Result<()> {
    let scene = scene_for(&input, triangles)?;
    let out = out.unwrap_or_else(|| {
        let stem = if input == "phantom" {
            "phantom".into()
        } else {
            Path::new(&input).with_extension("").display().to_string()
        };
        PathBuf::from(format!("{stem}.ebscene"))
    });
    let baked = run_bake(&scene)?;
    cache::save(&out, &baked)?;
    if let Some(p) = stats {
        write_json(&p, &baked.meta.stats)?;
    }
    if let Some(p) = esff {
        cache::write_atomic(&p, scene::to_esff(&baked).as_bytes())?;
    }
    if let Some(p) = pic {
        preview::render(
            &baked,
            Colouring::Patches,
            glam::Vec3::new(0.3, -1.0, 0.1),
            900,
            1200,
        )
        .save(&p)
        .with_context(|| format!("{}: cannot write the preview", p.display()))?;
    }
    print_summary(&baked);
    println!("wrote             {}", out.display());
    Ok(())
}
