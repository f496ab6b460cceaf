use std::path::{Path, PathBuf};

use glam::{DMat4, DVec2, DVec3, DVec4};

use super::*;
use crate::Intrinsics;
use crate::nerfstudio::{LoadOptions, load};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/capture").join(name)
}

/// A 4x4 matrix from its rows, as transforms.json writes them.
fn rows(r: [[f64; 4]; 3]) -> DMat4 {
    DMat4::from_cols(
        DVec4::new(r[0][0], r[1][0], r[2][0], 0.0),
        DVec4::new(r[0][1], r[1][1], r[2][1], 0.0),
        DVec4::new(r[0][2], r[1][2], r[2][2], 0.0),
        DVec4::new(r[0][3], r[1][3], r[2][3], 1.0),
    )
}

fn close(a: &DMat4, b: &DMat4, tol: f64) -> bool {
    a.to_cols_array().iter().zip(b.to_cols_array()).all(|(x, y)| (x - y).abs() <= tol)
}

fn imported(kind: CaptureKind, name: &str, opts: &ImportOptions) -> (tempfile::TempDir, ImportSummary, crate::Scene) {
    let d = tempfile::tempdir().expect("tmp");
    let out = d.path().join("scene");
    let summary = import(kind, &fixture(name), &out, opts).unwrap_or_else(|e| panic!("importing {name}: {e}"));
    let scene = load(&out, &LoadOptions::default()).expect("the imported scene loads");
    (d, summary, scene)
}

#[test]
fn a_colmap_model_in_text_and_in_binary_gives_the_cameras_its_documentation_defines() {
    for name in ["colmap-text", "colmap-bin"] {
        let (_d, summary, scene) = imported(CaptureKind::Colmap, name, &ImportOptions::default());
        assert_eq!(summary.views, 2, "{name}");
        let v = &scene.header.views;
        assert_eq!((v[0].name.as_str(), v[1].name.as_str()), ("images/a.png", "images/sub/b.png"));
        // Image 1: R = I, t = (0, 0, 2): the centre is -Rᵀt = (0, 0, -2), OpenGL axes flip y and z.
        let want0 = rows([[1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -2.0]]);
        // Image 2: 90 degrees about y, t = (0.5, -0.25, 3): centre (3, 0.25, -0.5).
        let want1 = rows([[0.0, 0.0, 1.0, 3.0], [0.0, -1.0, 0.0, 0.25], [1.0, 0.0, 0.0, -0.5]]);
        assert!(close(&v[0].camera.camera_to_world, &want0, 1e-12), "{name}: {:?}", v[0].camera.camera_to_world);
        assert!(close(&v[1].camera.camera_to_world, &want1, 1e-12), "{name}: {:?}", v[1].camera.camera_to_world);
        let k0 = v[0].camera.intrinsics;
        assert_eq!((k0.fx, k0.fy, k0.cx, k0.cy, k0.width, k0.height), (10.0, 11.0, 4.0, 3.0, 8, 6));
        let k1 = v[1].camera.intrinsics;
        assert_eq!((k1.fx, k1.fy, k1.cx, k1.cy, k1.distortion.k1), (9.0, 9.0, 4.5, 3.5, 0.01));
        // COLMAP's own projection of the world origin, x_cam = R·0 + t = t, through SIMPLE_RADIAL:
        // u = f·x'(1 + k r²) + cx with x' = tx / tz.
        let (x, y) = (0.5 / 3.0, -0.25 / 3.0);
        let radial = 1.0 + 0.01 * (x * x + y * y);
        let colmap_uv = DVec2::new(9.0 * x * radial + 4.5, 9.0 * y * radial + 3.5);
        let uv = v[1].camera.project(DVec3::ZERO).expect("in front");
        assert!((uv - colmap_uv).length() < 1e-12, "{name}: n2p {uv} against COLMAP {colmap_uv}");
        assert!((v[0].camera.project(DVec3::ZERO).expect("in front") - DVec2::new(4.0, 3.0)).length() < 1e-12);
    }
    // COLMAP 3.12's rigs file is named as ignored (it is only in the text fixture).
    let (_d, summary, _) = imported(CaptureKind::Colmap, "colmap-text", &ImportOptions::default());
    assert!(summary.notes.iter().any(|n| n.contains("rigs.txt") && n.contains("ignored")), "{:?}", summary.notes);
}

