//! Procedural, seeded textures (thesis §4.3-4.5): the Perlin normal map, two gloss maps, the
//! two tissues either side of the Z-line and the mucous. All tile seamlessly (the noise lattice
//! is periodic), because lapped-texture UVs run past [0, 1] and the sampler repeats.
//!
//! The normal map follows §4.3.1 literally: a Perlin heightfield on a grid the size of the
//! image, triangulated as terrain (two triangles per cell), a normal per triangle, the normal
//! at each grid point the normalised sum of its six triangles' (equal-area) normals, and the
//! RGB encoding of §4.3.2: `R = (x + 1) / 2` and so on. Tangent space: x along u (image
//! columns), y along v (image rows), z out of the surface.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// An RGBA8 image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Texture {
    pub name: String,
    pub width: u32,
    pub height: u32,
    #[serde(skip)]
    pub rgba: Vec<u8>,
}

impl Texture {
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = ((y * self.width + x) * 4) as usize;
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }

    pub fn save_png(&self, path: &std::path::Path) -> image::ImageResult<()> {
        image::save_buffer(
            path,
            &self.rgba,
            self.width,
            self.height,
            image::ColorType::Rgba8,
        )
    }
}

/// Texture names, as the scene file and the renderer know them.
pub const OESOPHAGUS: &str = "tissue_oesophagus";
pub const STOMACH: &str = "tissue_stomach";
pub const MUCOUS: &str = "mucous";
pub const NORMAL_MAP: &str = "normal_map";
pub const GLOSS_1: &str = "gloss_1";
pub const GLOSS_2: &str = "gloss_2";

/// Knobs of the procedural textures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TextureParams {
    /// Width and height of every generated texture, in texels.
    pub size: u32,
    /// Height of the normal map's heightfield, in texels: more is bumpier.
    pub bump_texels: f64,
    /// Fraction of the first gloss map covered by white spots (before their clusters'
    /// overlaps, which cover some of it twice).
    pub gloss_coverage: f64,
    /// User images that replace a generated texture, by name (paths relative to the scene).
    pub tissue_oesophagus: Option<String>,
    pub tissue_stomach: Option<String>,
    pub mucous: Option<String>,
    pub normal_map: Option<String>,
    pub gloss_1: Option<String>,
    pub gloss_2: Option<String>,
}

impl Default for TextureParams {
    fn default() -> Self {
        Self {
            size: 512,
            bump_texels: 5.0,
            gloss_coverage: 0.045,
            tissue_oesophagus: None,
            tissue_stomach: None,
            mucous: None,
            normal_map: None,
            gloss_1: None,
            gloss_2: None,
        }
    }
}

/// Periodic improved Perlin noise (Perlin 2002: quintic fade, gradient hashing through a
/// permutation table), written here because the `noise` crate has no tileable variant and
/// sampling its 4-D noise on a torus costs about five times as much. The lattice wraps every
/// `period` cells, so a tile of `period` cells repeats without a seam.
struct Periodic {
    perm: [u8; 512],
    /// Lattice periods across and down the tile (equal but for a stretched tile).
    period: (i64, i64),
}

