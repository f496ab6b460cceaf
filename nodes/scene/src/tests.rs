//! Loading synthetic scenes back, and every kind of broken scene.

use std::path::Path;

use glam::DVec3;

use crate::nerfstudio::{LoadOptions, load};
use crate::testing::small_scene;

fn edit_transforms(dir: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let p = dir.join("transforms.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).expect("read")).expect("json");
    f(&mut v);
    std::fs::write(&p, serde_json::to_vec_pretty(&v).expect("ser")).expect("write");
}

#[test]
fn a_synthetic_scene_loads_with_consistent_geometry() {
    let d = tempfile::tempdir().expect("tmp");
    let gt = small_scene("mug.ron", d.path(), 8, 96).expect("synthetic scene");
    let scene = load(d.path(), &LoadOptions::default()).expect("loads");
    assert_eq!(scene.len(), 8);
    assert_eq!(scene.header.ground_truth.as_ref().and_then(|g| g.mass_kg), Some(gt.mass_kg));
    assert!(scene.header.description.as_deref().is_some_and(|d| d.contains("mug")));
    // Cameras end up in the ±1 box of field space.
    let max =
        scene.header.views.iter().map(|v| scene.header.transform.world_to_field(v.camera.center()).abs().max_element()).fold(0.0, f64::max);
    assert!((max - 1.0).abs() < 1e-9);
    // Every ground-truth surface point seen from view 0 projects into the mask, at the depth the
    // depth map holds there.
    let cam = scene.header.views[0].camera;
    let mask = scene.mask(0).expect("mask");
    let depth = scene.depth(0).expect("depth").expect("has depth");
    let mut checked = 0;
    for p in &gt.points {
        let w = DVec3::from_array(p.position);
        let Some(uv) = cam.project(w) else { continue };
        if !cam.intrinsics.contains(uv) {
            continue;
        }
        let (x, y) = (uv.x as u32, uv.y as u32);
        let z = cam.world_to_cv(w).z;
        let observed = depth[(y * cam.intrinsics.width + x) as usize] as f64;
        if (observed - z).abs() < 2e-3 {
            assert_eq!(mask.get_pixel(x, y).0[0], 255, "a visible surface point lies outside the mask");
            checked += 1;
        }
    }
    assert!(checked > 20, "only {checked} points were visible in view 0");
    // Background pixels come back white, object pixels opaque.
    let img = scene.image(0).expect("image");
    assert_eq!(img.get_pixel(0, 0).0, [255, 255, 255, 255]);
}

#[test]
fn per_frame_intrinsics_mask_files_and_npy_depth_load() {
    let d = tempfile::tempdir().expect("tmp");
    small_scene("plastic_box.ron", d.path(), 3, 48).expect("synthetic scene");
    // A mask file for frame 0, a .npy depth for frame 1, and per-frame focal length for frame 2.
    let mask = image::GrayImage::from_fn(48, 48, |x, _| image::Luma([if x < 24 { 255 } else { 0 }]));
    mask.save(d.path().join("mask0.png")).expect("mask");
    std::fs::write(d.path().join("depth1.npy"), super::depth::write_npy_f32(&vec![1.5f32; 48 * 48], 48, 48)).expect("npy");
    edit_transforms(d.path(), |v| {
        v["frames"][0]["mask_path"] = "mask0.png".into();
        v["frames"][1]["depth_file_path"] = "depth1.npy".into();
        v["frames"][2]["fl_x"] = 99.0.into();
        v["frames"][2]["fl_y"] = 98.0.into();
    });
    let scene = load(d.path(), &LoadOptions::default()).expect("loads");
    assert_eq!(scene.header.views[0].mask, super::MaskSource::File);
    assert_eq!(scene.header.views[0].mask_area, 24 * 48);
    let depth1 = scene.depth(1).expect("decodes").expect("present");
    assert!((depth1[0] - 1.5 * scene.header.depth_scale as f32).abs() < 1e-9);
    assert_eq!(scene.header.views[2].camera.intrinsics.fx, 99.0);
    assert_eq!(scene.header.views[2].camera.intrinsics.fy, 98.0);
    assert_ne!(scene.header.views[1].camera.intrinsics.fx, 99.0);
}

fn broken(edit: impl FnOnce(&Path)) -> String {
    let d = tempfile::tempdir().expect("tmp");
    small_scene("plastic_box.ron", d.path(), 2, 32).expect("synthetic scene");
    edit(d.path());
    load(d.path(), &LoadOptions::default()).expect_err("must fail").to_string()
}

/// A JPEG of `rgb` with an EXIF APP1 segment whose only entry is the orientation tag.
fn jpeg_with_orientation(rgb: &image::RgbImage, orientation: u16) -> Vec<u8> {
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut jpeg).encode_image(rgb).expect("jpeg");
    let mut tiff = b"II*\0".to_vec();
    tiff.extend_from_slice(&8u32.to_le_bytes());
    tiff.extend_from_slice(&1u16.to_le_bytes());
    tiff.extend_from_slice(&0x0112u16.to_le_bytes());
    tiff.extend_from_slice(&3u16.to_le_bytes());
    tiff.extend_from_slice(&1u32.to_le_bytes());
    tiff.extend_from_slice(&orientation.to_le_bytes());
    tiff.extend_from_slice(&[0, 0, 0, 0, 0, 0]);
    let mut app1 = b"Exif\0\0".to_vec();
    app1.extend_from_slice(&tiff);
    let mut out = jpeg[..2].to_vec();
    out.extend_from_slice(&[0xFF, 0xE1]);
    out.extend_from_slice(&((app1.len() + 2) as u16).to_be_bytes());
    out.extend_from_slice(&app1);
    out.extend_from_slice(&jpeg[2..]);
    out
}

