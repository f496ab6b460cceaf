//! Space carving: which cells of a voxel grid can be inside the object, given masks and depth.
//! A cell survives when, in every view where its centre projects inside the image, it lies
//! inside the object mask and not in front of the observed depth by more than a tolerance. Views
//! a cell projects outside of say nothing about it. The occupied volume bounds mass integration.

use glam::DVec3;
use image::GrayImage;
use rayon::prelude::*;

use crate::scene::Camera;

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

fn survives(p: DVec3, views: &[CarveView<'_>], tolerance: f64) -> bool {
    for v in views {
        let cv = v.camera.world_to_cv(p);
        let Some(uv) = v.camera.intrinsics.project_cv(cv) else { continue };
        if !v.camera.intrinsics.contains(uv) {
            continue;
        }
        let (x, y) = (uv.x as u32, uv.y as u32);
        if v.mask.get_pixel(x, y).0[0] == 0 {
            return false;
        }
        if let Some((depth, convention)) = v.depth {
            let observed = depth[(y * v.camera.intrinsics.width + x) as usize] as f64;
            if observed > 0.0 {
                let d = match convention {
                    DepthConvention::Z => cv.z,
                    DepthConvention::Distance => cv.length(),
                };
                if d < observed - tolerance {
                    return false;
                }
            }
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
