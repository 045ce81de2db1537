//! Red-out (§4.6, §5.2): the collision target's region copied and read back, and the
//! verdict.

use super::*;

impl Renderer {
    /// §4.6 whole buffer, or §5.2's 2×2 centre: the collision target's region read back (x, y,
    /// width, height), or None when red-out is off or comes from the CPU.
    pub(super) fn collision_region(&self) -> Option<(u32, u32, u32, u32)> {
        let o = &self.options;
        // the part the tissue pass drew (all of it unless dynamic resolution scaled it)
        let (w, h) = self.internal_size();
        (self.redout_enabled && o.redout != RedoutSource::Cpu).then(|| match o.redout {
            RedoutSource::Centre2x2 => {
                let (cw, ch) = (w.min(2), h.min(2));
                ((w - cw) / 2, (h - ch) / 2, cw, ch)
            }
            _ => (0, 0, w, h),
        })
    }

    pub(super) fn copy_collision(&self, enc: &mut wgpu::CommandEncoder) {
        if let (Some((cx, cy, cw, ch)), Some(t), Some(b)) = (
            self.collision_region(),
            &self.targets.collision,
            &self.targets.collision_readback,
        ) {
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: t,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: cx, y: cy, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: b,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded_row(cw, 1)),
                        rows_per_image: Some(ch),
                    },
                },
                wgpu::Extent3d {
                    width: cw,
                    height: ch,
                    depth_or_array_layers: 1,
                },
            );
        }
    }

    /// After the submit: the collision pixels read back (None: not read back), and whether
    /// the view goes red. A pixel is a collision where the wall is nearer than the threshold
    /// (black in the target), or, when most of the region shows the wall's outer side (grey:
    /// the lens has gone through the wall), every such pixel too; and the view goes red as
    /// well when the lens is outside the lumen though it sees no wall ([`Self::lens_is_outside`]).
    pub(super) fn read_collision(
        &self,
        world_from_tip: &DAffine3,
        cpu_contact: bool,
    ) -> Result<(Option<u64>, bool, f64), RenderError> {
        // (how long the read-back waited for the GPU, µs: not the CPU's work)
        let mut waited = 0.0;
        let pixels = match (self.collision_region(), &self.targets.collision_readback) {
            (Some((_, _, cw, ch)), Some(b)) => {
                let prow = padded_row(cw, 1) as usize;
                // counted in the mapped range itself
                let ((near, outside), w) = read_back_with(&self.device, b, |data| {
                    let (mut near, mut outside) = (0u64, 0u64);
                    for y in 0..ch as usize {
                        for v in &data[y * prow..y * prow + cw as usize] {
                            near += (*v < 64) as u64;
                            outside += (64..192).contains(v) as u64;
                        }
                    }
                    (near, outside)
                })?;
                waited = w;
                Some(
                    near + if lens_through_wall(outside, cw, ch) {
                        outside
                    } else {
                        0
                    },
                )
            }
            _ => None,
        };
        let redout = self.redout_enabled
            && match self.options.redout {
                RedoutSource::Cpu => cpu_contact,
                _ => pixels.unwrap_or(0) > 0 || self.lens_is_outside(world_from_tip),
            };
        Ok((pixels, redout, waited))
    }

    /// Is the lens past the wall, outside the lumen? Its signed distance to the nearest wall
    /// (the contact model's test) is negative. The collision target cannot tell when the
    /// lens, through the wall, sees no wall at all.
    pub(super) fn lens_is_outside(&self, world_from_tip: &DAffine3) -> bool {
        self.wall.as_ref().is_some_and(|w| {
            w.nearest(
                world_from_tip.translation,
                crate::contact::Method::Exact,
                f64::MAX,
            )
            .is_some_and(|hit| hit.distance_mm < 0.0)
        })
    }
}

pub use crate::contact::lens_through_wall;
