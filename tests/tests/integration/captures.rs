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

/// The mug on a floor before a backdrop: rendered with masks (alpha) and without (plain RGB, as
/// a phone gives it). Without masks the object is found from depth, above the floor, and the
/// mass stays within 20% of the masked scene's.
///
/// Slow (92 s on the 2-core CI machine, 2026-12-22): the RGB-D mass graph with CLIP twice (the
/// masked and the unmasked scene, 20 views of 96 px each), since the test is their agreement.
#[test]
fn a_scene_without_masks_gives_the_mass_of_the_same_scene_with_them() {
    let d = dir("no-masks");
    write_mug_on_floor(&d);
    for (dir_name, extra) in [("masked", None), ("plain", Some("--no-alpha"))] {
        let mut args = vec!["scene", "synth", "mug_on_floor.ron", "--out", dir_name, "--views", "20", "--size", "96"];
        args.extend(extra);
        d.cmd(&args).ok().assert_stdout_has("mass 0.4173 kg");
    }
    let graph = repo().join("graphs/rgbd-mass.ron").to_string_lossy().into_owned();
    let clip = std::env::var("N2P_TEST_CLIP").expect("N2P_TEST_CLIP (scripts/setup.sh sets it)");
    let mass = |scene: &str| -> (f64, n2p_tests::harness::Ran) {
        let args = [
            format!("scene={}", d.root.join(scene).display()),
            format!("clip_model={clip}"),
            format!("report_dir={}", d.root.join(format!("out/{scene}/report")).display()),
            format!("export_dir={}", d.root.join(format!("out/{scene}")).display()),
            "source_samples=4000".into(),
            "dense_samples=20000".into(),
        ];
        let mut cmd = vec!["graph", "run", &graph, "--json"];
        for a in &args {
            cmd.extend(["--set", a.as_str()]);
        }
        let r = with_clip_runtime(d.cmd(&cmd)).ok();
        (centre(&crate::output_json(&d, &r, "mass")), r)
    };
    let (masked, _) = mass("masked");
    let (plain, run) = mass("plain");
    let notes = run.summary()["notes"].to_string();
    assert!(notes.contains("no masks: 20 views masked by the object's box, found from depth, above the floor"), "{notes}");
    let ratio = plain / masked;
    eprintln!("mass: masked {masked:.4} kg, without masks {plain:.4} kg (ratio {ratio:.3}; truth 0.4173 kg)");
    assert!((ratio - 1.0).abs() <= 0.2, "without masks {plain:.4} kg against {masked:.4} kg with them");
    // `crop: off` keeps the old rule (the whole image is the object): the floor's points enter
    // and the mass moves.
    let clip_set = format!("clip_model={clip}");
    let scene_set = format!("scene={}", d.root.join("plain").display());
    let r = with_clip_runtime(d.cmd(&[
        "graph",
        "run",
        &graph,
        "--set",
        &scene_set,
        "--set",
        &clip_set,
        "--set",
        "crop=\"off\"",
        "--set",
        "dense_samples=20000",
        "--set",
        "source_samples=4000",
        "--json",
    ]))
    .ok();
    let off = centre(&crate::output_json(&d, &r, "mass"));
    eprintln!("  with crop off: {off:.4} kg");
    assert!((off - plain).abs() > 1e-3 * plain, "crop off gave the cropped mass {off:.4} kg");
    assert!(!r.summary()["notes"].to_string().contains("no masks:"), "crop off masked the views");
}

