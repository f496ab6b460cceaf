//! Captures from other tools: `scene import` and `scene export colmap` through the CLI, and a
//! phone-sized depth map (smaller than its image) through a pipeline.

use crate::{dir, repo};

fn fixture(name: &str) -> String {
    repo().join("nodes/scene/tests/fixtures/capture").join(name).to_string_lossy().into_owned()
}

#[test]
fn captures_import_check_and_round_trip_through_colmap() {
    let d = dir("captures");
    for (kind, name) in [("colmap", "colmap-text"), ("colmap", "colmap-bin"), ("record3d", "record3d"), ("polycam", "polycam")] {
        let out = format!("{name}-scene");
        let r = d.cmd(&["scene", "import", kind, &fixture(name), "--out", &out]).ok();
        r.assert_stdout_has("2 views");
        d.cmd(&["scene", "check", &out]).ok().assert_stdout_has("2 views");
    }
    d.cmd(&["scene", "import", "polycam", &fixture("polycam"), "--out", "p2", "--min-confidence", "2"])
        .ok()
        .assert_stderr_has("below confidence 2")
        .assert_stdout_has("2 with depth");
    // A synthetic scene out to COLMAP and back.
    let desc = repo().join("graphs/scenes/mug.ron").to_string_lossy().into_owned();
    d.cmd(&["scene", "synth", &desc, "--out", "mug", "--views", "4", "--size", "32"]).ok();
    d.cmd(&["scene", "export", "colmap", "mug", "--out", "mug-colmap"]).ok().assert_stdout_has("wrote 4 views as a COLMAP text model");
    d.cmd(&["scene", "import", "colmap", "mug-colmap", "--out", "mug-back"]).ok().assert_stdout_has("4 views");
    // Refusals name what is wrong and write nothing.
    d.cmd(&["scene", "import", "colmap", "mug", "--out", "nothing"]).expect_code(2).assert_stderr_has("no COLMAP model found");
    d.cmd(&["scene", "import", "record3d", &fixture("record3d"), "--out", "mug"]).expect_code(2).assert_stderr_has("is not empty");
    assert!(!d.root.join("nothing").exists());
}

#[test]
fn a_depth_map_smaller_than_its_image_runs_through_the_rgbd_graph() {
    let d = dir("lidar-depth");
    let desc = repo().join("graphs/scenes/plastic_box.ron").to_string_lossy().into_owned();
    d.cmd(&["scene", "synth", &desc, "--out", "box", "--views", "8", "--size", "64"]).ok();
    // Every depth map at a quarter of the image's size, as a phone's LiDAR gives it.
    for i in 0..8 {
        let p = d.root.join(format!("box/depth/frame_{i:05}.png"));
        let full = image::open(&p).expect("depth").to_luma16();
        let small = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(16, 16, |x, y| *full.get_pixel(x * 4 + 2, y * 4 + 2));
        small.save(&p).expect("save");
    }
    d.cmd(&["scene", "check", "box"]).ok().assert_stdout_has("depth maps: 8 of 8");
    let graph = repo().join("graphs/rgbd-points.ron").to_string_lossy().into_owned();
    let set = format!("scene={}", d.root.join("box").display());
    let r = d.cmd(&["graph", "run", &graph, "--set", &set, "--json"]).ok();
    let points = r.summary()["outputs"]["points"][0].as_str().expect("points").to_string();
    d.cmd(&["cache", "ply", &points, "box.ply"]).ok();
    let ply = n2p_scene::ply::PlyCloud::read(&std::fs::read(d.root.join("box.ply")).expect("ply")).expect("parses");
    assert!(ply.positions.len() > 50, "{} points", ply.positions.len());
}