impl Periodic {
    fn new(seed: u32, period: (u32, u32)) -> Self {
        use rand::SeedableRng;
        use rand::seq::SliceRandom;
        let mut p: Vec<u8> = (0..=255).collect();
        p.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(
            seed as u64 ^ 0x7065_726c_696e,
        ));
        let mut perm = [0u8; 512];
        for i in 0..512 {
            perm[i] = p[i & 255];
        }
        Self {
            perm,
            period: (period.0.max(1) as i64, period.1.max(1) as i64),
        }
    }

    /// Gradient at lattice point (ix, iy), both already in 0..period.
    #[inline]
    fn grad(&self, ix: usize, iy: usize, dx: f64, dy: f64) -> f64 {
        // eight unit gradient directions
        const R: f64 = std::f64::consts::FRAC_1_SQRT_2;
        const G: [(f64, f64); 8] = [
            (R, R),
            (R, -R),
            (-R, R),
            (-R, -R),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 1.0),
            (0.0, -1.0),
        ];
        let (gx, gy) = G[(self.perm[self.perm[ix & 255] as usize + (iy & 255)] & 7) as usize];
        gx * dx + gy * dy
    }

    /// Noise at lattice coordinates (x, y), about [-1, 1].
    #[inline]
    fn at(&self, x: f64, y: f64) -> f64 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (px, py) = self.period;
        let ix = (x0 as i64).rem_euclid(px) as usize;
        let iy = (y0 as i64).rem_euclid(py) as usize;
        let jx = if ix + 1 == px as usize { 0 } else { ix + 1 };
        let jy = if iy + 1 == py as usize { 0 } else { iy + 1 };
        let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
        let (u, v) = (fade(fx), fade(fy));
        let n00 = self.grad(ix, iy, fx, fy);
        let n10 = self.grad(jx, iy, fx - 1.0, fy);
        let n01 = self.grad(ix, jy, fx, fy - 1.0);
        let n11 = self.grad(jx, jy, fx - 1.0, fy - 1.0);
        let a = n00 + u * (n10 - n00);
        let b = n01 + u * (n11 - n01);
        a + v * (b - a)
    }
}

/// Tileable fractal noise (fBm of [`Periodic`] octaves), about [-1, 1]: `features` lattice
/// periods across the tile at the first octave, doubling per octave.
struct Tile {
    octaves: Vec<Periodic>,
    /// Lattice periods across and down the tile at the first octave.
    features: (f64, f64),
}

impl Tile {
    fn new(seed: u32, features: f64, octaves: usize) -> Self {
        Self::stretched(seed, (features, features), octaves)
    }
    /// A tile whose features are longer down it (`features.1` < `features.0`): lines that
    /// run along the texture's v axis, which the bake lays along the centre line.
    fn stretched(seed: u32, features: (f64, f64), octaves: usize) -> Self {
        let base = |f: f64| f.round().max(1.0) as u32;
        let (bx, by) = (base(features.0), base(features.1));
        Self {
            octaves: (0..octaves as u32)
                .map(|o| Periodic::new(seed.wrapping_add(o * 7919), (bx << o, by << o)))
                .collect(),
            features: (bx as f64, by as f64),
        }
    }
    fn at(&self, u: f64, v: f64) -> f64 {
        let (mut sum, mut amp, mut norm, (mut fx, mut fy)) = (0.0, 1.0, 0.0, self.features);
        for o in &self.octaves {
            sum += amp * o.at(u * fx, v * fy);
            norm += amp;
            amp *= 0.5;
            fx *= 2.0;
            fy *= 2.0;
        }
        sum / norm.max(1e-12)
    }
}

fn field(size: u32, f: impl Fn(f64, f64) -> f64 + Sync) -> Vec<f64> {
    let n = size as usize;
    let mut out = vec![0.0; n * n];
    out.par_chunks_mut(n).enumerate().for_each(|(y, row)| {
        for (x, v) in row.iter_mut().enumerate() {
            *v = f(x as f64 / n as f64, y as f64 / n as f64);
        }
    });
    out
}

fn image(name: &str, size: u32, px: impl Fn(usize, usize) -> [u8; 4] + Sync) -> Texture {
    let n = size as usize;
    let mut rgba = vec![0u8; n * n * 4];
    rgba.par_chunks_mut(n * 4).enumerate().for_each(|(y, row)| {
        for x in 0..n {
            row[x * 4..x * 4 + 4].copy_from_slice(&px(x, y));
        }
    });
    Texture {
        name: name.to_string(),
        width: size,
        height: size,
        rgba,
    }
}

