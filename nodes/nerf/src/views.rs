//! Training views, their rays, and what training starts from, read off the views before the
//! first step: the occupancy grid with the cells the masks show empty carved away, and the
//! learned background's first map.

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use super::background::{DEFAULT_ROWS, EnvironmentMap};
use super::render::Occupancy;
use n2p_scene::{Camera, FieldTransform};

/// One training view: its world camera and straight (not premultiplied) RGBA in [0, 1].
pub struct View {
    pub camera: Camera,
    pub rgba: Vec<[f32; 4]>,
}

/// A unit-direction ray in field space.
pub fn field_ray(t: &FieldTransform, cam: &Camera, uv: DVec2) -> ([f32; 3], [f32; 3]) {
    let (o, d) = cam.ray(uv);
    let of = t.world_to_field(o);
    let df: DVec3 = (t.rotation * d).normalize();
    ([of.x as f32, of.y as f32, of.z as f32], [df.x as f32, df.y as f32, df.z as f32])
}

/// Alpha above which a pixel counts as the object when carving the starting occupancy grid: low,
/// so only clear background removes a cell.
const CARVE_ALPHA: f32 = 0.05;

/// The occupancy grid training starts from: every cell, less those some view's mask shows to be
/// empty (the cell's whole projection lies in that view's background). Views without masks
/// (alpha 1 everywhere) carve nothing. Without this, training marches every cell of the box
/// until the first occupancy update, hundreds of samples a ray.
pub fn initial_occupancy(res: usize, views: &[View], transform: &FieldTransform) -> Occupancy {
    let mut occ = Occupancy::full(res);
    let verts = res + 1;
    let vertex = |i: usize| {
        let (x, y, z) = (i % verts, (i / verts) % verts, i / (verts * verts));
        let f = |c: usize| -1.0 + 2.0 * c as f64 / res as f64;
        transform.field_to_world(DVec3::new(f(x), f(y), f(z)))
    };
    for view in views {
        let (w, h) = (view.camera.intrinsics.width as usize, view.camera.intrinsics.height as usize);
        if view.rgba.len() != w * h || view.rgba.iter().all(|p| p[3] > CARVE_ALPHA) {
            continue;
        }
        // Foreground pixels in the rectangle [0, x) x [0, y), for O(1) box counts.
        let mut integral = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0u32;
            for x in 0..w {
                row += u32::from(view.rgba[y * w + x][3] > CARVE_ALPHA);
                integral[(y + 1) * (w + 1) + x + 1] = integral[y * (w + 1) + x + 1] + row;
            }
        }
        let projected: Vec<Option<DVec2>> = (0..verts * verts * verts).into_par_iter().map(|i| view.camera.project(vertex(i))).collect();
        occ.occupied.par_iter_mut().zip(occ.density.par_iter_mut()).enumerate().for_each(|(i, (occupied, density))| {
            if !*occupied {
                return;
            }
            let (x, y, z) = (i % res, (i / res) % res, i / (res * res));
            let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
            for c in 0..8 {
                let v = (x + (c & 1)) + verts * ((y + ((c >> 1) & 1)) + verts * (z + ((c >> 2) & 1)));
                // A corner behind the camera: this view cannot bound the cell.
                let Some(p) = projected[v] else { return };
                lo = lo.min(p);
                hi = hi.max(p);
            }
            // One pixel of margin for rounding and lens distortion; a box leaving the image
            // may hold object outside it, so only boxes inside the image decide.
            let (x0, y0) = ((lo.x - 1.0).floor(), (lo.y - 1.0).floor());
            let (x1, y1) = ((hi.x + 1.0).ceil(), (hi.y + 1.0).ceil());
            if x0 < 0.0 || y0 < 0.0 || x1 > w as f64 || y1 > h as f64 {
                return;
            }
            let (x0, y0, x1, y1) = (x0 as usize, y0 as usize, x1 as usize, y1 as usize);
            let at = |x: usize, y: usize| integral[y * (w + 1) + x];
            if at(x1, y1) + at(x0, y0) == at(x0, y1) + at(x1, y0) {
                *occupied = false;
                *density = 0.0;
            }
        });
    }
    occ
}

/// Cells of a `res`^3 grid over the field's box that at least `share` of `cameras` see: the
/// cell's centre, or a neighbour's, projects into the camera's image in front of it. The object
/// is what the cameras look at (the fused solid's rule too), so density elsewhere, typically a
/// floater just in front of one camera and out of the others' frames, is not the object: a
/// depth rendered over these cells only sees past it.
pub fn seen_by_share(res: usize, cameras: &[Camera], transform: &FieldTransform, share: f64) -> Vec<bool> {
    let centre = |i: usize| {
        let (x, y, z) = (i % res, (i / res) % res, i / (res * res));
        let f = |c: usize| -1.0 + (2.0 * c as f64 + 1.0) / res as f64;
        transform.field_to_world(DVec3::new(f(x), f(y), f(z)))
    };
    let needed = (share * cameras.len() as f64).ceil() as usize;
    let seen: Vec<bool> = (0..res * res * res)
        .into_par_iter()
        .map(|i| {
            let p = centre(i);
            cameras.iter().filter(|c| c.project(p).is_some_and(|uv| c.intrinsics.contains(uv))).count() >= needed
        })
        .collect();
    // Grown by one cell, so a surface whose cell centre falls just outside a frame keeps its cell.
    (0..res * res * res)
        .into_par_iter()
        .map(|i| {
            let (x, y, z) = (i % res, (i / res) % res, i / (res * res));
            let near = |c: usize| c.saturating_sub(1)..=(c + 1).min(res - 1);
            near(z).any(|nz| near(y).any(|ny| near(x).any(|nx| seen[nx + res * (ny + res * nz)])))
        })
        .collect()
}