/// The same mug on its floor as photos alone (no alpha, no depth, as a camera without LiDAR
/// gives them) through the NeRF graph: the field learns the backdrop as its background, the
/// object is found in the field's depth above the floor, and the mass stays within 20% of the
/// masked scene's through the same graph.
///
/// Slow (219 s on the 2-core CI machine, 2026-12-22, the slowest test): the NeRF mass graph
/// twice (the masked and the photos-alone scene), each a 400-step field over 24 views of 64 px,
/// then CLIP and the integral. Finding the object in a field's depth needs a field that has
/// learned the floor, which fewer steps do not give.
#[test]
fn photos_alone_give_the_mass_of_the_same_scene_with_masks() {
    let d = dir("photos-alone");
    write_mug_on_floor(&d);
    for (dir_name, extra) in [("masked", None), ("photos", Some("--no-alpha"))] {
        let mut args = vec!["scene", "synth", "mug_on_floor.ron", "--out", dir_name, "--views", "24", "--size", "64"];
        args.extend(extra);
        d.cmd(&args).ok();
    }
    // Photos alone: no depth maps either.
    let transforms = d.root.join("photos/transforms.json");
    let mut t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&transforms).expect("transforms")).expect("json");
    for f in t["frames"].as_array_mut().expect("frames") {
        f.as_object_mut().expect("frame").remove("depth_file_path");
    }
    std::fs::write(&transforms, t.to_string()).expect("write");
    d.cmd(&["scene", "check", "photos"]).ok().assert_stdout_has("depth maps: 0 of 24");
    let graph = repo().join("graphs/mass.ron").to_string_lossy().into_owned();
    let clip = std::env::var("N2P_TEST_CLIP").expect("N2P_TEST_CLIP (scripts/setup.sh sets it)");
    let mass = |scene: &str| -> (f64, n2p_tests::harness::Ran) {
        let mut args = vec![
            format!("scene={}", d.root.join(scene).display()),
            format!("clip_model={clip}"),
            format!("report_dir={}", d.root.join(format!("out/{scene}/report")).display()),
            format!("export_dir={}", d.root.join(format!("out/{scene}")).display()),
        ];
        args.extend(
            [
                "steps=400",
                "rays=1024",
                "levels=8",
                "log2_table=14",
                "max_res=128",
                "hidden=32",
                "source_rays=4000",
                "dense_rays=16000",
                "patch=16",
            ]
            .map(String::from),
        );
        let mut cmd = vec!["graph", "run", &graph, "--json"];
        for a in &args {
            cmd.extend(["--set", a.as_str()]);
        }
        let r = with_clip_runtime(d.cmd(&cmd)).ok();
        (centre(&crate::output_json(&d, &r, "mass")), r)
    };
    let (masked, with_masks) = mass("masked");
    let (photos, run) = mass("photos");
    let notes = run.summary()["notes"].to_string();
    assert!(notes.contains("24 views masked by the object's region, found in the field's depth, above the floor"), "{notes}");
    assert!(!with_masks.summary()["notes"].to_string().contains("masked by the object's region"), "the masked scene was re-masked");
    let ratio = photos / masked;
    eprintln!("mass: masked {masked:.4} kg, photos alone {photos:.4} kg (ratio {ratio:.3}; truth 0.4173 kg)");
    assert!((ratio - 1.0).abs() <= 0.2, "photos alone {photos:.4} kg against {masked:.4} kg with masks");
    // The masks it found, as the export wrote them, against the true silhouettes (the masked
    // render's alpha, from the same cameras). Issue 31's goal is IoU 0.9 on 90% of views; at
    // these 64 px the benchmark's mug on wood gives a median of 0.88 with 11 of 24 views at 0.9
    // (scripts/benchmark-photos.sh, docs/scenes.md; 0.91 and 15 before the map stopped at the
    // ground, which costs the silhouette's edge a pixel here and gains the objects the colour of
    // their floor), and this run 0.86, so the test holds the median at 0.85.
    let mut ious = found_mask_ious(&d.root.join("out/photos"), &d.root.join("masked"));
    let good = ious.iter().filter(|&&v| v >= 0.9).count();
    eprintln!("found masks: IoU >= 0.9 on {good} of {} views: {ious:.3?}", ious.len());
    assert_eq!(ious.len(), 24, "a mask per view");
    ious.sort_by(f64::total_cmp);
    assert!(ious[12] >= 0.85, "the found masks' median IoU is {:.3}: {ious:.3?}", ious[12]);
}

/// The IoU of each mask in `export/masks/index.json` with the silhouette (alpha) of the same
/// image in `masked`.
fn found_mask_ious(export: &std::path::Path, masked: &std::path::Path) -> Vec<f64> {
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(export.join("masks/index.json")).expect("masks/index.json")).expect("json");
    let views = index.as_array().expect("a list");
    views
        .iter()
        .map(|v| {
            let truth = image::open(masked.join(v["image"].as_str().expect("image"))).expect("masked image").to_rgba8();
            let found = image::open(export.join(v["mask"].as_str().expect("mask"))).expect("mask").to_luma8();
            assert_eq!(truth.dimensions(), found.dimensions(), "{v}");
            let (mut both, mut either) = (0u64, 0u64);
            for (t, f) in truth.pixels().zip(found.pixels()) {
                let (t, f) = (t.0[3] > 0, f.0[0] > 0);
                both += u64::from(t && f);
                either += u64::from(t || f);
            }
            if either == 0 { 1.0 } else { both as f64 / either as f64 }
        })
        .collect()
}

/// `mug_on_floor.ron`: the mug on a wooden floor before a backdrop.
fn write_mug_on_floor(d: &n2p_tests::harness::Dir) {
    let mug = std::fs::read_to_string(repo().join("graphs/scenes/mug.ron")).expect("mug.ron");
    let body = mug.trim_end().strip_suffix(')').expect("a RON struct").trim_end().trim_end_matches(',');
    let surroundings = "surroundings: Some(Surroundings(floor: Some(Floor(size: 2.0, texture: Wood(light: (0.8, 0.65, 0.45), \
                        dark: (0.5, 0.35, 0.2), ring: 0.02))), backdrop: (0.5, 0.55, 0.6)))";
    d.create("mug_on_floor.ron", &format!("{body},\n    {surroundings},\n)\n"));
}

/// The environment the CLIP nodes need (ONNX Runtime and the BPE vocabulary), from setup.sh.
fn with_clip_runtime(c: n2p_tests::harness::TestCommand) -> n2p_tests::harness::TestCommand {
    let var = |k: &str| std::env::var(k).unwrap_or_else(|_| panic!("{k} is not set: run through scripts/test.sh (it sources setup.sh)"));
    c.env("N2P_CLIP_VOCAB", var("N2P_CLIP_VOCAB")).env("ORT_DYLIB_PATH", var("ORT_DYLIB_PATH"))
}

/// A mass range's centre, the point estimate.
fn centre(range: &serde_json::Value) -> f64 {
    (range["low"].as_f64().expect("low") + range["high"].as_f64().expect("high")) / 2.0
}
