//! A picture measured as one measures a gastroscopy photograph (issue 21): pure statistics
//! over an RGBA image, the same for a frame of ours and for a real white-light photograph,
//! so that the two can be put side by side in numbers (`endobridge look`, tests/render.rs).
//!
//! Every statistic is taken on the picture scaled to [`HEIGHT`] pixels high (a photograph's
//! resolution and ours then count alike), over the *lit field*: the pixels of value over
//! 0.08 and the darker ones of which three quarters of the 33×33 neighbourhood is lit (the
//! round or octagonal field of the scope with the dark lumen inside it, not the black frame
//! round it). Inside it:
//! - a *highlight* (a specular reflection) is a pixel of saturation under 0.25 and value over
//!   0.85 that stands at least 20 levels above the mean value of the field's pixels in its
//!   33×33 neighbourhood;
//! - *tissue* is a field pixel that is neither near-black (value under 0.08) nor a highlight.
//!
//! Sits beside the renderer, not in it: it reads pixels only, and opens nothing. Its
//! `runs` counts the straight runs of a picture's edges (a polygon's silhouette, a seam).

use image::RgbaImage;

pub mod runs;

/// Which real photographs a view is held to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Region {
    Oesophagus,
    Stomach,
    /// Measured, not held to ranges: one small real frame of a bulb was on hand (issue 21), and
    /// tests/render.rs holds the view's colour near it.
    Duodenum,
    /// Not held to photographs (red-out: the wall on the lens).
    None,
}

/// A fixed view of the phantom: caption, insertion (mm), up/down and left/right knobs (°),
/// the photographs it is held to, and whether it looks along the lumen (its depth counts).
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub caption: &'static str,
    pub insertion_mm: f64,
    pub ud_deg: f64,
    pub lr_deg: f64,
    pub region: Region,
    pub along: bool,
}

const fn view(
    caption: &'static str,
    insertion_mm: f64,
    (ud_deg, lr_deg): (f64, f64),
    region: Region,
    along: bool,
) -> View {
    View {
        caption,
        insertion_mm,
        ud_deg,
        lr_deg,
        region,
        along,
    }
}

/// The gallery's views of the phantom (`endobridge gallery`, `endobridge look`): down the
/// oesophagus, the junction, the stomach, back at the cardia, the duodenal bulb past the
/// pylorus, and the wall on the lens.
/// The knobs (up/down, left/right, °) of the views down the stomach aim the lens along its
/// lumen, as an endoscopist steers it (issue 21: the J's body bends away from the line the
/// shaft comes in on, so with the knobs at rest the lens looks at the greater curve's wall).
pub const PHANTOM_VIEWS: [View; 9] = [
    view("oesophagus", 100.0, (0.0, 0.0), Region::Oesophagus, true),
    view("Z-line", 240.0, (0.0, 0.0), Region::Oesophagus, true),
    view(
        "stomach body, folds",
        420.0,
        (120.0, 0.0),
        Region::Stomach,
        false,
    ),
    view(
        "body, down the lumen",
        330.0,
        (30.0, 30.0),
        Region::Stomach,
        true,
    ),
    view(
        "antrum and pylorus",
        470.0,
        (15.0, 30.0),
        Region::Stomach,
        true,
    ),
    view(
        "retroflexion, shaft",
        450.0,
        (200.0, 0.0),
        Region::Stomach,
        false,
    ),
    view(
        "mucous close-up",
        380.0,
        (60.0, 0.0),
        Region::Stomach,
        false,
    ),
    view("duodenal bulb", 725.0, (0.0, 0.0), Region::Duodenum, false),
    view(
        "red-out: on the wall",
        120.0,
        (60.0, 0.0),
        Region::None,
        false,
    ),
];

/// A bare mesh's views (`endobridge gallery --mesh`, `endobridge look --scene MESH`):
/// caption, where along its centre line as a fraction of its length, the up/down knob (°).
pub const MESH_VIEWS: [(&str, f64, f64); 4] = [
    ("entry", 0.3, 0.0),
    ("middle, folds", 0.55, 0.0),
    ("far end", 0.8, 0.0),
    ("retroflexion", 0.6, 180.0),
];

