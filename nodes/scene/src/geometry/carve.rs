//! Space carving: which cells of a voxel grid can be inside the object, given masks and depth.
//! A cell survives when, in every view where its centre projects inside the image, it lies
//! inside the object mask and not in front of the observed depth (the nearest its pixel's
//! neighbourhood observes) by more than a tolerance. Views
//! a cell projects outside of say nothing about it. The occupied volume bounds mass integration.

use glam::DVec3;
use image::GrayImage;
use rayon::prelude::*;

use crate::Camera;

/// What a depth map's values measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthConvention {
    /// Along the optical axis (nerfstudio depth files, depth sensors).
    Z,
    /// Euclidean distance from the camera centre (rendered NeRF depth, as the reference).
    Distance,
}

pub struct CarveView<'a> {
    pub camera: &'a Camera,
    /// Object mask (> 0 is the object).
    pub mask: &'a GrayImage,
    /// Per-pixel depth, row-major, 0 where unknown; in the same units as the grid.
    pub depth: Option<(&'a [f32], DepthConvention)>,
}

/// An axis-aligned grid of `dims` cubic cells of side `cell` from `min`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub min: DVec3,
    pub cell: f64,
    pub dims: [usize; 3],
}

impl Grid {
    /// The grid of cells of side `cell` covering the box `[lo, hi]`.
    pub fn covering(lo: DVec3, hi: DVec3, cell: f64) -> Self {
        let size = (hi - lo).max(DVec3::ZERO);
        let dims = [size.x, size.y, size.z].map(|s| ((s / cell).ceil() as usize).max(1));
        Self { min: lo, cell, dims }
    }

    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn centre(&self, x: usize, y: usize, z: usize) -> DVec3 {
        self.min + (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * self.cell
    }

    pub fn cell_volume(&self) -> f64 {
        self.cell * self.cell * self.cell
    }
}

/// The surviving cells, as a flat x-fastest occupancy vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Carved {
    pub grid: Grid,
    pub occupied: Vec<bool>,
}

impl Carved {
    pub fn count(&self) -> usize {
        self.occupied.iter().filter(|o| **o).count()
    }

    pub fn volume(&self) -> f64 {
        self.count() as f64 * self.grid.cell_volume()
    }
}

/// What one view sees at a point's pixel.
pub(crate) struct Sighting {
    /// Whether the pixel is in the object mask.
    pub in_mask: bool,
    /// What the depth map says there, when the view has one.
    pub depth: Option<SeenDepth>,
}

/// A depth map's reading at a point's pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SeenDepth {
    /// The pixel's value (0 where unknown).
    pub observed: f64,
    /// The point's own depth in the map's convention.
    pub own: f64,
    /// The nearest known value of the pixel and its eight neighbours (0 where none is known):
    /// what the free-space test uses. A pixel on a depth edge (a silhouette, a face seen edge
    /// on) holds one side's value for its whole footprint, so a point a fraction of a pixel
    /// inside the near side can read the far side's depth and would be carved away; the
    /// neighbourhood's nearest value is what the whole footprint is sure to be free in front of.
    pub nearest: f64,
}

impl CarveView<'_> {
    /// `None` when `p` is behind the camera or outside the image: the view says nothing of it.
    pub(crate) fn sight(&self, p: DVec3) -> Option<Sighting> {
        let cv = self.camera.world_to_cv(p);
        let uv = self.camera.intrinsics.project_cv(cv)?;
        if !self.camera.intrinsics.contains(uv) {
            return None;
        }
        let (x, y) = (uv.x as u32, uv.y as u32);
        let (w, h) = (self.camera.intrinsics.width, self.camera.intrinsics.height);
        let depth = self.depth.map(|(depth, convention)| {
            let at = |x: u32, y: u32| depth[(y * w + x) as usize] as f64;
            let known = |d: &f64| *d > 0.0 && d.is_finite();
            let nearest = (y.saturating_sub(1)..=(y + 1).min(h - 1))
                .flat_map(|ny| (x.saturating_sub(1)..=(x + 1).min(w - 1)).map(move |nx| (nx, ny)))
                .map(|(nx, ny)| at(nx, ny))
                .filter(known)
                .fold(f64::INFINITY, f64::min);
            let own = match convention {
                DepthConvention::Z => cv.z,
                DepthConvention::Distance => cv.length(),
            };
            SeenDepth { observed: at(x, y), own, nearest: if nearest.is_finite() { nearest } else { 0.0 } }
        });
        Some(Sighting { in_mask: self.mask.get_pixel(x, y).0[0] != 0, depth })
    }
}