#[test]
fn unusual_scenes_fail_with_a_named_error_or_load_when_valid() {
    // Half an image, a zero or huge size, a number JSON cannot hold.
    let e = broken(|d| {
        let p = d.join("images/frame_00001.png");
        let b = std::fs::read(&p).expect("read");
        std::fs::write(&p, &b[..b.len() / 2]).expect("w");
    });
    assert!(e.contains("frame 1") && e.contains("is not a readable image"), "{e}");
    let e = broken(|d| {
        edit_transforms(d, |v| {
            v["w"] = 0.into();
            v["h"] = 0.into();
        })
    });
    assert!(e.contains("but the intrinsics say 0x0"), "{e}");
    let e = broken(|d| edit_transforms(d, |v| v["w"] = 1_000_000_000u64.into()));
    assert!(e.contains("but the intrinsics say 1000000000x32"), "{e}");
    let e = broken(|d| {
        edit_transforms(d, |v| v["frames"][0]["transform_matrix"][0][3] = "HUGE".into());
        let text = std::fs::read_to_string(d.join("transforms.json")).expect("read");
        std::fs::write(d.join("transforms.json"), text.replace("\"HUGE\"", "1e999")).expect("w");
    });
    assert!(e.contains("transforms.json"), "{e}");
    // A depth map of another aspect ratio.
    let e = broken(|d| {
        let depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(32, 24, image::Luma([1000]));
        depth.save(d.join("depth/frame_00000.png")).expect("save");
    });
    assert!(e.contains("depth") && e.contains("32x24"), "{e}");
    // A phone's portrait JPEG (EXIF orientation 6), named with its tag.
    let e = broken(|d| {
        let rgb = image::open(d.join("images/frame_00000.png")).expect("open").to_rgb8();
        std::fs::write(d.join("images/frame_00000.jpg"), jpeg_with_orientation(&rgb, 6)).expect("w");
        edit_transforms(d, |v| v["frames"][0]["file_path"] = "images/frame_00000.jpg".into());
    });
    assert!(e.contains("images/frame_00000.jpg") && e.contains("EXIF orientation"), "{e}");
    // Orientation 1 is upright: it loads.
    let d = tempfile::tempdir().expect("tmp");
    small_scene("plastic_box.ron", d.path(), 2, 32).expect("synthetic scene");
    let rgb = image::open(d.path().join("images/frame_00000.png")).expect("open").to_rgb8();
    std::fs::write(d.path().join("images/frame_00000.jpg"), jpeg_with_orientation(&rgb, 1)).expect("w");
    edit_transforms(d.path(), |v| v["frames"][0]["file_path"] = "images/frame_00000.jpg".into());
    load(d.path(), &LoadOptions::default()).expect("an upright JPEG loads");
    // 16-bit and grey images are valid.
    for (name, convert) in [("16-bit", true), ("grey", false)] {
        let d = tempfile::tempdir().expect("tmp");
        small_scene("plastic_box.ron", d.path(), 2, 32).expect("synthetic scene");
        for i in 0..2 {
            let p = d.path().join(format!("images/frame_{i:05}.png"));
            let img = image::open(&p).expect("open");
            let out =
                if convert { image::DynamicImage::ImageRgb16(img.to_rgb16()) } else { image::DynamicImage::ImageLuma8(img.to_luma8()) };
            out.save(&p).expect("save");
        }
        load(d.path(), &LoadOptions::default()).unwrap_or_else(|e| panic!("{name} images must load: {e}"));
    }
}

