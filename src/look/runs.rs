//! Straight runs of a picture's strong edges (issue 21 §8): where a coarse mesh's polygon
//! shows, as a silhouette drawn with a ruler or a texture seam along a patch border. Pure:
//! the picture in, the runs out.
//!
//! The edges are the luma's Sobel gradient of at least `min_step` levels a pixel, thinned to
//! one pixel (the gradient's maximum across the edge, its direction in four), traced into
//! chains of 8-connected pixels (from each chain's ends first, so a line is one chain), and
//! each chain cut by Douglas-Peucker at `TOLERANCE_PX`: a piece whose pixels all lie within
//! that of the line through its ends is straight; its length is the distance between them.
//! A smooth curve of radius R also gives pieces of about √(8·R·tolerance): at 0.75 px, 40 px
//! long where R is 270 px. So the runs of a picture are held against a smooth twin (the
//! same view of the mesh subdivided), not against zero.

use super::luma;
use image::RgbaImage;

/// How far from the straight line a run's pixels may lie, px.
pub const TOLERANCE_PX: f64 = 0.75;

/// The straight runs of a picture's strong edges.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Runs {
    /// Straight runs at least the asked length.
    pub count: usize,
    /// Their length together, px.
    pub total_px: f64,
    /// The longest straight run, px (of any length).
    pub longest_px: f64,
}

/// The edge pixels: gradient of `min_step` or more, and its maximum across the edge.
fn thin_edges(img: &RgbaImage, min_step: f64) -> Vec<bool> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let y: Vec<f64> = img.pixels().map(|p| luma(p.0)).collect();
    let mut g = vec![(0.0f64, 0.0f64); w * h];
    for yy in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let at = |dx: isize, dy: isize| {
                y[(yy as isize + dy) as usize * w + (x as isize + dx) as usize]
            };
            // Sobel over 8: levels per pixel
            let gx =
                (at(1, -1) + 2.0 * at(1, 0) + at(1, 1) - at(-1, -1) - 2.0 * at(-1, 0) - at(-1, 1))
                    / 8.0;
            let gy =
                (at(-1, 1) + 2.0 * at(0, 1) + at(1, 1) - at(-1, -1) - 2.0 * at(0, -1) - at(1, -1))
                    / 8.0;
            g[yy * w + x] = (gx, gy);
        }
    }
    let mag = |i: usize| g[i].0.hypot(g[i].1);
    let mut edge = vec![false; w * h];
    for yy in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let i = yy * w + x;
            let m = mag(i);
            if m < min_step {
                continue;
            }
            // the neighbours across the edge: the gradient's direction in four
            let a = g[i].1.atan2(g[i].0);
            let k = ((a / std::f64::consts::FRAC_PI_4).round() as i64).rem_euclid(4);
            let (dx, dy): (isize, isize) = [(1, 0), (1, 1), (0, 1), (-1, 1)][k as usize];
            let j =
                |s: isize| ((yy as isize + s * dy) as usize) * w + (x as isize + s * dx) as usize;
            edge[i] = m >= mag(j(1)) && m > mag(j(-1));
        }
    }
    edge
}

/// The edge pixels traced into chains, each in order along it.
fn chains(edge: &[bool], w: usize, h: usize) -> Vec<Vec<(f64, f64)>> {
    let around = |i: usize| {
        let (x, y) = ((i % w) as isize, (i / w) as isize);
        // the four sides before the corners: a chain steps to a side when it can
        [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (-1, 1),
            (1, -1),
            (-1, -1),
        ]
        .into_iter()
        .filter_map(move |(dx, dy)| {
            let (nx, ny) = (x + dx, y + dy);
            (nx >= 0 && ny >= 0 && nx < w as isize && ny < h as isize)
                .then(|| ny as usize * w + nx as usize)
        })
    };
    let mut used = vec![false; w * h];
    let mut out = Vec::new();
    // ends first (one neighbour), then what is left (closed loops)
    let ends: Vec<usize> = (0..w * h)
        .filter(|&i| edge[i] && around(i).filter(|&j| edge[j]).count() == 1)
        .collect();
    let rest = (0..w * h).filter(|&i| edge[i]);
    for start in ends.into_iter().chain(rest) {
        if used[start] {
            continue;
        }
        let mut chain = Vec::new();
        let mut at = Some(start);
        while let Some(i) = at {
            used[i] = true;
            chain.push(((i % w) as f64, (i / w) as f64));
            at = around(i).find(|&j| edge[j] && !used[j]);
        }
        out.push(chain);
    }
    out
}

