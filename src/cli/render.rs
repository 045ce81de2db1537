//! `endobridge render`: one frame of the scope camera at a pose, headless, to a PNG.

use super::*;

pub(crate) fn render_one(
    scene: &str,
    triangles: Option<usize>,
    input: endobridge::rig::calibration::ScopeInput,
    (width, height, scale): (u32, u32, f64),
    (redout, layout): (&str, &str),
    out: &Path,
) -> Result<()> {
    use endobridge::render::{RedoutSource, RenderOptions, Renderer, VertexLayout};
    let redout: RedoutSource = serde_json::from_value(serde_json::Value::String(redout.into()))
        .map_err(|_| anyhow::anyhow!("--redout {redout}: give whole-buffer, centre2x2 or cpu"))?;
    let layout: VertexLayout = serde_json::from_value(serde_json::Value::String(layout.into()))
        .map_err(|_| anyhow::anyhow!("--layout {layout}: give one-pass or two-pass"))?;
    check_finite(&input)?;
    if !(scale.is_finite() && (0.1..=1.0).contains(&scale)) {
        anyhow::bail!("--render-scale {scale}: give a fraction between 0.1 and 1");
    }
    check_png(out)?;
    let baked = if scene.ends_with(".ebscene") {
        if triangles.is_some() {
            eprintln!("warning: --triangles sizes the phantom, not a baked cache: ignored");
        }
        cache::load(Path::new(scene), None)?
    } else {
        run_bake(&scene_for(scene, triangles)?)?
    };
    let mut haptic = builtin_haptic_path(&baked)?;
    let mut r = Renderer::sharing_wall(
        &baked,
        RenderOptions {
            width,
            height,
            redout,
            layout,
            scalable: scale < 1.0,
            ..Default::default()
        },
        haptic.probe.wall.clone(),
    )?;
    r.set_render_scale(scale);
    let (f, pose, contact) = frame_at(&mut haptic, &mut r, &input)?;
    for warning in clamp_warnings(&input, &pose) {
        eprintln!("warning: {warning}");
    }
    write_png(out, &f.image)?;
    println!(
        "rendered {width}×{height}{} on {} in {:.1} ms{} ({} vertices, {:.2} MB of vertex buffers, {layout:?}); tip at {:.1} mm, {}; wrote {}",
        if f.internal != (width, height) {
            format!(" (the tissue drawn at {}×{})", f.internal.0, f.internal.1)
        } else {
            String::new()
        },
        r.adapter,
        f.ms,
        if f.redout { " (red-out)" } else { "" },
        r.vertex_count,
        r.bytes.vertices as f64 / 1e6,
        pose.insertion_mm,
        match contact.tip_distance_mm {
            Some(d) => format!("wall {d:.1} mm from the tip centre"),
            None => "no wall within reach".into(),
        },
        out.display()
    );
    Ok(())
}

/// The scope model and contact of the built-in daemon configuration on `baked`.
pub(crate) fn builtin_haptic_path(
    baked: &BakedScene,
) -> Result<endobridge::service::haptic::HapticPath> {
    let cfg = endobridge::service::config::DaemonConfig::builtin();
    Ok(endobridge::service::haptic::haptic_path(
        &cfg,
        baked,
        endobridge::rig::calibration::Calibration::example(),
    )?)
}

/// What the scope camera sees for one input: the pose the scope model makes of it, its
/// contact with the wall (red-out from the CPU), and the frame with the tube.
pub(crate) fn frame_at(
    haptic: &mut endobridge::service::haptic::HapticPath,
    r: &mut endobridge::render::Renderer,
    input: &endobridge::rig::calibration::ScopeInput,
) -> Result<(
    endobridge::render::Frame,
    endobridge::scope::ScopePose,
    endobridge::contact::Contact,
)> {
    // the case as it stands (a render shows its starting state: the distension it starts
    // at, a full lake, a clean lens)
    let (pose, contact, state, shape) = haptic.view(input);
    r.set_shape(shape);
    r.set_lens_smear(state.soil);
    r.set_lake_level(state.lake_mm);
    r.set_frame_time(state.time_s);
    // each view the CLI renders is a picture of its own, exposed for itself
    r.settle_exposure();
    let tube = haptic.scope.tube(&pose, 2.0);
    let f = r.render_view(
        &pose.world_from_tip,
        Some(&tube),
        contact.in_contact && !state.submerged,
    )?;
    Ok((f, pose, contact))
}

/// An output picture must be a `.png` (the only format written): said before any work.
pub(crate) fn check_png(out: &Path) -> Result<()> {
    match out.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => Ok(()),
        _ => bail!(
            "{}: the picture is written as PNG: give a path ending in .png",
            out.display()
        ),
    }
}

/// The picture written as PNG through a temporary file beside it, renamed over `out` only
/// when whole: a failing write (a full disk) leaves an existing file as it was.
pub(crate) fn write_png(out: &Path, image: &image::RgbaImage) -> Result<()> {
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot encode", out.display()))?;
    cache::write_atomic(out, &png).with_context(|| format!("{}: cannot write", out.display()))?;
    Ok(())
}

/// The pose's values as given on the command line: each must be a number (NaN and the
/// infinities are refused, not rendered as 0).
fn check_finite(input: &endobridge::rig::calibration::ScopeInput) -> Result<()> {
    // (the knobs in radians: a degree value is finite exactly when its radians are)
    for (flag, v) in [
        ("--insertion-mm", input.insertion_mm),
        ("--roll-deg", input.roll_rad),
        ("--ud-deg", input.bend_ud_rad),
        ("--lr-deg", input.bend_lr_rad),
    ] {
        if !v.is_finite() {
            anyhow::bail!("{flag} {v}: must be a finite number");
        }
    }
    Ok(())
}

/// What the scope model changed of the pose asked for: the insertion held to the centre
/// line, the knobs to the profile's limits.
pub(crate) fn clamp_warnings(
    input: &endobridge::rig::calibration::ScopeInput,
    pose: &endobridge::scope::ScopePose,
) -> Vec<String> {
    let mut out = Vec::new();
    if pose.clamped {
        out.push(format!(
            "--insertion-mm {}: clamped to {:.1} mm (the scope reaches from 0 to the end of the centre line)",
            round6(input.insertion_mm),
            pose.insertion_mm
        ));
    }
    for (flag, asked, got) in [
        ("--ud-deg", input.bend_ud_rad, pose.bend_ud_rad),
        ("--lr-deg", input.bend_lr_rad, pose.bend_lr_rad),
    ] {
        if (asked - got).abs() > 1e-9 {
            out.push(format!(
                "{flag} {}: clamped to {:.1}° (the knob's limit)",
                round6(asked.to_degrees()),
                got.to_degrees()
            ));
        }
    }
    out
}

/// A value as given, without the digits a round trip through radians adds (-119.99999999999999).
fn round6(v: f64) -> f64 {
    if v.abs() < 1e12 {
        (v * 1e6).round() / 1e6
    } else {
        v
    }
}