/// A bare mesh's [`MESH_VIEWS`] along a centre line `length_mm` long, held to `region`'s
/// photographs (none looks along a lumen: a mesh's shape is not known).
pub fn mesh_views(length_mm: f64, region: Region) -> Vec<View> {
    MESH_VIEWS
        .iter()
        .map(|&(caption, f, ud_deg)| View {
            caption,
            insertion_mm: f * length_mm,
            ud_deg,
            lr_deg: 0.0,
            region,
            along: false,
        })
        .collect()
}

/// The height every picture is scaled to before it is measured.
pub const HEIGHT: u32 = 512;

/// What a picture's lit field looks like, in numbers.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct LookStats {
    /// Pixels of the lit field (at [`HEIGHT`]).
    pub field_px: usize,
    /// Mean red over mean green of the tissue.
    pub r_over_g: f64,
    /// Mean blue over mean red of the tissue.
    pub b_over_r: f64,
    /// Mean HSV saturation of the tissue.
    pub saturation: f64,
    /// Share of the field that is a specular highlight.
    pub highlight_share: f64,
    /// Share of the highlight pixels in components of 1 to 3 pixels (salt specks).
    pub speck_fraction: f64,
    /// Fine-scale contrast: the standard deviation over the tissue of
    /// (Y − its 5×5 mean) / its 17×17 mean (the tissue's means; only where the 17×17
    /// neighbourhood is the field's, not its rim).
    pub fine_contrast: f64,
    /// Share of the field at 250 or more in every channel (blown out).
    pub clipped_share: f64,
    /// Mean luminance of the field's centre (within 0.2 of its radius) over that of its
    /// outer ring (0.6 to 0.9 of its radius): looking along a lumen, the far lumen against
    /// the near wall.
    pub depth_ratio: f64,
    /// Mean HSV saturation of the brightest tenth of the tissue (by value): the near wall's
    /// colour, which a processor that runs the channels together washes out to a milky white.
    pub bright_saturation: f64,
    /// How the highlights lie (Clark and Evans's index of their spots' middles: the mean
    /// distance to the nearest other spot over what spots strewn at random at the same
    /// density would give): under 1 clustered, 1 at random, over 1 evenly spread; none for
    /// fewer than 5 spots.
    pub clustering: Option<f64>,
}

/// The picture scaled to [`HEIGHT`] pixels high (kept as it is when it already is).
pub fn at_height(img: &RgbaImage) -> RgbaImage {
    if img.height() == HEIGHT || img.height() == 0 {
        return img.clone();
    }
    let w = ((img.width() as f64 * HEIGHT as f64 / img.height() as f64).round() as u32).max(1);
    image::imageops::resize(img, w, HEIGHT, image::imageops::FilterType::Triangle)
}

/// Box means of a plane by a summed-area table, the box clipped at the borders.
struct Boxes {
    w: usize,
    h: usize,
    sat: Vec<f64>,
}

impl Boxes {
    fn new(plane: &[f64], w: usize, h: usize) -> Self {
        let mut sat = vec![0.0; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0.0;
            for x in 0..w {
                row += plane[y * w + x];
                sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
            }
        }
        Self { w, h, sat }
    }

    /// The table of a mask, 1 where it is set: its box means are the share of the box set.
    fn of_mask(mask: &[bool], w: usize, h: usize) -> Self {
        Self::new(
            &mask.iter().map(|&m| m as u8 as f64).collect::<Vec<_>>(),
            w,
            h,
        )
    }

    /// Mean over the (2r+1)² box round (x, y), clipped to the picture.
    fn mean(&self, x: usize, y: usize, r: usize) -> f64 {
        let (x0, y0) = (x.saturating_sub(r), y.saturating_sub(r));
        let (x1, y1) = ((x + r + 1).min(self.w), (y + r + 1).min(self.h));
        let s = |x: usize, y: usize| self.sat[y * (self.w + 1) + x];
        let sum = s(x1, y1) - s(x0, y1) - s(x1, y0) + s(x0, y0);
        sum / ((x1 - x0) * (y1 - y0)).max(1) as f64
    }
}