fn survives(p: DVec3, views: &[CarveView<'_>], tolerance: f64) -> bool {
    for v in views {
        let Some(seen) = v.sight(p) else {
            continue;
        };
        if !seen.in_mask {
            return false;
        }
        if let Some(depth) = seen.depth
            && depth.nearest > 0.0
            && depth.own < depth.nearest - tolerance
        {
            return false;
        }
    }
    true
}

/// Carves `grid` against every view; parallel over z-slices.
pub fn carve(grid: Grid, views: &[CarveView<'_>], depth_tolerance: f64) -> Carved {
    let [nx, ny, nz] = grid.dims;
    let occupied: Vec<bool> = (0..nz)
        .into_par_iter()
        .flat_map_iter(|z| {
            let mut slice = Vec::with_capacity(nx * ny);
            for y in 0..ny {
                for x in 0..nx {
                    slice.push(survives(grid.centre(x, y, z), views, depth_tolerance));
                }
            }
            slice
        })
        .collect();
    Carved { grid, occupied }
}

/// Carving one rendered shape, for the tests and the benchmark's error-against-grid-size table.
pub mod shape_carving {
    use super::*;
    use crate::FieldTransform;
    use crate::synth::{Material, Object, Part, Shape, SynthOptions, SynthScene, Texture, render_view};

    /// Renders one shape from the hemisphere rig and carves it at `cells_per_ns` cells per field
    /// unit (the reference: 512). Returns (carved volume, analytic volume, cells, carving seconds).
    pub fn carve_shape(shape: Shape, cells_per_ns: f64, views: usize, size: u32) -> (f64, f64, usize, f64) {
        let desc = SynthScene {
            name: "shape".into(),
            description: String::new(),
            materials: [("m".to_string(), Material { density: 1000.0, friction: None, shore: None })].into(),
            parts: vec![Part {
                name: "p".into(),
                shape,
                position: (0.0, 0.0, 0.1),
                rotation_deg: (0.0, 0.0, 20.0),
                material: "m".into(),
                texture: Texture::Default,
                wall: None,
            }],
            surroundings: None,
        };
        let obj = Object::build(desc, std::path::Path::new(".")).expect("builds");
        let opts = SynthOptions { views, width: size, height: size, ..Default::default() };
        let rendered: Vec<_> = obj.rig(&opts).into_iter().map(|c| render_view(&obj, c, 0)).collect();
        let masks: Vec<GrayImage> =
            rendered.iter().map(|v| GrayImage::from_fn(size, size, |x, y| image::Luma([v.rgba.get_pixel(x, y).0[3]]))).collect();
        let poses: Vec<_> = rendered.iter().map(|v| v.camera.camera_to_world).collect();
        let t = FieldTransform::from_poses(&poses);
        let carve_views: Vec<CarveView<'_>> = rendered
            .iter()
            .zip(&masks)
            .map(|(v, m)| CarveView { camera: &v.camera, mask: m, depth: Some((&v.depth_z, DepthConvention::Z)) })
            .collect();
        // The object's bounding box, as the source point cloud's bounds give it: views from the
        // upper hemisphere cannot carve below the object, so the box bounds it there.
        let (lo, hi) = obj.bounds();
        let grid = Grid::covering(lo, hi, t.length_to_world(1.0 / cells_per_ns));
        let started = std::time::Instant::now();
        let carved = carve(grid, &carve_views, t.length_to_world(0.05));
        (carved.volume(), obj.volume(), grid.len(), started.elapsed().as_secs_f64())
    }
}

#[cfg(test)]
mod tests {
    use super::shape_carving::carve_shape;
    use super::*;
    use crate::synth::Shape;

    #[test]
    fn carving_a_box_and_a_cylinder_recovers_their_volume_within_5_percent() {
        for shape in [Shape::Box { size: (0.3, 0.2, 0.15) }, Shape::Cylinder { radius: 0.1, height: 0.25 }] {
            let (carved, truth, _, _) = carve_shape(shape.clone(), 512.0, 30, 160);
            let err = (carved - truth).abs() / truth;
            assert!(err < 0.05, "{shape:?}: carved {carved:.6} m^3 vs {truth:.6} m^3 ({:.1}%)", err * 100.0);
        }
    }

    #[test]
    fn out_of_mask_and_in_front_of_depth_cells_are_carved() {
        use crate::{Camera, Distortion, Intrinsics};
        let k = Intrinsics { fx: 50.0, fy: 50.0, cx: 50.0, cy: 50.0, width: 100, height: 100, distortion: Distortion::default() };
        let cam = Camera::look_at(k, DVec3::new(0.0, -5.0, 0.0), DVec3::ZERO);
        // The mask keeps the left half of the image; the observed surface is 5 m away.
        let mask = GrayImage::from_fn(100, 100, |x, _| image::Luma([if x < 50 { 255 } else { 0 }]));
        let depth = vec![5.0f32; 100 * 100];
        let views = [CarveView { camera: &cam, mask: &mask, depth: Some((&depth, DepthConvention::Z)) }];
        let left_on_surface = DVec3::new(-0.5, 0.0, 0.0);
        let right = DVec3::new(0.5, 0.0, 0.0);
        let left_in_front = DVec3::new(-0.5, -1.0, 0.0);
        assert!(survives(left_on_surface, &views, 0.1));
        assert!(!survives(right, &views, 0.1), "outside the mask");
        assert!(!survives(left_in_front, &views, 0.1), "in front of the observed surface");
        assert!(survives(DVec3::new(-0.5, 3.0, 0.0), &views, 0.1), "behind the surface is unobserved");
        assert!(survives(DVec3::new(0.0, 0.0, 100.0), &views, 0.1), "outside the image says nothing");
    }

    /// A point a fraction of a pixel inside a depth edge's near side, in a pixel that holds the
    /// far side's depth, is not seen through: the free-space test takes the nearest depth of the
    /// pixel's neighbourhood (before, such pixels carved the upper part of a tabletop seen edge
    /// on away).
    #[test]
    fn a_depth_edge_does_not_carve_the_near_side() {
        use crate::{Camera, Distortion, Intrinsics};
        let k = Intrinsics { fx: 50.0, fy: 50.0, cx: 50.0, cy: 50.0, width: 100, height: 100, distortion: Distortion::default() };
        let cam = Camera::look_at(k, DVec3::new(0.0, -5.0, 0.0), DVec3::ZERO);
        let mask = GrayImage::from_pixel(100, 100, image::Luma([255]));
        // A near surface at 5 m over columns 0..50, a far one at 8 m beyond.
        let depth: Vec<f32> = (0..100 * 100).map(|i| if i % 100 < 50 { 5.0 } else { 8.0 }).collect();
        let views = [CarveView { camera: &cam, mask: &mask, depth: Some((&depth, DepthConvention::Z)) }];
        // Column 50's left edge is x = 0 at 5 m; a point on the near surface 0.4 px into column 50.
        let on_the_edge = DVec3::new(0.4 * 5.0 / 50.0, 0.0, 0.0);
        let seen = views[0].sight(on_the_edge).and_then(|s| s.depth).expect("a depth");
        assert_eq!((seen.observed, seen.nearest), (8.0, 5.0));
        assert!(survives(on_the_edge, &views, 0.1), "carved by the far side's depth");
        // Two pixels into the far side, in front of the far surface: free space.
        assert!(!survives(DVec3::new(2.5 * 5.0 / 50.0, 0.0, 0.0), &views, 0.1));
        // Where the map is flat, the pixel's own value and its neighbourhood's agree.
        let inside = views[0].sight(DVec3::new(-1.0, 0.0, 0.0)).and_then(|s| s.depth).expect("a depth");
        assert_eq!((inside.observed, inside.nearest), (5.0, 5.0));
    }
}