fn to_u8(v: f64) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t)
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// §4.3.1-4.3.2: the normal map of a tileable Perlin heightfield.
pub fn normal_map(size: u32, bump_texels: f64, seed: u32) -> Texture {
    // issue 21: the relief of the areae gastricae (shallow grooves round rounded cells, the
    // stomach colour's own mosaic: `seed` is the tissue's) over a fainter fine relief; the
    // fine fBm alone, at full height, read as a pattern of worms at close range
    let tile = Tile::new(seed.wrapping_add(30), 24.0, 5);
    let areae = Areae::new(seed);
    let h = field(size, |u, v| {
        // the relief's valleys wider and softer than the colour's grooves: rounded domes
        let (_, _, _, gap) = areae.cell(u, v);
        // (issue 21: at 0.35 the cells stood out as a regular crinkled net; real mucosa is
        // smooth with a fine grain and only a faint mosaic)
        bump_texels * (0.2 * tile.at(u, v) + 0.1 * smoothstep(0.0, 0.6, gap))
    });
    let n = size as usize;
    let at = |x: isize, y: isize| {
        h[(y.rem_euclid(n as isize) as usize) * n + x.rem_euclid(n as isize) as usize]
    };
    image(NORMAL_MAP, size, |x, y| {
        let (x, y) = (x as isize, y as isize);
        // the six triangles around (x, y) of the terrain whose cells are split along the
        // (x+1, y)-(x, y+1) diagonal; each normal is (-dh/dx, -dh/dy, 1)
        let tri1 = |i: isize, j: isize| (at(i + 1, j) - at(i, j), at(i, j + 1) - at(i, j));
        let tri2 = |i: isize, j: isize| {
            (
                at(i + 1, j + 1) - at(i, j + 1),
                at(i + 1, j + 1) - at(i + 1, j),
            )
        };
        let grads = [
            tri1(x, y),
            tri1(x - 1, y),
            tri2(x - 1, y),
            tri1(x, y - 1),
            tri2(x, y - 1),
            tri2(x - 1, y - 1),
        ];
        let mut s = [0.0f64; 3];
        for (gx, gy) in grads {
            s[0] -= gx;
            s[1] -= gy;
            s[2] += 1.0;
        }
        let len = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        let e = |c: f64| to_u8((c / len + 1.0) / 2.0);
        [e(s[0]), e(s[1]), e(s[2]), 255]
    })
}

/// Decode a normal-map texel (§4.3.3): `x = 2R - 1`, …
pub fn decode_normal(px: [u8; 4]) -> [f64; 3] {
    std::array::from_fn(|k| px[k] as f64 / 255.0 * 2.0 - 1.0)
}

/// §4.4, first map: round white spots on black, where the wet film stands in droplets (1.5 to
/// 5 texels in radius, most of them small: a highlight is a spot, not a texel). The droplets
/// lie in clusters (issue 21: real frames glint in groups and trails where mucus lies, with
/// bare mucosa between; drops strewn evenly read as snow): cluster centres at random over the
/// tile, each with 3 to 19 drops scattered round it (a Gaussian of 4 to 12 texels).
pub fn gloss_spots(size: u32, coverage: f64, seed: u64) -> Texture {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x676c_6f73_7331);
    let n = size as usize;
    let mut v = vec![0f64; n * n];
    // the radius 1.5 + 3.5 u² (u uniform): E[r²] = 2.25 + 3.5 + 2.45
    let mean_area = std::f64::consts::PI * (2.25 + 3.5 + 2.45);
    let mut spots = ((coverage.clamp(0.0, 1.0) * (n * n) as f64) / mean_area).round() as usize;
    while spots > 0 {
        let (ox, oy) = (
            rng.random::<f64>() * n as f64,
            rng.random::<f64>() * n as f64,
        );
        let spread = 4.0 + 8.0 * rng.random::<f64>();
        let members = (3 + (rng.random::<f64>() * 17.0) as usize).min(spots);
        spots -= members;
        for _ in 0..members {
            // Box-Muller: a drop's offset from its cluster's centre
            let (a, b) = (rng.random::<f64>().max(1e-12), rng.random::<f64>());
            let rho = spread * (-2.0 * a.ln()).sqrt();
            let theta = std::f64::consts::TAU * b;
            let (cx, cy) = (ox + rho * theta.cos(), oy + rho * theta.sin());
            let u = rng.random::<f64>();
            let r = 1.5 + 3.5 * u * u;
            let reach = (r + 1.0).ceil() as isize;
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let px = (cx.floor() as isize + dx).rem_euclid(n as isize) as usize;
                    let py = (cy.floor() as isize + dy).rem_euclid(n as isize) as usize;
                    let d = ((cx.floor() + dx as f64 + 0.5 - cx).powi(2)
                        + (cy.floor() + dy as f64 + 0.5 - cy).powi(2))
                    .sqrt();
                    let w = 1.0 - smoothstep(r - 0.5, r + 0.5, d);
                    let slot = &mut v[py * n + px];
                    *slot = slot.max(w);
                }
            }
        }
    }
    image(GLOSS_1, size, |x, y| {
        let g = to_u8(v[y * n + x]);
        [g, g, g, 255]
    })
}

