//! The CPU twin of the thesis's GPU collision test (§4.6) and its 2×2 read-back (§5.2): the
//! fragment shader writes black where a fragment lies nearer the camera than a threshold,
//! and the application reads back either the whole buffer or only the 2×2 pixels at its
//! centre. Here each pixel is a ray from the camera, and a pixel is "black" when its ray
//! meets the wall within the threshold: what the GPU sees, without a GPU. It exists to count
//! the contacts each read misses (beside and behind the camera, the 2×2 read sees nothing);
//! the renderer's timing of the real read-backs is the renderer issue's.

use super::Wall;
use glam::{DAffine3, DVec3};
use parry3d::query::{Ray, RayCast};

/// The camera of the test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwinCamera {
    /// Horizontal field of view (a gastroscope sees 140° diagonally; ~120° across).
    pub fov_x_deg: f64,
    pub width: u32,
    pub height: u32,
}

impl Default for TwinCamera {
    fn default() -> Self {
        Self {
            fov_x_deg: 120.0,
            width: 1280,
            height: 1024,
        }
    }
}

impl TwinCamera {
    /// The unit ray through the centre of pixel (i, j) (row j from the top) in the world: the
    /// tip frame's +X is the image's right, +Y its down, +Z the view.
    fn ray(&self, world_from_tip: &DAffine3, i: f64, j: f64) -> DVec3 {
        let tx = (self.fov_x_deg.to_radians() / 2.0).tan();
        let ty = tx * self.height as f64 / self.width as f64;
        let x = (2.0 * (i + 0.5) / self.width as f64 - 1.0) * tx;
        let y = (2.0 * (j + 0.5) / self.height as f64 - 1.0) * ty;
        (world_from_tip.matrix3 * DVec3::new(x, y, 1.0)).normalize()
    }
}

fn black(wall: &Wall, from: DVec3, dir: DVec3, threshold_mm: f64) -> bool {
    let ray = Ray::new((from - wall.origin()).as_vec3(), dir.as_vec3());
    wall.mesh()
        .cast_local_ray(&ray, threshold_mm as f32, false)
        .is_some()
}

/// §4.6: is any pixel black? The whole buffer is tested on a grid of `grid`×`grid`-pixel
/// cells (one ray per cell: a wall within the threshold covers many pixels).
pub fn whole_buffer_sees(
    wall: &Wall,
    cam: &TwinCamera,
    world_from_tip: &DAffine3,
    threshold_mm: f64,
    grid: u32,
) -> bool {
    let g = grid.max(1);
    let from = world_from_tip.translation;
    (0..cam.height.div_ceil(g)).any(|cj| {
        (0..cam.width.div_ceil(g)).any(|ci| {
            let (i, j) = ((ci * g + g / 2) as f64, (cj * g + g / 2) as f64);
            black(wall, from, cam.ray(world_from_tip, i, j), threshold_mm)
        })
    })
}

/// §5.2: only the 2×2 pixels at the centre.
pub fn centre_2x2_sees(
    wall: &Wall,
    cam: &TwinCamera,
    world_from_tip: &DAffine3,
    threshold_mm: f64,
) -> bool {
    let (cx, cy) = ((cam.width / 2) as f64, (cam.height / 2) as f64);
    let from = world_from_tip.translation;
    [
        (cx - 1.0, cy - 1.0),
        (cx, cy - 1.0),
        (cx - 1.0, cy),
        (cx, cy),
    ]
    .iter()
    .any(|&(i, j)| black(wall, from, cam.ray(world_from_tip, i, j), threshold_mm))
}
