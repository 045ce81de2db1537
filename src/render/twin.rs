//! CPU twins of the shader maths (shaders/scene.wgsl), so tests can hold the GPU to them.
//! The Z-line weight's twin is `scene::zline::zline_weight`.

/// The light at the tip: inverse square, clamped at `near_mm` so the wall at the lens does
/// not blow up; 1 at `ref_mm`.
pub fn falloff(d_mm: f32, near_mm: f32, ref_mm: f32) -> f32 {
    let d = d_mm.max(near_mm);
    (ref_mm * ref_mm) / (d * d)
}

/// Barrel distortion (shaders/post.wgsl): the source point an output point takes its colour
/// from, both centred and in half-heights; the corners move outward by `k` of their radius.
pub fn distort_source(p: [f32; 2], k: f32, aspect: f32) -> [f32; 2] {
    let d2 = aspect * aspect + 1.0;
    let s = 1.0 + k * (p[0] * p[0] + p[1] * p[1]) / d2;
    [p[0] * s, p[1] * s]
}

/// The field's vignette: 1 inside, 0 beyond `radius`, smooth over `edge`, of `r` the
/// distance out in the field ([`field_radius`]: round or octagonal).
pub fn vignette(r: f32, radius: f32, edge: f32) -> f32 {
    let t = ((r - (radius - edge)) / edge).clamp(0.0, 1.0);
    1.0 - t * t * (3.0 - 2.0 * t)
}

/// The octagonal field's half-width and the reach of its corners' cuts (|x| + |y|), in units of
/// its half-height (issue 21: the field masks of real video processors, measured on
/// GastroVision's and EGD-Barcelona's frames: 1.17 to 1.26 and 1.64 to 1.93).
pub const OCTAGON_WIDTH: f32 = 1.18;
pub const OCTAGON_CORNER: f32 = 1.75;

/// How far a centred point (half-heights) lies out in the field, scaled so that its edge lies
/// at 1 for a field of radius 1 (shaders/post.wgsl `field_radius`): the distance from the
/// centre for a round field; for an octagonal one, the largest of |y|, |x| over
/// [`OCTAGON_WIDTH`] and (|x| + |y|) over [`OCTAGON_CORNER`].
pub fn field_radius(p: [f32; 2], octagon: bool) -> f32 {
    if !octagon {
        return (p[0] * p[0] + p[1] * p[1]).sqrt();
    }
    let (x, y) = (p[0].abs(), p[1].abs());
    y.max(x / OCTAGON_WIDTH).max((x + y) / OCTAGON_CORNER)
}

/// The output pixel (x, y) of a `w`×`h` target, as the centred point the post pass sees.
pub fn pixel_to_point(x: u32, y: u32, w: u32, h: u32) -> [f32; 2] {
    let aspect = w as f32 / h as f32;
    [
        ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0) * aspect,
        (y as f32 + 0.5) / h as f32 * 2.0 - 1.0,
    ]
}

