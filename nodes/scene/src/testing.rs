//! Test support for crates whose tests need a small synthetic scene on disk: one of the shipped
//! descriptions in `graphs/scenes/`, rendered into a directory. Always compiled (a few lines),
//! so test builds and normal builds share one build of this crate.

use std::path::{Path, PathBuf};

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