/// Douglas-Peucker: the straight pieces' lengths of `pts[lo..=hi]`.
fn straight_pieces(pts: &[(f64, f64)], lo: usize, hi: usize, out: &mut Vec<f64>) {
    let (a, b) = (pts[lo], pts[hi]);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = dx.hypot(dy);
    let mut worst = (0.0, lo);
    for (k, p) in pts.iter().enumerate().take(hi).skip(lo + 1) {
        let d = if len > 0.0 {
            ((p.0 - a.0) * dy - (p.1 - a.1) * dx).abs() / len
        } else {
            (p.0 - a.0).hypot(p.1 - a.1)
        };
        if d > worst.0 {
            worst = (d, k);
        }
    }
    if worst.0 <= TOLERANCE_PX || hi - lo < 2 {
        out.push(len);
    } else {
        straight_pieces(pts, lo, worst.1, out);
        straight_pieces(pts, worst.1, hi, out);
    }
}

/// The straight runs of `img`'s edges of at least `min_step` luma levels a pixel, counted
/// from `min_len_px` long.
pub fn straight_runs(img: &RgbaImage, min_step: f64, min_len_px: f64) -> Runs {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let edge = thin_edges(img, min_step);
    let mut lengths = Vec::new();
    for c in chains(&edge, w, h) {
        if c.len() >= 2 {
            straight_pieces(&c, 0, c.len() - 1, &mut lengths);
        }
    }
    let long: Vec<f64> = lengths
        .iter()
        .copied()
        .filter(|&l| l >= min_len_px)
        .collect();
    Runs {
        count: long.len(),
        total_px: long.iter().sum(),
        longest_px: lengths.iter().copied().fold(0.0, f64::max),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright disc or polygon (`sides`; 0 for the disc) of radius `r` on black.
    fn shape(sides: usize, r: f64) -> RgbaImage {
        let n = 400u32;
        let c = n as f64 / 2.0;
        RgbaImage::from_fn(n, n, |x, y| {
            let (dx, dy) = (x as f64 + 0.5 - c, y as f64 + 0.5 - c);
            let inside = if sides == 0 {
                dx.hypot(dy) <= r
            } else {
                // inside every side's half-plane
                (0..sides).all(|k| {
                    let a = std::f64::consts::TAU * (k as f64 + 0.5) / sides as f64;
                    dx * a.cos() + dy * a.sin() <= r * (std::f64::consts::PI / sides as f64).cos()
                })
            };
            let v = if inside { 200 } else { 30 };
            image::Rgba([v, v, v, 255])
        })
    }

    #[test]
    fn a_polygon_has_straight_runs_and_a_circle_has_none() {
        // an octagon of radius 150 px: sides 115 px long, each one run or two (where the
        // thinning's four directions cut a side at 22.5° into steps)
        let oct = straight_runs(&shape(8, 150.0), 20.0, 40.0);
        assert!((6..=16).contains(&oct.count), "{oct:?}");
        assert!(oct.longest_px > 90.0, "{oct:?}");
        // a circle of radius 60 px: pieces of about √(8·60·0.75) = 19 px
        let disc = straight_runs(&shape(0, 60.0), 20.0, 40.0);
        assert_eq!(disc.count, 0, "{disc:?}");
        assert!(disc.longest_px < 30.0, "{disc:?}");
        // a weak step is no edge
        assert_eq!(
            straight_runs(&shape(8, 150.0), 200.0, 40.0),
            Runs::default()
        );
    }

    #[test]
    fn empty_and_tiny_pictures_have_no_runs() {
        assert_eq!(
            straight_runs(&RgbaImage::new(0, 0), 10.0, 40.0),
            Runs::default()
        );
        assert_eq!(
            straight_runs(&RgbaImage::new(2, 1), 10.0, 40.0),
            Runs::default()
        );
    }
}