/// §4.4, second map: larger irregular wet sheens (thresholded noise).
pub fn gloss_sheens(size: u32, seed: u32) -> Texture {
    let tile = Tile::new(seed, 10.0, 4);
    image(GLOSS_2, size, |x, y| {
        let n = size as f64;
        let h = tile.at(x as f64 / n, y as f64 / n);
        let g = to_u8(smoothstep(0.20, 0.27, h));
        [g, g, g, 255]
    })
}

/// Tileable cellular noise (Worley): jittered points, one per cell of a `cells`² grid that
/// wraps, and for a texel the distances to the nearest and second-nearest point, in cell
/// widths. The areae gastricae are its cells; their grooves are where the two distances meet.
struct Cells {
    cells: usize,
    points: Vec<(f64, f64)>,
}

impl Cells {
    fn new(seed: u32, cells: usize) -> Self {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed as u64 ^ 0x6365_6c6c_73);
        let cells = cells.max(1);
        let points = (0..cells * cells)
            .map(|_| {
                (
                    0.15 + 0.7 * rng.random::<f64>(),
                    0.15 + 0.7 * rng.random::<f64>(),
                )
            })
            .collect();
        Self { cells, points }
    }

    /// (F1, F2, the nearest cell's index) at tile coordinates (u, v).
    fn at(&self, u: f64, v: f64) -> (f64, f64, usize) {
        let n = self.cells as i64;
        let (x, y) = (u * n as f64, v * n as f64);
        let (cx, cy) = (x.floor() as i64, y.floor() as i64);
        let (mut f1, mut f2, mut id) = (f64::MAX, f64::MAX, 0);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (gx, gy) = (cx + dx, cy + dy);
                let k = (gy.rem_euclid(n) * n + gx.rem_euclid(n)) as usize;
                let (px, py) = self.points[k];
                let d = ((gx as f64 + px - x).powi(2) + (gy as f64 + py - y).powi(2)).sqrt();
                if d < f1 {
                    (f2, f1, id) = (f1, d, k);
                } else if d < f2 {
                    f2 = d;
                }
            }
        }
        (f1, f2, id)
    }
}