#[test]
fn broken_scenes_fail_naming_the_file_and_the_problem() {
    let e = broken(|d| std::fs::remove_file(d.join("images/frame_00001.png")).expect("rm"));
    assert!(e.contains("frame 1 (images/frame_00001.png)") && e.contains("cannot be opened"), "{e}");
    let e = broken(|d| std::fs::write(d.join("images/frame_00000.png"), b"not a png").expect("w"));
    assert!(e.contains("is not a readable image"), "{e}");
    let e = broken(|d| edit_transforms(d, |v| v["w"] = 64.into()));
    assert!(e.contains("is 32x32 but the intrinsics say 64x32"), "{e}");
    let e = broken(|d| edit_transforms(d, |v| v["frames"][0]["transform_matrix"][0][0] = 2.0.into()));
    assert!(e.contains("not a rigid camera-to-world pose"), "{e}");
    let e = broken(|d| edit_transforms(d, |v| v["frames"][0]["transform_matrix"][1] = serde_json::json!([0.0, 1.0, 0.0, "x"])));
    assert!(e.contains("is not a number"), "{e}");
    let e = broken(|d| {
        std::fs::copy(d.join("images/frame_00000.png"), d.join("../escaped.png")).expect("copy");
        edit_transforms(d, |v| v["frames"][0]["file_path"] = "../escaped.png".into());
    });
    assert!(e.contains("escapes the scene directory"), "{e}");
    let e = broken(|d| {
        image::GrayImage::new(32, 32).save(d.join("empty_mask.png")).expect("mask");
        edit_transforms(d, |v| v["frames"][1]["mask_path"] = "empty_mask.png".into());
    });
    assert!(e.contains("is empty"), "{e}");
    let e = broken(|d| edit_transforms(d, |v| v["camera_model"] = "OPENCV_FISHEYE".into()));
    assert!(e.contains("`OPENCV_FISHEYE` is not supported"), "{e}");
    let e = broken(|d| std::fs::write(d.join("transforms.json"), b"{ nope").expect("w"));
    assert!(e.contains("transforms.json: not valid JSON"), "{e}");
    let e = broken(|d| edit_transforms(d, |v| v["frames"][0]["depth_file_path"] = "images/frame_00000.png".into()));
    assert!(e.contains("must be 16-bit greyscale"), "{e}");
    // A header claiming 10^10 pixels over a few bytes (issue 28, part 9): refused before decoding.
    let e = broken(|d| std::fs::write(d.join("images/frame_00000.png"), crate::decode::tests::lying_png(100_000, 100_000)).expect("w"));
    assert!(e.contains("images/frame_00000.png") && e.contains("100000 x 100000 pixels") && e.contains("decode budget"), "{e}");
}