/// The centred point back to a pixel position (fractional) of the same target.
pub fn point_to_pixel(p: [f32; 2], w: u32, h: u32) -> [f32; 2] {
    let aspect = w as f32 / h as f32;
    [
        (p[0] / aspect * 0.5 + 0.5) * w as f32 - 0.5,
        (p[1] * 0.5 + 0.5) * h as f32 - 0.5,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn red_out_glows_in_the_field_and_is_black_outside() {
        // the middle is REDOUT_RGBA itself; the edge of the field darker, the same hue
        let mid = redout_pixel([0.0, 0.0], None, Some((0.86, 0.04)), true);
        assert_eq!(mid, super::super::REDOUT_RGBA);
        let rim = redout_pixel([0.0, 0.8], None, Some((0.86, 0.04)), true);
        assert!(rim[0] < mid[0] && rim[0] > 120, "{rim:?}");
        assert!(rim[1] < 20 && rim[2] < 20, "{rim:?}");
        // past the mask black: the octagon reaches wider across than a circle of its
        // height, and its corners are cut
        let field = Some((0.86, 0.04));
        assert_eq!(redout_pixel([0.0, 0.95], None, field, true), [0, 0, 0, 255]);
        assert!(redout_pixel([0.95, 0.0], None, field, true)[0] > 100);
        assert_eq!(
            redout_pixel([0.95, 0.0], None, field, false),
            [0, 0, 0, 255]
        );
        assert_eq!(redout_pixel([0.8, 0.8], None, field, true), [0, 0, 0, 255]);
        // without a vignette the glow reaches the frame's corners, unless the distortion
        // takes them past the source
        assert!(redout_pixel([1.25, 1.0], None, None, true)[0] > 100);
        assert_eq!(
            redout_pixel([1.25, 1.0], Some((0.3, 1.25)), None, true),
            [0, 0, 0, 255]
        );
        assert!(redout_pixel([1.0, 0.6], Some((0.3, 1.25)), None, true)[0] > 100);
        // sRGB round trip
        for v in [0.0, 0.002, 0.2, 0.5, 1.0] {
            assert!((srgb_to_linear(linear_to_srgb(v)) - v).abs() < 1e-9);
        }
    }

    #[test]
    fn the_shaders_red_out_is_the_twins() {
        // shaders/post.wgsl's constants: REDOUT_RGBA's linear light and the falloff
        let src = include_str!("../../shaders/post.wgsl");
        let line = src
            .lines()
            .find(|l| l.starts_with("const REDOUT_LINEAR"))
            .unwrap();
        let inner = &line[line.find("vec3<f32>(").unwrap() + 10..line.rfind(')').unwrap()];
        let got: Vec<f32> = inner
            .split(',')
            .map(|v| v.trim().parse().unwrap())
            .collect();
        let want = redout_glow(0.0);
        for k in 0..3 {
            assert!((got[k] - want[k]).abs() < 2e-6, "{got:?} against {want:?}");
        }
        assert!(src.contains(&format!("const REDOUT_FALLOFF: f32 = {REDOUT_FALLOFF};")));
    }

    #[test]
    fn distortion_fixes_the_centre_and_pushes_the_corners_by_k() {
        assert_eq!(distort_source([0.0, 0.0], 0.3, 1.25), [0.0, 0.0]);
        let corner = [1.25, 1.0];
        let s = distort_source(corner, 0.3, 1.25);
        assert!((s[0] / corner[0] - 1.3).abs() < 1e-6 && (s[1] / corner[1] - 1.3).abs() < 1e-6);
        assert_eq!(distort_source([0.5, 0.5], 0.0, 1.0), [0.5, 0.5]);
        let p = pixel_to_point(10, 20, 64, 32);
        let back = point_to_pixel(p, 64, 32);
        assert!((back[0] - 10.0).abs() < 1e-4 && (back[1] - 20.0).abs() < 1e-4);
    }

    #[test]
    fn the_octagonal_field_has_flat_sides_and_cut_corners() {
        // a round field: the distance; an octagon: flat top and sides, corners cut
        assert!((field_radius([0.6, 0.8], false) - 1.0).abs() < 1e-6);
        assert_eq!(field_radius([0.0, 0.9], true), 0.9);
        assert!((field_radius([OCTAGON_WIDTH, 0.0], true) - 1.0).abs() < 1e-6);
        assert!((field_radius([1.0, OCTAGON_CORNER - 1.0], true) - 1.0).abs() < 1e-6);
        // wider than the circle across, the corners nearer than the square's
        assert!(field_radius([1.1, 0.0], true) < 1.0 && field_radius([1.1, 0.0], false) > 1.0);
        assert!(field_radius([0.95, 0.95], true) > 1.0);
        assert!(field_radius([0.7, 0.7], true) < 1.0);
    }

    #[test]
    fn vignette_is_one_inside_and_zero_outside() {
        assert_eq!(vignette(0.0, 1.0, 0.1), 1.0);
        assert_eq!(vignette(0.9, 1.0, 0.1), 1.0);
        assert_eq!(vignette(1.0, 1.0, 0.1), 0.0);
        assert!((vignette(0.95, 1.0, 0.1) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn the_exposure_saturates_softly_and_follows_its_target_with_tau() {
        // the shoulder: monotone, never past white; near black the tone curve's power (a
        // tenth of the light is 10^-TONE_POWER of the signal, not a tenth)
        assert_eq!(expose(0.0, 3.0), 0.0);
        assert!(expose(1e6, 1.0) <= 1.0 && expose(1e6, 1.0) > 0.999);
        assert!((expose(0.001, 1.0) - (1.0 - (-0.001f32.powf(TONE_POWER)).exp())).abs() < 1e-6);
        assert!((expose(0.01, 1.0) / expose(0.001, 1.0) - 10f32.powf(TONE_POWER)).abs() < 0.1);
        assert!(expose(0.5, 1.0) < expose(0.6, 1.0));
        // a colour keeps its hue's ratios below the shoulder: one factor for the channels
        let c = expose_rgb([0.002, 0.001, 0.0005], 1.0);
        assert!(
            (c[0] / c[1] - 2.0).abs() < 0.01 && (c[1] / c[2] - 2.0).abs() < 0.01,
            "{c:?}"
        );
        // issue 21: and at the shoulder too. A bright orange wall keeps its ratios where it
        // fits under 1, and past that only the channel that would pass 1 is held there: its
        // saturation stays an orange's; its luminance is the tone curve's; a white highlight
        // still clips to white
        let orange = [0.6, 0.2, 0.12];
        for gain in [1.0, 3.0, 10.0, 100.0] {
            let c = expose_rgb(orange, gain);
            assert!(c.iter().all(|&v| (0.0..=1.0 + 1e-6).contains(&v)), "{c:?}");
            let l = luminance(c.map(f64::from)) as f32;
            assert!((l - expose(luminance(orange.map(f64::from)) as f32, gain)).abs() < 1e-5);
            assert!(c[0] >= c[1] && c[1] >= c[2], "{c:?}");
        }
        let c = expose_rgb(orange, 1.0);
        assert!(
            (c[0] / c[1] - 3.0).abs() < 0.01 && (c[1] / c[2] - 5.0 / 3.0).abs() < 0.01,
            "{c:?}"
        );
        // red past 1 at three times that: held at 1, still an orange (each channel's own
        // shoulder gave 0.84, 0.46, 0.31 here, as saturated, but it squeezes the channels'
        // ratios from the middle tones up: the gallery's near walls were 0.1 less saturated);
        // far past the metered exposure (ten times) it runs toward white, as a sensor's do
        let c = expose_rgb(orange, 3.0);
        assert!(c[0] > 0.999 && (c[0] - c[2]) / c[0] > 0.6, "{c:?}");
        let c = expose_rgb(orange, 10.0);
        assert!(c[2] > 0.8, "{c:?}");
        let c = expose_rgb([8.0, 8.2, 7.9], 10.0);
        assert!(c.iter().all(|&v| v > 0.99), "{c:?}");
        assert_eq!(expose_rgb([0.0; 3], 5.0), [0.0; 3]);
        // after one τ, 1 − 1/e of the way in the log of the gain; after 5 τ, there
        let g = exposure_step(1.0, 8.0, 0.25, 0.25);
        assert!((g.ln() / 8f32.ln() - 0.632).abs() < 1e-3, "{g}");
        let mut g = 1.0;
        for _ in 0..50 {
            g = exposure_step(g, 8.0, 0.025, 0.25);
        }
        assert!((g - 8.0).abs() < 0.15, "{g}");
        // no time, a negative or non-finite one: no step
        assert_eq!(exposure_step(2.0, 8.0, 0.0, 0.25), 2.0);
        assert_eq!(exposure_step(2.0, 8.0, f32::NAN, 0.25), 2.0);
    }

    #[test]
    fn the_signal_target_puts_the_median_at_the_key_unless_the_peak_passes() {
        let grey = |l: f32| ([l; 3], 1.0);
        let signal = |l: f32, g: f32| expose(l, g).powf(1.0 / 2.2);
        // a flat wall: its median (and every ray) at the key
        let s = vec![grey(0.01); 9];
        let g = signal_target(&s, 0.5, 0.95, 0.05, 1000.0);
        assert!((signal(0.01, g) - 0.5).abs() < 1e-3, "{g}");
        // a bright near tenth caps it: the peak at 0.8, the median under the key
        let mut s = vec![grey(0.01); 9];
        s.push(grey(0.5));
        s.push(grey(0.5));
        let g = signal_target(&s, 0.5, 0.8, 0.05, 1000.0);
        assert!(
            (signal(0.5, g) - 0.8).abs() < 1e-3 && signal(0.01, g) < 0.5,
            "{g}"
        );
        // nothing lit: the most gain; the range's ends
        assert_eq!(signal_target(&[grey(0.0)], 0.5, 0.8, 0.05, 40.0), 40.0);
        assert_eq!(signal_target(&[], 0.5, 0.8, 0.05, 40.0), 40.0);
        assert_eq!(signal_target(&[grey(1e-9)], 0.5, 0.8, 0.05, 40.0), 40.0);
        assert_eq!(signal_target(&[grey(1e6)], 0.5, 0.8, 0.05, 40.0), 0.05);
        // a NaN ray is left out, never reaches the gain
        let g = signal_target(&[grey(f32::NAN), grey(0.01)], 0.5, 0.95, 0.05, 1000.0);
        assert!(g.is_finite() && (signal(0.01, g) - 0.5).abs() < 1e-3);
    }

    #[test]
    fn mucous_cover_is_soft_and_the_sheen_is_broad() {
        // the cover rises over a band of the baked weight, not at a step
        assert_eq!(mucous_cover(0.0, 0.5), 0.0);
        // where nothing was baked, however thick the film's texture
        assert_eq!(mucous_cover(0.0, 1.0), 0.0);
        assert!(mucous_cover(1e-6, 1.0) > 0.0);
        assert_eq!(mucous_cover(1.0, 0.5), 1.0);
        let mid = mucous_cover(0.5, 0.5);
        assert!((mid - 0.5).abs() < 1e-6);
        let steepest = (0..100)
            .map(|k| {
                mucous_cover((k + 1) as f32 / 100.0, 0.5) - mucous_cover(k as f32 / 100.0, 0.5)
            })
            .fold(0.0f32, f32::max);
        assert!(steepest < 0.04, "{steepest}");
        // the film's thickness moves the edge
        assert!(mucous_cover(0.5, 1.0) > mucous_cover(0.5, 0.0) + 0.5);
        // the broad sheen still shines 25° off the lens's axis, the glint does not
        let c = 25f32.to_radians().cos();
        assert!(wet_specular(c, c, 1.0, 60.0, 0.35, 12.0) > 0.1);
        // a whole droplet glints though its wall is oblique; a thin film does not
        assert!(
            wet_specular(c, c, 1.0, 60.0, 0.0, 12.0) > 0.3,
            "{}",
            wet_specular(c, c, 1.0, 60.0, 0.0, 12.0)
        );
        assert!(wet_specular(c, c, 0.6, 60.0, 0.0, 12.0) < 0.01);
        assert_eq!(droplet_cos(1.0, 1.0), 1.0);
        assert_eq!(droplet_cos(0.5, 0.0), 0.5);
        assert!(droplet_cos(-1.0, 1.0).is_finite());
        // black plastic: dark where it faces the light but for its highlight
        assert!(tube_radiance(0.7, 1.0) < 0.01 && tube_radiance(1.0, 1.0) > 0.3);
        // the bands: none on the bending section, 2 mm every 50 mm past it
        assert_eq!(tube_band(50.0), 0.0);
        assert_eq!(tube_band(150.0), 1.0);
        assert_eq!(tube_band(175.0), 0.0);
        assert!(tube_band(150.9) > 0.4 && tube_band(151.2) == 0.0);
        assert_eq!(tube_radiance(-1.0, 1.0), 0.0);
    }

    #[test]
    fn falloff_is_inverse_square_and_clamped_at_the_lens() {
        assert_eq!(falloff(20.0, 2.0, 20.0), 1.0);
        assert!((falloff(40.0, 2.0, 20.0) - 0.25).abs() < 1e-7);
        assert_eq!(falloff(0.0, 2.0, 20.0), falloff(2.0, 2.0, 20.0));
        assert!(falloff(0.0, 2.0, 20.0).is_finite());
    }
}

/// An sRGB-encoded value (0 to 1) as linear light: what the colour target's format decodes.
pub fn srgb_to_linear(v: f64) -> f64 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear light (0 to 1) sRGB-encoded: what the colour target's format stores.
pub fn linear_to_srgb(v: f64) -> f64 {
    if v <= 0.0031308 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// A linear value (clamped to 0 to 1) as the byte an sRGB colour target stores.
pub fn srgb_byte(v: f64) -> u8 {
    (linear_to_srgb(v.clamp(0.0, 1.0)) * 255.0).round() as u8
}

/// How much darker red-out's glow is at the field's edge than in its middle, in linear light
/// (shaders/post.wgsl `REDOUT_FALLOFF`).
pub const REDOUT_FALLOFF: f32 = 0.45;

/// Red-out's linear colour `r` out in the field ([`field_radius`]): [`super::REDOUT_RGBA`]'s
/// light in the middle, falling off as r² to the edge (shaders/post.wgsl `redout_glow`).
pub fn redout_glow(r: f32) -> [f32; 3] {
    let k = 1.0 - REDOUT_FALLOFF * (r * r).min(1.0);
    std::array::from_fn(|c| srgb_to_linear(super::REDOUT_RGBA[c] as f64 / 255.0) as f32 * k)
}

/// A pixel of red-out at the centred point `p` as the lens pass draws it, sRGB bytes: the
/// glow, black where the barrel distortion (`distort`: its k and the aspect) reaches past
/// the source, in the vignette's mask (`field`: its radius and edge) where the scene has
/// them; the sensor's noise is not drawn here.
pub fn redout_pixel(
    p: [f32; 2],
    distort: Option<(f32, f32)>,
    field: Option<(f32, f32)>,
    octagon: bool,
) -> [u8; 4] {
    let r = field_radius(p, octagon);
    let inside = distort.is_none_or(|(k, aspect)| {
        let q = distort_source(p, k, aspect);
        q[0].abs() <= aspect && q[1].abs() <= 1.0
    });
    let mask =
        field.map_or(1.0, |(radius, edge)| vignette(r, radius, edge)) * f32::from(u8::from(inside));
    let [a, b, c] = redout_glow(r).map(|v| srgb_byte((v * mask) as f64));
    [a, b, c, 255]
}

/// Hermite smoothstep from `e0` to `e1` (WGSL's `smoothstep`).
pub fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    if e0 == e1 {
        return if x >= e0 { 1.0 } else { 0.0 };
    }
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Relative luminance of linear RGB (Rec. 709).
pub fn luminance(rgb: [f64; 3]) -> f64 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

/// The processor's tone curve's power on the gained radiance (issue 21): under 1 it
/// compresses the scene's range as a real video processor does (the light's inverse square
/// makes the near wall tens of times brighter than the wall 40 mm on; real frames show it a
/// few times brighter), while the far lumen still stays dark.
pub const TONE_POWER: f32 = 0.85;

/// The video processor's exposure (shaders/common.wgsl `expose`) of a grey: the gain, the
/// tone curve's power, then a soft shoulder, so radiance saturates smoothly toward 1 instead
/// of clipping.
pub fn expose(radiance: f32, gain: f32) -> f32 {
    expose_rgb([radiance; 3], gain)[0]
}

/// The exposure of a colour: the tone curve (its power, then the shoulder) acts on the
/// luminance alone, and the colour is scaled by one factor, so the hue and the saturation
/// keep their ratios up to the shoulder (issue 21: a shoulder on each channel ran the near
/// wall's three channels together into a milky white, where a real processor shows a bright
/// orange). Only a channel the factor would take past 1 is held at 1: the colour is mixed
/// toward the grey of the same luminance just so far, so a highlight still clips to white.
pub fn expose_rgb(radiance: [f32; 3], gain: f32) -> [f32; 3] {
    let g = radiance.map(|c| (c * gain).max(0.0));
    let l = luminance(g.map(f64::from)) as f32;
    if !(l > 0.0) {
        return [0.0; 3];
    }
    let k = l.max(1e-6).powf(TONE_POWER - 1.0);
    let toned = 1.0 - (-l * k).exp();
    let c = g.map(|c| c * toned / l);
    let top = c[0].max(c[1]).max(c[2]);
    if top <= 1.0 {
        return c;
    }
    let t = (top - 1.0) / (top - toned);
    c.map(|v| v + (toned - v) * t)
}

/// The gain that puts the video signal (each sample's radiance through [`expose`], then the
/// display's gamma) at a weighted median of `key`, unless its bright tenth (of the samples,
/// unweighted: of the picture) would pass `peak`
/// (issue 21: a processor meters the signal it sends, not the scene's radiance; metering
/// radiance held a stomach whose near wall is tens of times brighter than the rest down to
/// a dark picture). Bisection in the log of the gain, in [min, max]; `max` when nothing
/// is lit.
pub fn signal_target(samples: &[([f32; 3], f64)], key: f32, peak: f32, min: f32, max: f32) -> f32 {
    let total: f64 = samples.iter().map(|s| s.1).sum();
    let lum = |c: &[f32; 3]| luminance(c.map(f64::from)) as f32;
    if !(total > 0.0) || samples.iter().all(|s| !(lum(&s.0) > 0.0)) {
        return max;
    }
    // the signal's luma (Rec. 601, as a processor's video and the photographs' statistics
    // take it): a saturated orange has less of it than its luminance's encoding says
    let signal = |c: [f32; 3], g: f32| {
        let e = expose_rgb(c, g).map(|v| v.max(0.0).powf(1.0 / 2.2));
        0.299 * e[0] + 0.587 * e[1] + 0.114 * e[2]
    };
    let mut sorted: Vec<([f32; 3], f64)> = samples
        .iter()
        .filter(|s| lum(&s.0).is_finite())
        .copied()
        .collect();
    sorted.sort_by(|a, b| lum(&a.0).total_cmp(&lum(&b.0)));
    // the median by the rays' (centre) weights; the bright tenth over the picture, each ray
    // alike (a near wall at the field's rim, where the weights are low, is still a tenth of
    // the picture blown out)
    let last = sorted.last().map(|s| s.0).unwrap_or([0.0; 3]);
    let mut acc = 0.0;
    let p50 = sorted
        .iter()
        .find(|(_, w)| {
            acc += w;
            acc >= 0.5 * total
        })
        .map_or(last, |s| s.0);
    let p90 = sorted[((sorted.len() as f64 * 0.9) as usize).min(sorted.len() - 1)].0;
    let too_bright = |g: f32| signal(p50, g) > key || signal(p90, g) > peak;
    let (mut lo, mut hi) = (min.max(1e-6).ln(), max.max(min).ln());
    if !too_bright(hi.exp()) {
        return max;
    }
    if too_bright(lo.exp()) {
        return min;
    }
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if too_bright(mid.exp()) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    lo.exp()
}

/// One step of the exposure toward its target after `dt_s`, with time constant `tau_s`
/// (first order, in the log of the gain: a change by a factor takes the same time up or down).
pub fn exposure_step(gain: f32, target: f32, dt_s: f32, tau_s: f32) -> f32 {
    if !(dt_s > 0.0) || !dt_s.is_finite() {
        return gain;
    }
    let a = if tau_s > 0.0 {
        1.0 - (-dt_s / tau_s).exp()
    } else {
        1.0
    };
    (gain.ln() + (target.ln() - gain.ln()) * a).exp()
}

/// How far a droplet turns the film's normal toward the lamp (shaders/common.wgsl).
pub const DROPLET_TURN: f32 = 0.75;

/// The cosine with the lamp of the film's normal turned toward it where the gloss map holds a
/// whole droplet (shaders/common.wgsl `drop_normal`), from the film normal's own cosine `c`.
pub fn droplet_cos(c: f32, gloss: f32) -> f32 {
    let w = smoothstep(0.7, 1.0, gloss) * DROPLET_TURN;
    // |(1 − w) n + w l|² = (1 − w)² + w² + 2 w (1 − w) c
    let len = ((1.0 - w) * (1.0 - w) + w * w + 2.0 * w * (1.0 - w) * c)
        .max(1e-12)
        .sqrt();
    ((1.0 - w) * c + w) / len
}

/// The wet film's specular (shaders/common.wgsl `wet_specular`), for the light at the
/// camera: `c_bumped` and `c_smooth` the cosines of the film's normal (`film_normal`: the
/// bumped normal's tilt kept at `FILM_BUMP`) and of the smooth normal with it.
pub fn wet_specular(
    c_bumped: f32,
    c_smooth: f32,
    gloss: f32,
    shininess: f32,
    sheen: f32,
    sheen_shininess: f32,
) -> f32 {
    gloss * droplet_cos(c_bumped, gloss).max(0.0).powf(shininess)
        + sheen * c_smooth.max(0.0).powf(sheen_shininess)
}

/// How much mucous covers a point (shaders/scene.wgsl `mucous_cover`): the baked weight
/// thresholded against the film's thickness; none at all where the weight is 0 (so a
/// triangle whose corners all weigh 0 needs no film: `layout::Split::film`).
pub fn mucous_cover(baked: f32, thickness: f32) -> f32 {
    if baked <= 0.0 {
        return 0.0;
    }
    let x = baked + (thickness - 0.5) * 0.6;
    let t = ((x - 0.25) / 0.5).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The scope's black plastic (shaders/tube.wgsl), radiance before the exposure: `c` the
/// cosine of its outward normal with the light at the tip (negative: its unlit inside),
/// `atten` the light there.
pub fn tube_radiance(c: f32, atten: f32) -> f32 {
    let c = c.max(0.0);
    atten * (0.00065 * c + 0.35 * c.powf(90.0))
}

/// How much of a printed band lies at `from_tip_mm` back from the tip (shaders/tube.wgsl
/// `tube_band`, without its screen-space softening): a 2 mm band every 50 mm past the first
/// 100 mm.
pub fn tube_band(from_tip_mm: f32) -> f32 {
    if from_tip_mm < 100.0 {
        return 0.0;
    }
    let d = (from_tip_mm - 50.0 * (from_tip_mm / 50.0).round()).abs();
    1.0 - smoothstep(0.9, 1.1, d)
}