/// The learned background's starting map: the median colour per direction of about 200 000
/// pixels of the views without masks ([`EnvironmentMap::from_samples`]).
pub(crate) fn starting_background(views: &[View], unmasked: &[bool], transform: &FieldTransform) -> EnvironmentMap {
    let total: usize = views.iter().zip(unmasked).filter(|(_, u)| **u).map(|(v, _)| v.rgba.len()).sum();
    let stride = total.div_ceil(200_000).max(1);
    let samples = views.iter().zip(unmasked).filter(|(_, u)| **u).flat_map(|(view, _)| {
        let w = view.camera.intrinsics.width as usize;
        (0..view.rgba.len()).step_by(stride).map(move |k| {
            let (_, d) = field_ray(transform, &view.camera, DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5));
            let p = view.rgba[k];
            (d, [p[0], p[1], p[2]])
        })
    });
    EnvironmentMap::from_samples(DEFAULT_ROWS, samples)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::march;
    use crate::train::TrainConfig;
    use crate::train::tests::synthetic_views;

    /// A world point in the occupancy grid's unit-cube coordinates.
    fn unit_cube(t: &FieldTransform, world: DVec3) -> [f32; 3] {
        let p = t.world_to_field(world);
        [((p.x + 1.0) * 0.5) as f32, ((p.y + 1.0) * 0.5) as f32, ((p.z + 1.0) * 0.5) as f32]
    }

    /// Every point of the true surface the views' depth maps hold, with its view's index, in
    /// unit-cube coordinates.
    fn true_surface(views: &[View], depths: &[Vec<f32>], t: &FieldTransform) -> Vec<(usize, [f32; 3])> {
        let mut out = Vec::new();
        for (i, (v, z)) in views.iter().zip(depths).enumerate() {
            let w = v.camera.intrinsics.width as usize;
            for (k, &zk) in z.iter().enumerate().filter(|(_, z)| **z > 0.0) {
                let uv = DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                let (o, d) = v.camera.ray(uv);
                out.push((i, unit_cube(t, o + d * (zk as f64 * v.camera.intrinsics.unproject_cv(uv).length()))));
            }
        }
        out
    }

    /// The masks carve the starting grid: every cell holding a point of the true surface stays,
    /// most of the box goes; views without masks carve nothing.
    #[test]
    fn the_starting_occupancy_keeps_the_object_and_drops_what_the_masks_show_empty() {
        let (views, depths, _) = synthetic_views("mug.ron", 12, 40);
        let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
        let occ = initial_occupancy(32, &views, &t);
        // Rays of the training views meet far fewer cells (cells near the cameras, which few
        // views see whole, mostly stay: no ray of a view that sees them marches them).
        let march_cfg = TrainConfig::default().march();
        let (mut full, mut carved, mut samples) = (0, 0, Vec::new());
        for v in &views {
            for k in (0..v.rgba.len()).step_by(7) {
                let w = v.camera.intrinsics.width as usize;
                let (o, d) = field_ray(&t, &v.camera, DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5));
                march(o, d, &march_cfg, &Occupancy::full(32), &mut samples);
                full += samples.len();
                march(o, d, &march_cfg, &occ, &mut samples);
                carved += samples.len();
            }
        }
        assert!(carved * 3 < full, "{carved} samples on the carved grid, {full} on the full one");
        let surface = true_surface(&views, &depths, &t);
        for (i, u) in &surface {
            assert!(occ.is_occupied(*u), "a surface point of view {i} lies in a carved cell");
        }
        assert!(surface.len() > 1000);
        let opaque: Vec<View> =
            views.iter().map(|v| View { camera: v.camera, rgba: v.rgba.iter().map(|p| [p[0], p[1], p[2], 1.0]).collect() }).collect();
        assert_eq!(initial_occupancy(32, &opaque, &t).fraction_occupied(), 1.0);
    }

    /// The cells half the cameras see hold every point of the true surface, and none of the
    /// cells just in front of a camera (where a floater hides the object from that view alone).
    #[test]
    fn the_cells_half_the_cameras_see_hold_the_object_and_not_the_space_before_a_camera() {
        let (views, depths, _) = synthetic_views("mug.ron", 12, 40);
        let cameras: Vec<Camera> = views.iter().map(|v| v.camera).collect();
        let t = FieldTransform::from_poses(&cameras.iter().map(|c| c.camera_to_world).collect::<Vec<_>>());
        let res = 32;
        let mut occ = Occupancy::full(res);
        occ.restrict(&seen_by_share(res, &cameras, &t, 0.5));
        let surface = true_surface(&views, &depths, &t);
        for (i, u) in &surface {
            assert!(occ.is_occupied(*u), "a surface point of view {i} lies in a cell fewer than half the cameras see");
        }
        assert!(surface.len() > 1000);
        for c in &cameras {
            // A fifth of the way from the camera to the object, on its axis.
            let (o, d) = c.ray(DVec2::new(c.intrinsics.width as f64 / 2.0, c.intrinsics.height as f64 / 2.0));
            let target = o + d * 0.2 * c.center().length();
            assert!(!occ.is_occupied(unit_cube(&t, target)), "the space just in front of a camera is kept: {target}");
        }
        assert!(occ.fraction_occupied() < 0.5, "{} of the box kept", occ.fraction_occupied());
    }
}