/// A small deterministic value in [0, 1) for an index (a cell's own tone).
fn hash01(i: usize, seed: u32) -> f64 {
    let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (seed as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Oesophagus (issue 21, against real photographs): pale greyish-pink squamous lining, not
/// white, with the fine red palisade vessels showing through it, long and running down the
/// tube (the texture's v axis, which the bake lays along the centre line), joined by short
/// branching twigs, and a faint grain.
pub fn tissue_oesophagus(size: u32, seed: u32) -> Texture {
    let tone = Tile::new(seed, 4.0, 3);
    let vessels = Tile::stretched(seed.wrapping_add(1), (10.0, 2.0), 4);
    let twigs = Tile::new(seed.wrapping_add(5), 16.0, 2);
    let grain = Tile::new(seed.wrapping_add(6), 96.0, 1);
    let n = size as f64;
    image(OESOPHAGUS, size, |x, y| {
        let (u, v) = (x as f64 / n, y as f64 / n);
        let base = [0.80, 0.52, 0.47];
        let shade = 1.0 + 0.06 * tone.at(u, v) + 0.025 * grain.at(u, v);
        // thin ridges of two scales of noise: branching lines, a few texels wide, red
        let main = (1.0 - vessels.at(u, v).abs() * 12.0).max(0.0).powi(2) * 0.8;
        let twig = (1.0 - twigs.at(u, v).abs() * 18.0).max(0.0).powi(2) * 0.35;
        let vessel = main.max(twig);
        let c = mix(base, [0.72, 0.26, 0.30], 0.55 * vessel);
        [
            to_u8(c[0] * shade),
            to_u8(c[1] * shade),
            to_u8(c[2] * shade),
            255,
        ]
    })
}

/// Stomach (issue 21, against real photographs): smooth orange-red to salmon glandular
/// mucosa, no vessels (they show only through atrophic mucosa), the faint mosaic of the
/// areae gastricae (cells a few millimetres across, a little darker in their grooves, each
/// of its own tone) and the fine grain of the gastric pits.
pub fn tissue_stomach(size: u32, seed: u32) -> Texture {
    let tone = Tile::new(seed, 5.0, 3);
    let blotch = Tile::new(seed.wrapping_add(12), 3.0, 3);
    let areae = Areae::new(seed);
    let grain = Tile::new(seed.wrapping_add(4), 128.0, 1);
    let n = size as f64;
    image(STOMACH, size, |x, y| {
        let (u, v) = (x as f64 / n, y as f64 / n);
        let base = [0.88, 0.46, 0.31];
        let (f1, groove, id) = areae.at(u, v);
        let own = 0.04 * (hash01(id, seed) - 0.5);
        // each area a shallow dome: a touch brighter at its middle
        let dome = -0.04 * f1;
        let shade = 1.0 + 0.07 * tone.at(u, v) + own + dome + 0.12 * grain.at(u, v);
        // the mucosa mottled (issue 21: real frames are patchy, salmon beside deeper red):
        // soft blotches a third of the tile across, redder and darker; the areae's grooves
        // only a shade darker (a net drawn in them read as crocodile skin)
        let red = 0.4 * smoothstep(-0.05, 0.3, blotch.at(u, v));
        let c = mix(
            mix(base, [0.80, 0.30, 0.21], red),
            [0.74, 0.31, 0.22],
            0.12 * groove,
        );
        [
            to_u8(c[0] * shade),
            to_u8(c[1] * shade),
            to_u8(c[2] * shade),
            255,
        ]
    })
}

/// The mosaic of the areae gastricae: cells a few millimetres across (18 to the tile)
/// whose outlines wander (a warp of the lookup: rounded, not polygons). The stomach's colour
/// and the normal map's relief draw the same cells from the same seed, so a groove that is
/// darker is also a groove that shades.
struct Areae {
    cells: Cells,
    warp: (Tile, Tile),
}

impl Areae {
    fn new(seed: u32) -> Self {
        Self {
            cells: Cells::new(seed.wrapping_add(2), 18),
            warp: (
                Tile::new(seed.wrapping_add(8), 12.0, 2),
                Tile::new(seed.wrapping_add(9), 12.0, 2),
            ),
        }
    }
    /// At (u, v): the distance to the cell's middle (in cells), how deep in a groove between
    /// cells (0 to 1), and the cell's id.
    fn at(&self, u: f64, v: f64) -> (f64, f64, usize) {
        let (f1, _, id, gap) = self.cell(u, v);
        (f1, 1.0 - smoothstep(0.0, 0.22, gap), id)
    }
    /// The two nearest cells' distances, the nearest's id, and the gap between them (0 on
    /// the border between two cells).
    fn cell(&self, u: f64, v: f64) -> (f64, f64, usize, f64) {
        let (wu, wv) = (
            u + 0.012 * self.warp.0.at(u, v),
            v + 0.012 * self.warp.1.at(u, v),
        );
        let (f1, f2, id) = self.cells.at(wu.rem_euclid(1.0), wv.rem_euclid(1.0));
        (f1, f2, id, f2 - f1)
    }
}

/// Mucous (§4.5, issue 21): a white translucent film in sheets and strands, with foam: small
/// bubbles, each a bright rim round a clearer middle; alpha is its thickness (the bubbles
/// thicken it, so foam shows even where the film is thin).
pub fn mucous(size: u32, seed: u32) -> Texture {
    let body = Tile::new(seed, 6.0, 4);
    let foam = Tile::new(seed.wrapping_add(7), 5.0, 2);
    // bubbles a millimetre or two across at the bake's 8 texels/mm (issue 21: real foam's
    // bubbles are seen one by one; 28 to the tile averaged into a grey haze)
    let bubbles = Cells::new(seed.wrapping_add(3), 16);
    // strands: thin ropes of thicker mucus, drawn out along the tube (the texture's v axis)
    let ropes = Tile::stretched(seed.wrapping_add(11), (6.0, 1.0), 3);
    let n = size as f64;
    image(MUCOUS, size, |x, y| {
        let (u, v) = (x as f64 / n, y as f64 / n);
        let strand = (1.0 - ropes.at(u, v).abs() * 16.0).max(0.0);
        let t = (0.5 + body.at(u, v)).clamp(0.0, 1.0).max(0.9 * strand);
        // foam where its own noise says, bubbles of a size each (a third to half a cell)
        let froth = smoothstep(-0.1, 0.15, foam.at(u, v));
        let (f1, _, id) = bubbles.at(u, v);
        let r = 0.18 + 0.22 * hash01(id, seed);
        let rim = (1.0 - ((f1 - r) / 0.06).abs()).max(0.0) * froth * (f1 < r + 0.06) as u8 as f64;
        let inside = (f1 < r) as u8 as f64 * froth;
        // the film cream, the foam's mass of bubbles white (its walls scatter the light)
        let film = mix([0.95, 0.91, 0.80], [0.97, 0.96, 0.94], froth);
        let c = mix(
            mix(film, [0.84, 0.82, 0.77], 0.5 * inside),
            [1.0, 1.0, 0.98],
            rim.max(0.7 * strand),
        );
        [
            to_u8(c[0]),
            to_u8(c[1]),
            to_u8(c[2]),
            // alpha: the film's thickness, which the shader thresholds for a soft, irregular edge
            to_u8(t.max(0.8 * (rim + inside).min(1.0))),
        ]
    })
}

/// Load a user PNG as RGBA8 under the given name.
pub fn load_png(name: &str, path: &std::path::Path) -> Result<Texture, String> {
    let img = image::open(path)
        .map_err(|e| format!("{}: cannot load texture `{name}`: {e}", path.display()))?
        .to_rgba8();
    Ok(Texture {
        name: name.to_string(),
        width: img.width(),
        height: img.height(),
        rgba: img.into_raw(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_map_texels_decode_to_unit_upward_normals() {
        let t = normal_map(64, 3.0, 1);
        let mut tilted = 0;
        for y in 0..64 {
            for x in 0..64 {
                let n = decode_normal(t.pixel(x, y));
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                assert!((len - 1.0).abs() < 0.02, "{len}");
                assert!(n[2] > 0.0);
                tilted += (n[2] < 0.99) as usize;
            }
        }
        // (issue 21: the relief is faint, a fine grain over a shallow mosaic; a flat map has
        // no texel tilted at all)
        assert!(
            tilted > 64 * 64 / 8,
            "the map is nearly flat: {tilted} of {}",
            64 * 64
        );
    }

    #[test]
    fn flat_heightfield_gives_the_flat_normal() {
        let t = normal_map(16, 0.0, 1);
        assert!(t.rgba.chunks(4).all(|p| p == [128, 128, 255, 255]));
    }

    #[test]
    fn tiles_wrap_seamlessly() {
        // the jump across the tile edge is no larger than between neighbours inside
        let t = tissue_stomach(128, 5);
        let d = |a: [u8; 4], b: [u8; 4]| {
            (0..3)
                .map(|k| (a[k] as i32 - b[k] as i32).abs())
                .max()
                .unwrap()
        };
        let mut edge = 0;
        let mut inner = 0;
        for y in 0..128 {
            edge = edge.max(d(t.pixel(127, y), t.pixel(0, y)));
            inner = inner.max(d(t.pixel(63, y), t.pixel(64, y)));
        }
        assert!(edge <= inner.max(8) * 2, "edge {edge} inner {inner}");
    }

    fn luma(p: [u8; 4]) -> f64 {
        0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
    }

    #[test]
    fn the_stomach_has_a_faint_mosaic_and_no_vein_net() {
        // issue 21: no network of dark vessels (the old texture's grooves darkened a fifth of
        // the tile to under 0.8 of its mean); a mosaic, faint but there
        let t = tissue_stomach(256, 2015);
        let l: Vec<f64> = t
            .rgba
            .chunks(4)
            .map(|p| luma([p[0], p[1], p[2], p[3]]))
            .collect();
        let mean = l.iter().sum::<f64>() / l.len() as f64;
        let dark = l.iter().filter(|&&v| v < 0.8 * mean).count() as f64 / l.len() as f64;
        assert!(dark < 0.01, "{:.1} % dark veins", 100.0 * dark);
        let sd = (l.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / l.len() as f64).sqrt();
        assert!(
            sd / mean > 0.02 && sd / mean < 0.12,
            "mosaic contrast {:.3}",
            sd / mean
        );
        // orange-red to salmon: red well over green, little blue
        let m = |k: usize| t.rgba.chunks(4).map(|p| p[k] as f64).sum::<f64>();
        assert!((1.8..2.6).contains(&(m(0) / m(1))), "R/G {}", m(0) / m(1));
        assert!(m(2) / m(0) < 0.4, "B/R {}", m(2) / m(0));
    }

    #[test]
    fn the_oesophagus_is_pale_pink_with_red_palisade_vessels() {
        let t = tissue_oesophagus(256, 2025);
        let px: Vec<[f64; 3]> = t
            .rgba
            .chunks(4)
            .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
            .collect();
        // the lining: pink, not white (no channel near 255 on average)
        let mean = |k: usize| px.iter().map(|p| p[k]).sum::<f64>() / px.len() as f64;
        assert!(
            mean(0) < 225.0 && mean(0) / mean(1) > 1.3,
            "{} {}",
            mean(0),
            mean(1)
        );
        // the vessels: thin and red, a few percent of the tile
        let base = mean(0) / mean(1);
        let red = px
            .iter()
            .filter(|p| p[0] / p[1].max(1.0) > 1.1 * base)
            .count() as f64
            / px.len() as f64;
        assert!(
            red > 0.01 && red < 0.2,
            "{:.1} % vessel texels (the tile's R/G {base:.2}, its reddest {:.2})",
            100.0 * red,
            px.iter().map(|p| p[0] / p[1].max(1.0)).fold(0.0, f64::max)
        );
        // palisade: the vessels run down the tile (its v axis, laid along the centre line),
        // so a vessel texel's neighbour 6 texels along v is a vessel far more often than
        // its neighbour 6 texels across
        let n = 256usize;
        let vessel: Vec<bool> = px
            .iter()
            .map(|p| p[0] / p[1].max(1.0) > 1.1 * base)
            .collect();
        let along = along_and_across(&vessel, n, 6);
        assert!(
            along.0 > 2.0 * along.1,
            "vessels along {:.2}, across {:.2}",
            along.0,
            along.1
        );
    }

    /// Of a mask's texels, the share whose neighbour `d` texels down (v) is in the mask, and
    /// the share whose neighbour `d` across (u) is.
    fn along_and_across(mask: &[bool], n: usize, d: usize) -> (f64, f64) {
        let (mut all, mut down, mut across) = (0usize, 0usize, 0usize);
        for y in 0..n {
            for x in 0..n {
                if mask[y * n + x] {
                    all += 1;
                    down += mask[((y + d) % n) * n + x] as usize;
                    across += mask[y * n + (x + d) % n] as usize;
                }
            }
        }
        (
            down as f64 / all.max(1) as f64,
            across as f64 / all.max(1) as f64,
        )
    }

    #[test]
    fn mucus_has_strands_down_the_tube_and_foam() {
        // issue 21 §3: thin ropes of thicker film drawn out along v, beside the bubbles
        let n = 256usize;
        let t = mucous(n as u32, 7);
        let thick: Vec<bool> = t.rgba.chunks(4).map(|p| p[3] >= 215).collect();
        let share = thick.iter().filter(|&&b| b).count() as f64 / thick.len() as f64;
        assert!((0.02..0.6).contains(&share), "{:.1} % thick", 100.0 * share);
        let (down, across) = along_and_across(&thick, n, 8);
        assert!(
            down > 1.3 * across,
            "thick film along {down:.2}, across {across:.2}"
        );
    }

    #[test]
    fn gloss_droplets_lie_in_clusters() {
        // issue 21: the drops' middles (local peaks of the map, on the tile's torus) are
        // clustered: Clark and Evans's index (mean distance to the nearest other drop over
        // what drops at random at that density give) well under 1, where drops strewn at
        // random give about 1 (1.1 for the drops strewn evenly before, their merged ones
        // counted once as here; 0.59 now)
        let n = 512usize;
        let g = gloss_spots(n as u32, 0.04, 2015);
        let at = |x: isize, y: isize| {
            g.rgba
                [((y.rem_euclid(n as isize) as usize) * n + x.rem_euclid(n as isize) as usize) * 4]
        };
        // the drops' whole middles (value 255, 4-connected), each one's mean position
        let mut seen = vec![false; n * n];
        let mut peaks = Vec::new();
        for start in 0..n * n {
            if seen[start] || g.rgba[start * 4] < 255 {
                continue;
            }
            seen[start] = true;
            let (mut stack, mut sum, mut count) = (vec![start], (0.0, 0.0), 0.0);
            let first = ((start % n) as f64, (start / n) as f64);
            while let Some(i) = stack.pop() {
                let (x, y) = ((i % n) as isize, (i / n) as isize);
                // unwrapped about the first pixel (a drop may cross the tile's edge)
                let wrap = |v: f64, o: f64| v - n as f64 * ((v - o) / n as f64).round();
                sum.0 += wrap(x as f64, first.0);
                sum.1 += wrap(y as f64, first.1);
                count += 1.0;
                for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                    let (u, v) = (
                        (x + dx).rem_euclid(n as isize) as usize,
                        (y + dy).rem_euclid(n as isize) as usize,
                    );
                    let j = v * n + u;
                    if !seen[j] && at(u as isize, v as isize) == 255 {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            peaks.push((sum.0 / count, sum.1 / count));
        }
        assert!(peaks.len() > 200, "{} drops", peaks.len());
        let torus = |a: f64, b: f64| {
            let d = (a - b).abs();
            d.min(n as f64 - d)
        };
        let mean_nn = peaks
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| {
                peaks
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, &(u, v))| torus(x, u).hypot(torus(y, v)))
                    .fold(f64::INFINITY, f64::min)
            })
            .sum::<f64>()
            / peaks.len() as f64;
        let index = mean_nn / (0.5 / (peaks.len() as f64 / (n * n) as f64).sqrt());
        eprintln!("{} drops, clustering index {index:.2}", peaks.len());
        assert!(index < 0.75, "drops strewn evenly: index {index:.2}");
    }

    #[test]
    fn seeded_and_deterministic() {
        assert_eq!(mucous(32, 9), mucous(32, 9));
        assert_ne!(mucous(32, 9).rgba, mucous(32, 10).rgba);
        let g = gloss_spots(128, 0.02, 3);
        let white = g.rgba.chunks(4).filter(|p| p[0] > 127).count() as f64 / (128.0 * 128.0);
        assert!(white > 0.005 && white < 0.06, "{white}");
        // §4.4: mostly black with white spots, for the second map too
        let g2 = gloss_sheens(256, 3);
        let white = g2.rgba.chunks(4).filter(|p| p[0] > 127).count() as f64 / (256.0 * 256.0);
        assert!(white > 0.02 && white < 0.25, "{white}");
    }
}