/// Rec. 601 luma of 8-bit channels, 0 to 255.
fn luma(p: [u8; 4]) -> f64 {
    0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
}

/// HSV value and saturation, 0 to 1.
fn value_saturation(p: [u8; 4]) -> (f64, f64) {
    let max = p[0].max(p[1]).max(p[2]) as f64;
    let min = p[0].min(p[1]).min(p[2]) as f64;
    let s = if max > 0.0 { (max - min) / max } else { 0.0 };
    (max / 255.0, s)
}

/// The masks the statistics are taken over, at [`HEIGHT`].
pub struct Masks {
    pub width: u32,
    pub height: u32,
    pub field: Vec<bool>,
    pub highlight: Vec<bool>,
    pub tissue: Vec<bool>,
}

/// The lit field, its highlights and its tissue of a picture already at [`HEIGHT`].
pub fn masks(img: &RgbaImage) -> Masks {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px = |i: usize| img.as_raw()[i * 4..i * 4 + 4].try_into().unwrap_or([0; 4]);
    let vs: Vec<(f64, f64)> = (0..w * h).map(|i| value_saturation(px(i))).collect();
    let v: Vec<f64> = vs.iter().map(|p| p.0).collect();
    // lit pixels, and the dark ones mostly surrounded by lit ones (the dark lumen inside the
    // field), not the black frame round it
    let lit: Vec<bool> = v.iter().map(|&x| x > 0.08).collect();
    let boxes = Boxes::of_mask(&lit, w, h);
    let mut field = vec![false; w * h];
    let mut highlight = vec![false; w * h];
    let mut tissue = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            field[i] = lit[i] || boxes.mean(x, y, 16) > 0.75;
        }
    }
    // a highlight stands above its neighbourhood within the field: the black frame round the
    // field is no neighbour (the bright wall at the field's edge is not a reflection)
    let fv: Vec<f64> = (0..w * h)
        .map(|i| if field[i] { v[i] } else { 0.0 })
        .collect();
    let fbox = Boxes::new(&fv, w, h);
    let fcount = Boxes::of_mask(&field, w, h);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !field[i] {
                continue;
            }
            let (val, sat) = vs[i];
            let around = fbox.mean(x, y, 16) / fcount.mean(x, y, 16).max(1e-9);
            highlight[i] = sat < 0.25 && val > 0.85 && val - around >= 20.0 / 255.0;
            tissue[i] = !highlight[i] && val >= 0.08;
        }
    }
    Masks {
        width: w as u32,
        height: h as u32,
        field,
        highlight,
        tissue,
    }
}

/// Clark and Evans's index of points in an area of `area` pixels (see
/// [`LookStats::clustering`]); none for fewer than 5 points.
fn clark_evans(points: &[(f64, f64)], area: f64) -> Option<f64> {
    if points.len() < 5 || !(area > 0.0) {
        return None;
    }
    let nearest = |i: usize| {
        let (x, y) = points[i];
        points
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(_, &(u, v))| (u - x).powi(2) + (v - y).powi(2))
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    };
    let mean = (0..points.len()).map(nearest).sum::<f64>() / points.len() as f64;
    let expected = 0.5 / (points.len() as f64 / area).sqrt();
    Some(mean / expected)
}

/// The middles of the components [`components`] labelled, in a picture `w` wide.
fn component_middles(label: &[usize], sizes: &[usize], w: usize) -> Vec<(f64, f64)> {
    let mut sums = vec![(0.0, 0.0); sizes.len()];
    for (i, &l) in label.iter().enumerate() {
        if l != usize::MAX {
            sums[l].0 += (i % w) as f64;
            sums[l].1 += (i / w) as f64;
        }
    }
    sums.iter()
        .zip(sizes)
        .map(|(&(x, y), &n)| (x / n as f64, y / n as f64))
        .collect()
}

