//! Test support for crates whose tests need a small synthetic scene on disk (one of the shipped
//! descriptions in `graphs/scenes/`, rendered into a directory) or a solid of known cells. Always compiled (a few lines),
//! so test builds and normal builds share one build of this crate.

use std::path::{Path, PathBuf};

use crate::geometry::{Grid, Solid};
use crate::synth::{GroundTruthFile, Object, SynthError, SynthOptions, write_scene};

/// `graphs/scenes/<desc>` rendered into `dir` with 400 surface truth points.
pub fn small_scene(desc: &str, dir: &Path, views: usize, size: u32) -> Result<GroundTruthFile, SynthError> {
    scene_with_points(desc, dir, views, size, 400)
}

/// `graphs/scenes/<desc>` rendered into `dir`, with `surface_points` truth points.
pub fn scene_with_points(desc: &str, dir: &Path, views: usize, size: u32, surface_points: usize) -> Result<GroundTruthFile, SynthError> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes").join(desc);
    let obj = Object::load(&root)?;
    let opts = SynthOptions { views, width: size, height: size, seed: 1, surface_points, ..Default::default() };
    write_scene(&obj, dir, &opts, |_, _| {})
}

/// A solid of `n`^3 inside cells of side `cell` with one outside layer around them, its grid
/// starting at `min` (the cube spans `min + cell` to `min + (n + 1) cell` on each axis).
pub fn cube_of_cells(n: usize, cell: f64, min: glam::DVec3) -> Solid {
    let m = n + 2;
    let inside: Vec<bool> = (0..m * m * m)
        .map(|i| {
            let (x, y, z) = (i % m, (i / m) % m, i / (m * m));
            [x, y, z].iter().all(|c| (1..=n).contains(c))
        })
        .collect();
    Solid::from_occupancy(Grid { min, cell, dims: [m, m, m] }, inside)
}