#[test]
fn abo_layout_scenes_get_their_ground_truth_mass() {
    let d = tempfile::tempdir().expect("tmp");
    let scene_dir = d.path().join("scenes/B0TEST_US");
    std::fs::create_dir_all(&scene_dir).expect("mkdir");
    small_scene("plastic_box.ron", &scene_dir, 2, 32).expect("synthetic scene");
    std::fs::remove_file(scene_dir.join("ground_truth.json")).expect("rm");
    std::fs::write(d.path().join("filtered_product_weights.json"), r#"{"B0TEST": 3.25}"#).expect("w");
    std::fs::write(scene_dir.join("metadata.json"), r#"{"item_name": "Storage box, red, 30 l"}"#).expect("w");
    let scene = load(&scene_dir, &LoadOptions::default()).expect("loads");
    assert_eq!(scene.header.description.as_deref(), Some("Storage box, red, 30 l"));
    let gt = scene.header.ground_truth.expect("ground truth");
    assert_eq!(gt.mass_kg, Some(3.25));
    assert_eq!(gt.source, "filtered_product_weights.json");
}

#[test]
fn simple_pinhole_and_opencv_intrinsics_are_read_as_their_models() {
    let d = tempfile::tempdir().expect("tmp");
    small_scene("plastic_box.ron", d.path(), 2, 32).expect("synthetic scene");
    edit_transforms(d.path(), |v| {
        v["camera_model"] = "SIMPLE_PINHOLE".into();
        v["fl_y"] = 999.0.into();
        v["k1"] = 0.3.into();
    });
    let s = load(d.path(), &LoadOptions::default()).expect("loads");
    let k = s.header.views[0].camera.intrinsics;
    assert_eq!(k.fy, k.fx, "SIMPLE_PINHOLE has one focal length");
    assert!(k.distortion.is_identity(), "pinhole models ignore distortion");
    edit_transforms(d.path(), |v| {
        v["camera_model"] = "OPENCV".into();
        v["p2"] = (-0.01).into();
    });
    let s = load(d.path(), &LoadOptions::default()).expect("loads");
    let k = s.header.views[0].camera.intrinsics;
    assert_eq!((k.fy, k.distortion.k1, k.distortion.p2), (999.0, 0.3, -0.01));
}

/// A capture whose poses are a quarter of metric size loads back metric with `scale: 4`.
#[test]
fn a_non_metric_capture_is_scaled_to_metres() {
    let d = tempfile::tempdir().expect("tmp");
    small_scene("mug.ron", d.path(), 3, 32).expect("synthetic scene");
    let metric = load(d.path(), &LoadOptions::default()).expect("loads");
    edit_transforms(d.path(), |v| {
        let f = v["depth_unit_scale_factor"].as_f64().expect("factor");
        v["depth_unit_scale_factor"] = serde_json::json!(f / 4.0);
        for frame in v["frames"].as_array_mut().expect("frames") {
            for row in frame["transform_matrix"].as_array_mut().expect("matrix").iter_mut().take(3) {
                row[3] = serde_json::json!(row[3].as_f64().expect("t") / 4.0);
            }
        }
    });
    let small = load(d.path(), &LoadOptions::default()).expect("loads");
    let scaled = load(d.path(), &LoadOptions { scale: Some(4.0), ..Default::default() }).expect("loads");
    let c = |s: &super::Scene| s.header.views[1].camera.center();
    assert!((c(&small) * 4.0 - c(&metric)).length() < 1e-9);
    assert!((c(&scaled) - c(&metric)).length() < 1e-9, "{} vs {}", c(&scaled), c(&metric));
    let (a, b) = (scaled.depth(1).expect("depth").expect("has depth"), metric.depth(1).expect("depth").expect("has depth"));
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-6 * y.abs().max(1.0)));
    // The per-point truth is scaled with the poses.
    let truth = |s: &super::Scene| s.header.ground_truth.as_ref().expect("truth").points[0].position;
    let (ts, tm) = (truth(&scaled), truth(&metric));
    assert!((0..3).all(|i| (ts[i] - 4.0 * tm[i]).abs() < 1e-9), "{ts:?} vs 4 x {tm:?}");
    assert!(load(d.path(), &LoadOptions { scale: Some(-1.0), ..Default::default() }).is_err());
}