/// The 8-connected components of a mask: each pixel's component (usize::MAX off the mask)
/// and each component's size.
fn components(mask: &[bool], w: usize, h: usize) -> (Vec<usize>, Vec<usize>) {
    let mut label = vec![usize::MAX; w * h];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !mask[start] || label[start] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        let mut n = 0;
        label[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            n += 1;
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for dy in -1..=1isize {
                for dx in -1..=1isize {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if mask[j] && label[j] == usize::MAX {
                        label[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        sizes.push(n);
    }
    (label, sizes)
}

/// The statistics of a picture (any size: it is scaled to [`HEIGHT`] first).
pub fn stats(img: &RgbaImage) -> LookStats {
    let img = at_height(img);
    let m = masks(&img);
    let (w, h) = (m.width as usize, m.height as usize);
    let raw = img.as_raw();
    let px = |i: usize| -> [u8; 4] { [raw[i * 4], raw[i * 4 + 1], raw[i * 4 + 2], raw[i * 4 + 3]] };
    let y: Vec<f64> = (0..w * h).map(|i| luma(px(i))).collect();
    // the local means are over the tissue alone: the black frame, the dark lumen and the
    // highlights round a pixel are no grain of the mucosa
    let ymask: Vec<f64> = (0..w * h)
        .map(|i| if m.tissue[i] { y[i] } else { 0.0 })
        .collect();
    let ybox = Boxes::new(&ymask, w, h);
    let tbox = Boxes::of_mask(&m.tissue, w, h);
    let fbox = Boxes::of_mask(&m.field, w, h);
    let mut nc = 0usize;
    let local = |x: usize, yy: usize, r: usize| ybox.mean(x, yy, r) / tbox.mean(x, yy, r).max(1e-9);
    let field_px = m.field.iter().filter(|&&f| f).count();
    let (mut sr, mut sg, mut sb, mut ssat, mut nt) = (0.0, 0.0, 0.0, 0.0, 0usize);
    let (mut c1, mut c2) = (0.0, 0.0);
    let mut clipped = 0usize;
    let (mut cx, mut cy) = (0.0, 0.0);
    for i in 0..w * h {
        if !m.field[i] {
            continue;
        }
        let p = px(i);
        cx += (i % w) as f64;
        cy += (i / w) as f64;
        if p[0] >= 250 && p[1] >= 250 && p[2] >= 250 {
            clipped += 1;
        }
        if !m.tissue[i] {
            continue;
        }
        sr += p[0] as f64;
        sg += p[1] as f64;
        sb += p[2] as f64;
        ssat += value_saturation(p).1;
        nt += 1;
        let (x, yy) = (i % w, i / w);
        // the grain is measured well inside the field: at its rim a JPEG's ringing against
        // the black frame is no grain of the mucosa
        if fbox.mean(x, yy, 8) < 0.98 {
            continue;
        }
        let d = (y[i] - local(x, yy, 2)) / local(x, yy, 8).max(1.0);
        c1 += d;
        c2 += d * d;
        nc += 1;
    }
    // the near wall's colour: the brightest tenth of the tissue
    let mut by_value: Vec<(f64, f64)> = (0..w * h)
        .filter(|&i| m.tissue[i])
        .map(|i| value_saturation(px(i)))
        .collect();
    by_value.sort_by(|a, b| b.0.total_cmp(&a.0));
    // (every pixel at the tenth's value or brighter: ties are not cut by their place)
    let tenth = by_value.len().div_ceil(10);
    let bright_saturation = if tenth > 0 {
        let at = by_value[tenth - 1].0;
        let top: Vec<f64> = by_value
            .iter()
            .take_while(|p| p.0 >= at)
            .map(|p| p.1)
            .collect();
        top.iter().sum::<f64>() / top.len() as f64
    } else {
        0.0
    };
    // the highlights' spots, labelled once: their middles, and the pixels in specks of 1-3
    let (label, sizes) = components(&m.highlight, w, h);
    let clustering = clark_evans(&component_middles(&label, &sizes, w), field_px as f64);
    let hl = m.highlight.iter().filter(|&&f| f).count();
    let specks = label
        .iter()
        .filter(|&&l| l != usize::MAX && (1..=3).contains(&sizes[l]))
        .count();
    let ntf = nt.max(1) as f64;
    let ncf = nc.max(1) as f64;
    let mean_c = c1 / ncf;
    // the far lumen against the near wall: the field's centre and its outer ring
    let depth_ratio = if field_px > 0 {
        let (cx, cy) = (cx / field_px as f64, cy / field_px as f64);
        let radius = (field_px as f64 / std::f64::consts::PI).sqrt();
        let (mut inner, mut ni, mut outer, mut no) = (0.0, 0usize, 0.0, 0usize);
        for i in 0..w * h {
            if !m.field[i] {
                continue;
            }
            let r = (((i % w) as f64 - cx).powi(2) + ((i / w) as f64 - cy).powi(2)).sqrt() / radius;
            if r < 0.2 {
                inner += y[i];
                ni += 1;
            } else if (0.6..0.9).contains(&r) {
                outer += y[i];
                no += 1;
            }
        }
        let inner = inner / ni.max(1) as f64;
        let outer = outer / no.max(1) as f64;
        if outer > 0.0 { inner / outer } else { 0.0 }
    } else {
        0.0
    };
    LookStats {
        field_px,
        r_over_g: if sg > 0.0 { sr / sg } else { 0.0 },
        b_over_r: if sr > 0.0 { sb / sr } else { 0.0 },
        saturation: ssat / ntf,
        highlight_share: hl as f64 / field_px.max(1) as f64,
        speck_fraction: if hl > 0 {
            specks as f64 / hl as f64
        } else {
            0.0
        },
        fine_contrast: (c2 / ncf - mean_c * mean_c).max(0.0).sqrt(),
        clipped_share: clipped as f64 / field_px.max(1) as f64,
        depth_ratio,
        bright_saturation,
        clustering,
    }
}

/// The 5th, 50th and 95th percentiles of values (nearest rank); zeros for none.
pub fn percentiles(values: &[f64]) -> [f64; 3] {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return [0.0; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    [at(0.05), at(0.5), at(0.95)]
}

/// The real photographs' ranges (5th to 95th percentile) that issue 21 measured, by region:
/// (R/G, B/R, saturation, highlight share, fine contrast), and those measured since (the near
/// wall's saturation, the highlights' clustering; none where too few photographs hold them).
pub struct Ranges {
    pub r_over_g: (f64, f64),
    pub b_over_r: (f64, f64),
    pub saturation: (f64, f64),
    pub highlight_share: (f64, f64),
    pub fine_contrast: (f64, f64),
    pub bright_saturation: Option<(f64, f64)>,
    pub clustering: Option<(f64, f64)>,
}

impl Region {
    /// The real photographs' ranges for this region.
    pub fn ranges(self) -> Option<&'static Ranges> {
        match self {
            Region::Oesophagus => Some(&REAL_OESOPHAGUS),
            Region::Stomach => Some(&REAL_STOMACH),
            Region::Duodenum | Region::None => None,
        }
    }
}

/// 32 real stomach photographs.
pub const REAL_STOMACH: Ranges = Ranges {
    r_over_g: (1.51, 2.08),
    b_over_r: (0.31, 0.55),
    saturation: (0.48, 0.70),
    highlight_share: (0.0, 0.013),
    fine_contrast: (0.031, 0.10),
    // 38 stomach and retroflexion frames (EGD-Barcelona, Kvasir/GastroVision samples): the
    // near wall 0.29-0.60 (median 0.46; the upper bound is the 22 stomach frames' own 95th,
    // 0.61), the clustering 0.38-0.70 (median 0.53, of the 35 with 5 spots or more)
    bright_saturation: Some((0.29, 0.61)),
    clustering: Some((0.38, 0.70)),
};

/// 15 real oesophagus and Z-line photographs.
pub const REAL_OESOPHAGUS: Ranges = Ranges {
    r_over_g: (1.28, 1.81),
    b_over_r: (0.47, 0.79),
    saturation: (0.25, 0.54),
    highlight_share: (0.0, 0.006),
    fine_contrast: (0.018, 0.075),
    // the 6 frames on hand are too few for a range (their near wall's saturation 0.11-0.20:
    // pale, the wall at the lens near white; their highlights 5 with spots enough)
    bright_saturation: None,
    clustering: None,
};

impl Ranges {
    /// What of `s` lies outside these ranges, one line each (empty: all inside).
    pub fn outside(&self, s: &LookStats) -> Vec<String> {
        let mut out = Vec::new();
        // (a share in percent, as `endobridge look` prints it)
        let mut check = |name: &str, v: f64, (lo, hi): (f64, f64), percent: bool| {
            if !(lo..=hi).contains(&v) {
                out.push(if percent {
                    format!(
                        "{name} {:.2} % outside {:.1}..{:.1} %",
                        100.0 * v,
                        100.0 * lo,
                        100.0 * hi
                    )
                } else {
                    format!("{name} {v:.3} outside {lo}..{hi}")
                });
            }
        };
        check("R/G", s.r_over_g, self.r_over_g, false);
        check("B/R", s.b_over_r, self.b_over_r, false);
        check("saturation", s.saturation, self.saturation, false);
        check(
            "highlight share",
            s.highlight_share,
            self.highlight_share,
            true,
        );
        check("fine contrast", s.fine_contrast, self.fine_contrast, false);
        if let Some(r) = self.bright_saturation {
            check("near wall's saturation", s.bright_saturation, r, false);
        }
        if let (Some(r), Some(c)) = (self.clustering, s.clustering) {
            check("highlights' clustering", c, r, false);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(w: u32, h: u32, f: impl Fn(u32, u32, f64) -> [u8; 4]) -> RgbaImage {
        let (cx, cy, r) = (w as f64 / 2.0, h as f64 / 2.0, h as f64 * 0.45);
        RgbaImage::from_fn(w, h, |x, y| {
            let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt() / r;
            image::Rgba(if d < 1.0 { f(x, y, d) } else { [0, 0, 0, 255] })
        })
    }

    #[test]
    fn a_flat_salmon_disc_has_its_colour_and_no_contrast() {
        let img = disc(640, 512, |_, _, _| [200, 110, 80, 255]);
        let s = stats(&img);
        assert!((s.r_over_g - 200.0 / 110.0).abs() < 0.01, "{s:?}");
        assert!((s.b_over_r - 0.4).abs() < 0.01, "{s:?}");
        assert!((s.saturation - 0.6).abs() < 0.01, "{s:?}");
        assert!(s.fine_contrast < 0.01, "{s:?}");
        assert_eq!(s.highlight_share, 0.0);
        // the field is the disc (radius 0.45 of the height), give or take its dilated rim
        let area = std::f64::consts::PI * (0.45 * 512.0f64).powi(2);
        assert!(
            (s.field_px as f64 / area - 1.0).abs() < 0.08,
            "{}",
            s.field_px
        );
        assert!((s.depth_ratio - 1.0).abs() < 0.01);
        // a flat colour is no mucosa: its missing grain is named
        let out = REAL_STOMACH.outside(&s);
        assert_eq!(out.len(), 1, "{out:?}");
        assert!(out[0].starts_with("fine contrast 0.000"), "{out:?}");
    }

    #[test]
    fn a_washed_out_near_wall_and_evenly_strewn_highlights_are_told() {
        // the same salmon, its bright rim kept in colour or run together into a milky pink
        let wall = |milky: bool| {
            disc(640, 512, move |_, _, d| {
                if d < 0.6 {
                    [150, 80, 55, 255]
                } else if milky {
                    [240, 200, 190, 255]
                } else {
                    [240, 128, 88, 255]
                }
            })
        };
        let (kept, milky) = (stats(&wall(false)), stats(&wall(true)));
        assert!((kept.bright_saturation - 0.633).abs() < 0.01, "{kept:?}");
        assert!(milky.bright_saturation < 0.25, "{milky:?}");
        assert!(
            REAL_STOMACH
                .outside(&milky)
                .iter()
                .any(|o| o.starts_with("near wall"))
        );
        // white 3×3 spots: on a regular grid (even: the index over 1, though the grid fills only
        // the middle of the field), in a few tight groups
        // (clustered: well under 1); fewer than 5 spots say nothing
        let spots = |at: &dyn Fn(u32, u32) -> bool| {
            let mut img = disc(640, 512, |_, _, _| [200, 110, 80, 255]);
            for y in 0..512 {
                for x in 0..640 {
                    if at(x, y) {
                        img.put_pixel(x, y, image::Rgba([255, 255, 255, 255]));
                    }
                }
            }
            stats(&img)
        };
        let grid =
            spots(&|x, y| (x % 40) < 3 && (y % 40) < 3 && x > 200 && x < 440 && y > 140 && y < 380);
        let groups = spots(&|x, y| {
            [(260, 200), (380, 300), (300, 330)]
                .iter()
                .any(|&(cx, cy): &(u32, u32)| {
                    let (dx, dy) = (x.abs_diff(cx), y.abs_diff(cy));
                    dx < 30 && dy < 30 && dx % 8 < 3 && dy % 8 < 3
                })
        });
        let few =
            spots(&|x, y| (x % 40) < 3 && (y % 40) < 3 && x > 300 && x < 340 && y > 240 && y < 300);
        let (g, c) = (grid.clustering.unwrap(), groups.clustering.unwrap());
        assert!(g > 1.05, "grid {g:.2}");
        assert!(c < 0.5, "groups {c:.2}");
        assert_eq!(few.clustering, None, "{few:?}");
    }

    #[test]
    fn single_white_pixels_are_specks_and_a_blob_is_not() {
        let specks = disc(512, 512, |x, y, _| {
            if x % 40 == 0 && y % 40 == 0 {
                [255, 255, 255, 255]
            } else {
                [180, 90, 70, 255]
            }
        });
        let s = stats(&specks);
        assert!(s.highlight_share > 0.0);
        assert_eq!(s.speck_fraction, 1.0, "{s:?}");
        let blob = disc(512, 512, |x, y, _| {
            if (x as i32 - 200).abs() < 6 && (y as i32 - 220).abs() < 3 {
                [255, 252, 250, 255]
            } else {
                [180, 90, 70, 255]
            }
        });
        let s = stats(&blob);
        assert_eq!(s.speck_fraction, 0.0, "{s:?}");
        // 11 × 5 pixels of the field
        assert!(
            (s.highlight_share * s.field_px as f64 - 55.0).abs() < 1.0,
            "{s:?}"
        );
    }

    #[test]
    fn a_dark_centre_gives_a_small_depth_ratio() {
        let img = disc(512, 512, |_, _, d| {
            let v = (40.0 + 180.0 * d.min(1.0)) as u8;
            [v, v / 2, v / 3, 255]
        });
        let s = stats(&img);
        assert!(s.depth_ratio < 0.45, "{s:?}");
        let flat = disc(512, 512, |_, _, _| [120, 60, 40, 255]);
        assert!((stats(&flat).depth_ratio - 1.0).abs() < 0.01);
    }

    #[test]
    fn clipped_white_and_percentiles() {
        let img = disc(512, 512, |x, _, _| {
            if x < 256 {
                [255, 255, 255, 255]
            } else {
                [150, 80, 60, 255]
            }
        });
        let s = stats(&img);
        assert!((s.clipped_share - 0.5).abs() < 0.05, "{s:?}");
        assert_eq!(percentiles(&[]), [0.0; 3]);
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(percentiles(&v), [5.0, 50.0, 95.0]);
    }

    #[test]
    fn a_flat_disc_saved_as_jpeg_has_no_grain() {
        // a JPEG rings against the black frame round the field: no grain of the tissue
        let img = disc(640, 512, |_, _, _| [200, 100, 80, 255]);
        let rgb = image::DynamicImage::ImageRgba8(img).to_rgb8();
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
            .encode_image(&rgb)
            .unwrap();
        let back = image::load_from_memory(&jpeg).unwrap().to_rgba8();
        let s = stats(&back);
        assert!(s.fine_contrast < 0.005, "{s:?}");
        assert!((s.r_over_g - 2.0).abs() < 0.03, "{s:?}");
    }

    #[test]
    fn scaling_keeps_the_statistics() {
        let small = disc(320, 256, |_, _, _| [200, 110, 80, 255]);
        let big = disc(1280, 1024, |_, _, _| [200, 110, 80, 255]);
        let (a, b) = (stats(&small), stats(&big));
        assert!((a.r_over_g - b.r_over_g).abs() < 0.01);
        assert!((a.field_px as f64 / b.field_px as f64 - 1.0).abs() < 0.03);
    }
}