#[test]
fn colmap_models_n2p_cannot_use_are_refused_by_name() {
    let d = tempfile::tempdir().expect("tmp");
    let src = d.path().join("project");
    let model = src.join("sparse/0");
    std::fs::create_dir_all(&model).expect("mkdir");
    std::fs::create_dir_all(src.join("images")).expect("mkdir");
    std::fs::copy(fixture("colmap-text/images/a.png"), src.join("images/a.png")).expect("copy");
    let write = |cameras: &str, images: &str| {
        std::fs::write(model.join("cameras.txt"), cameras).expect("w");
        std::fs::write(model.join("images.txt"), images).expect("w");
    };
    let one_image = "1 1 0 0 0 0 0 2 1 a.png\n\n";
    let err =
        |kind| import(CaptureKind::Colmap, &src, &d.path().join(format!("out-{kind}")), &ImportOptions::default()).unwrap_err().to_string();
    write("1 OPENCV_FISHEYE 8 6 10 10 4 3 0.1 0 0 0\n", one_image);
    let e = err("fisheye");
    assert!(e.contains("OPENCV_FISHEYE is not supported") && e.contains("image_undistorter"), "{e}");
    write("1 PINHOLE 8 6 10 10 4\n", one_image);
    assert!(err("short").contains("PINHOLE has 4 parameters, this line 3"));
    write("1 PINHOLE 8 6 10 10 4 3\n", "1 1 0 0 0 0 0 2 9 a.png\n\n");
    assert!(err("camera").contains("its camera 9 is not in cameras"));
    write("1 PINHOLE 8 6 10 10 4 3\n", "1 1 0 0 0 0 0 2 1 ../a.png\n\n");
    assert!(err("escape").contains("leaves the image folder"));
    write("1 PINHOLE 8 6 10 10 4 3\n", "1 1 0 0 0 0 0 2 1 missing.png\n\n");
    assert!(err("missing").contains("missing.png does not exist"));
    // Nothing half-written is left by any failure.
    let left: Vec<String> =
        std::fs::read_dir(d.path()).expect("ls").map(|e| e.expect("entry").file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(left, vec!["project".to_string()], "failed imports left {left:?}");
    // A damaged binary count is an error, not a huge allocation.
    std::fs::write(model.join("cameras.bin"), u64::MAX.to_le_bytes()).expect("w");
    std::fs::write(model.join("images.bin"), 0u64.to_le_bytes()).expect("w");
    assert!(err("bin").contains("says it holds"), "{}", err("bin2"));
}

#[test]
fn exporting_a_scene_to_colmap_and_importing_it_back_gives_the_same_cameras() {
    let d = tempfile::tempdir().expect("tmp");
    let scene_dir = d.path().join("mug");
    crate::testing::small_scene("mug.ron", &scene_dir, 6, 32).expect("synthetic scene");
    // View 0 with a mask file (the others keep their alpha): it travels as COLMAP's masks/.
    let alpha = load(&scene_dir, &LoadOptions::default()).expect("loads").mask(0).expect("mask");
    alpha.save(scene_dir.join("mask0.png")).expect("save");
    let tf = scene_dir.join("transforms.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&tf).expect("read")).expect("json");
    v["frames"][0]["mask_path"] = "mask0.png".into();
    std::fs::write(&tf, serde_json::to_vec(&v).expect("json")).expect("write");
    let original = load(&scene_dir, &LoadOptions::default()).expect("loads");
    let colmap_dir = d.path().join("mug-colmap");
    assert_eq!(colmap::export(&scene_dir, &colmap_dir).expect("export"), 6);
    assert!(colmap_dir.join("sparse/0/cameras.txt").is_file() && colmap_dir.join("images/frame_00000.png").is_file());
    let back_dir = d.path().join("mug-back");
    import(CaptureKind::Colmap, &colmap_dir, &back_dir, &ImportOptions::default()).expect("import");
    let back = load(&back_dir, &LoadOptions::default()).expect("loads");
    assert_eq!(back.len(), original.len());
    for (a, b) in original.header.views.iter().zip(&back.header.views) {
        assert!(close(&a.camera.camera_to_world, &b.camera.camera_to_world, 1e-9), "{}: {:?} vs {:?}", a.name, a.camera, b.camera);
        let (ka, kb) = (a.camera.intrinsics, b.camera.intrinsics);
        for (x, y) in [(ka.fx, kb.fx), (ka.fy, kb.fy), (ka.cx, kb.cx), (ka.cy, kb.cy)] {
            assert!((x - y).abs() <= 1e-9, "{}: {ka:?} vs {kb:?}", a.name);
        }
        assert_eq!((ka.width, ka.height, ka.distortion), (kb.width, kb.height, kb.distortion));
    }
    // The images are the same bytes, and the mask file the same mask.
    assert_eq!(original.images, back.images);
    assert_eq!(back.header.views[0].mask, crate::MaskSource::File);
    assert_eq!(back.mask(0).expect("mask"), original.mask(0).expect("mask"));
    // Distortion survives too: an OPENCV camera through the text model.
    let k = Intrinsics {
        fx: 500.0,
        fy: 480.0,
        cx: 320.5,
        cy: 240.25,
        width: 640,
        height: 480,
        distortion: crate::Distortion { k1: -0.1, k2: 0.02, p1: 0.001, p2: -0.002, k3: 0.003, k4: 0.0 },
    };
    let cam = colmap::colmap_camera(&k).expect("FULL_OPENCV holds k3");
    assert_eq!(colmap::intrinsics(&cam), Ok(k));
    // Poses of every orientation: the quaternion path is exact to rounding.
    for (axis, angle) in
        [(DVec3::X, 3.1), (DVec3::new(1.0, 2.0, -0.5).normalize(), -2.9), (DVec3::Z, 0.0), (DVec3::Y, std::f64::consts::PI)]
    {
        let c2w = DMat4::from_rotation_translation(glam::DQuat::from_axis_angle(axis, angle), DVec3::new(0.3, -1.2, 2.5));
        let (qvec, tvec) = colmap::world_to_camera(&c2w);
        let back = colmap::camera_to_world(&colmap::ColmapImage { qvec, tvec, camera_id: 1, name: "x".into() }).expect("pose");
        assert!(close(&c2w, &back, 1e-12), "{axis} {angle}: {c2w:?} vs {back:?}");
    }
}

#[test]
fn a_record3d_export_gives_arkit_poses_per_frame_intrinsics_and_metric_lidar_depth() {
    let (_d, summary, scene) = imported(CaptureKind::Record3d, "record3d", &ImportOptions::default());
    assert_eq!((summary.views, summary.with_depth), (2, 2));
    let v = &scene.header.views;
    assert!(close(&v[0].camera.camera_to_world, &rows([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 2.0]]), 1e-12));
    // Turned 90 degrees about y at (2, 0, 0): the camera looks down -x, at the origin.
    assert!(close(&v[1].camera.camera_to_world, &rows([[0.0, 0.0, 1.0, 2.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0]]), 1e-12));
    for view in v {
        let uv = view.camera.project(DVec3::ZERO).expect("the origin is in front");
        let k = view.camera.intrinsics;
        assert!((uv - DVec2::new(k.cx, k.cy)).length() < 1e-9, "{}: {uv}", view.name);
    }
    let k1 = v[1].camera.intrinsics;
    assert_eq!((k1.fx, k1.fy, k1.cx, k1.cy, k1.width, k1.height), (10.5, 10.5, 4.1, 2.9, 8, 6));
    // 4x3 depth read at 8x6 (nearest): 2 m everywhere but the unmeasured corner.
    for i in 0..2 {
        let depth = scene.depth(i).expect("decodes").expect("has depth");
        assert_eq!(depth.len(), 48);
        assert_eq!(depth.iter().filter(|&&d| d == 0.0).count(), 4, "the corner pixel covers 2x2 image pixels");
        assert!(depth.iter().all(|&d| d == 0.0 || (d - 2.0).abs() < 1e-6));
    }
}

#[test]
fn a_polycam_export_gives_its_cameras_and_drops_low_confidence_depth() {
    for (min, kept_rows) in [(0u8, 3usize), (1, 2), (2, 1)] {
        let opts = ImportOptions { min_confidence: min, description: Some("a red mug".into()), ..Default::default() };
        let (_d, summary, scene) = imported(CaptureKind::Polycam, "polycam", &opts);
        assert_eq!((summary.views, summary.with_depth), (2, 2));
        let v = &scene.header.views;
        // nerfstudio's world axes: rows t_2*, t_0*, t_1*.
        assert!(close(&v[1].camera.camera_to_world, &rows([[0.0, 0.0, 1.0, 3.0], [1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.2]]), 1e-12));
        let depth = scene.depth(0).expect("decodes").expect("has depth");
        // Each confidence row covers two image rows of 8 pixels.
        assert_eq!(depth.iter().filter(|&&d| (d - 1.5).abs() < 1e-6).count(), kept_rows * 16, "min confidence {min}");
        assert_eq!(depth.iter().filter(|&&d| d == 0.0).count(), (3 - kept_rows) * 16);
        assert_eq!(scene.header.description.as_deref(), Some("a red mug"));
    }
}

#[test]
fn an_import_into_a_folder_that_holds_files_writes_nothing() {
    let d = tempfile::tempdir().expect("tmp");
    std::fs::write(d.path().join("keep.txt"), "mine").expect("w");
    let e = import(CaptureKind::Record3d, &fixture("record3d"), d.path(), &ImportOptions::default()).unwrap_err();
    assert!(e.to_string().contains("is not empty"), "{e}");
    assert_eq!(std::fs::read_dir(d.path()).expect("ls").count(), 1);
}
