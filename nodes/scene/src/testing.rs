//! Test support for crates that need a small synthetic scene on disk (feature `testing`).

use std::path::{Path, PathBuf};

use crate::synth::{Object, SynthOptions, write_scene};

pub fn small_scene(desc: &str, dir: &Path, views: usize, size: u32) -> crate::synth::GroundTruthFile {
    scene_with_points(desc, dir, views, size, 400)
}

pub fn scene_with_points(desc: &str, dir: &Path, views: usize, size: u32, surface_points: usize) -> crate::synth::GroundTruthFile {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes").join(desc);
    let obj = Object::load(&root).expect("description loads");
    let opts = SynthOptions { views, width: size, height: size, seed: 1, surface_points, ..Default::default() };
    write_scene(&obj, dir, &opts, |_, _| {}).expect("writes")
}
