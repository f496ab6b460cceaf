//! Which points of a field's rendered depth the other views agree on: a radiance field explains
//! what one view alone shows (an aliased floor texture, a reflection) with haze in front of
//! that view, and the other views look through that haze at what lies behind it.

use glam::DVec3;

use crate::Camera;

/// How far in front of another view's depth a point must lie, in cells of the region's
/// clustering, for that view to see through it: a field's depth of a surface scatters by about
/// a cell (1% of the camera distance) at the sample's CPU settings.
pub(super) const SEE_THROUGH_CELLS: f64 = 3.0;

/// Whether more than half of the other views that have `p` (a point of view `own`'s depth) in
/// frame see through it: their depth there lies more than `tolerance` behind it, or their ray
/// stayed transparent (depth 0). A view whose depth is nearer sees something in front of `p`
/// and says nothing against it.
pub(super) fn seen_through(cameras: &[Camera], depths: &[Vec<f32>], own: usize, p: DVec3, tolerance: f64) -> bool {
    let (mut in_frame, mut through) = (0usize, 0usize);
    for (j, (camera, depth)) in cameras.iter().zip(depths).enumerate() {
        if j == own {
            continue;
        }
        let local = camera.world_to_cv(p);
        let Some(uv) = camera.intrinsics.project_cv(local).filter(|uv| camera.intrinsics.contains(*uv)) else { continue };
        let k = camera.intrinsics;
        let z = depth[(uv.y as u32 * k.width + uv.x as u32) as usize];
        in_frame += 1;
        if !(z > 0.0 && z.is_finite()) || z as f64 > local.z + tolerance {
            through += 1;
        }
    }
    2 * through > in_frame
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Intrinsics;

    /// Three cameras round a wall at x = 0 (each sees it at its own depth), and a point of haze
    /// in front of the wall for the first.
    #[test]
    fn haze_one_view_holds_is_seen_through_and_the_surface_is_not() {
        let k = Intrinsics { fx: 60.0, fy: 60.0, cx: 32.0, cy: 32.0, width: 64, height: 64, distortion: Default::default() };
        let cameras: Vec<Camera> =
            [-0.3, 0.0, 0.3].iter().map(|&y| Camera::look_at(k, DVec3::new(2.0, y, 0.0), DVec3::new(0.0, y, 0.0))).collect();
        // Every view's z-depth of the plane x = 0: 2 along its axis, a little more off it.
        let depths: Vec<Vec<f32>> = cameras
            .iter()
            .map(|c| {
                let mut d = vec![0.0f32; 64 * 64];
                for (i, z) in d.iter_mut().enumerate() {
                    let (o, dir) = c.pixel_ray((i % 64) as u32, (i / 64) as u32);
                    let t = -o.x / dir.x;
                    *z = c.world_to_cv(o + dir * t).z as f32;
                }
                d
            })
            .collect();
        let on_wall = DVec3::new(0.0, 0.05, 0.02);
        let haze = DVec3::new(0.5, 0.05, 0.02);
        assert!(!seen_through(&cameras, &depths, 0, on_wall, 0.03));
        assert!(seen_through(&cameras, &depths, 0, haze, 0.03));
        // A point behind the wall is hidden from the others, not seen through.
        assert!(!seen_through(&cameras, &depths, 0, DVec3::new(-0.5, 0.05, 0.02), 0.03));
        // Where the others' rays stayed transparent, they see through whatever is there.
        let empty: Vec<Vec<f32>> = vec![depths[0].clone(), vec![0.0; 64 * 64], vec![0.0; 64 * 64]];
        assert!(seen_through(&cameras, &empty, 0, on_wall, 0.03));
    }
}
