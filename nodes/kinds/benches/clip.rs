//! CLIP fusion, regression and integration throughput (`cargo bench -p n2p-kinds --bench clip`).
//!
//! Fusion runs a full-size random-weight ViT-B/16 (`scripts/make_clip_onnx.py --config vit-b-16`;
//! its speed does not depend on the weights) over a synthetic scene twice, in the same run: n2p's
//! `fuse_view` (visible pairs only, full batches) and `scripts/fuse_reference.py`, the reference
//! code's loop (fixed-size point chunks per view, invisible slots encoded too), on the same model,
//! thread count, points and visibility. Needs `source scripts/setup.sh`.

use std::path::PathBuf;
use std::time::Instant;

use n2p_clip::fuse::{Accumulator, FuseParams, fuse_view, visible};
use n2p_clip::runtime::{ClipModel, ExecutionProvider};
use n2p_clip::tokenizer::Tokenizer;
use n2p_kinds::artifacts::MaterialDict;
use n2p_kinds::artifacts::{PropertyField, Space};
use n2p_kinds::fuse_clip::ImageTower;
use n2p_kinds::integrate::cuboid_mass;
use n2p_kinds::regress::regress;
use n2p_materials::Entry;
use n2p_scene::synth::{Object, SynthOptions, write_scene};

fn lcg(s: &mut u64) -> f32 {
    *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*s >> 40) as f32) / (1u64 << 24) as f32
}

fn env_path(name: &str) -> PathBuf {
    PathBuf::from(std::env::var_os(name).unwrap_or_else(|| panic!("{name} is not set: run `source scripts/setup.sh` first")))
}

fn main() {
    let threads = std::env::var("N2P_BENCH_THREADS").ok().and_then(|t| t.parse().ok()).unwrap_or(2usize);
    let assets = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/n2p-assets");
    let model_dir = assets.join("models/clip-random-vit-b-16");
    let python = env_path("N2P_PYTHON");
    if !model_dir.join("image.onnx").is_file() {
        println!("writing the full-size random ViT-B/16 to {} ...", model_dir.display());
        let ok = std::process::Command::new(&python)
            .args([concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/make_clip_onnx.py"), "--config", "vit-b-16", "--out"])
            .arg(&model_dir)
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "scripts/make_clip_onnx.py failed");
    }
    let tokenizer = Tokenizer::from_file(&env_path("N2P_CLIP_VOCAB")).expect("vocabulary");
    let model = ClipModel::load(
        "random ViT-B/16",
        &model_dir.join("image.onnx"),
        &model_dir.join("text.onnx"),
        tokenizer,
        ExecutionProvider::Cpu,
        threads,
    )
    .expect("loads");
    println!("n2p CLIP benchmarks ({threads} ONNX Runtime threads, full-size random-weight ViT-B/16, {}-d)", model.dim);

    // The scene: the mug, 6 views of 224 x 224, 64 surface points.
    let dir = tempfile::tempdir().expect("tmp");
    let obj = Object::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/mug.ron")).expect("mug");
    let gt = write_scene(
        &obj,
        dir.path(),
        &SynthOptions { views: 6, width: 224, height: 224, seed: 3, surface_points: 64, ..Default::default() },
        |_, _| {},
    )
    .expect("writes");
    let scene = n2p_scene::nerfstudio::load(dir.path(), &Default::default()).expect("loads");
    let points: Vec<[f32; 3]> = gt.points.iter().map(|p| p.position.map(|x| x as f32)).collect();
    let params = FuseParams { patch: 32, occlusion: scene.header.transform.length_to_world(0.01), batch: 16, dedup: false };

    // Distance maps from the scene's z-depth, and the images, before timing.
    let mut views = Vec::new();
    let cams = scene.cameras();
    for (i, cam) in cams.iter().enumerate() {
        let z = scene.depth(i).expect("depth").expect("has depth");
        let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
        let dist: Vec<f32> = (0..h * w)
            .map(|k| {
                let (x, y) = (k % w, k / w);
                let (_, d) = cam.ray(glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                (z[k as usize] as f64 / cam.world_to_cv(cam.center() + d).z) as f32
            })
            .collect();
        let img = image::DynamicImage::ImageRgba8(scene.image(i).expect("image")).to_rgb8();
        let path = dir.path().join(format!("bench_{i}.png"));
        img.save(&path).expect("png");
        views.push((cam, dist, img, path));
    }

    // n2p: visible pairs only, in full batches.
    let t = Instant::now();
    let mut acc = Accumulator::new(points.len(), model.dim);
    let mut patches = 0;
    let mut job_views = Vec::new();
    for (cam, dist, img, path) in &views {
        let seen = visible(&points, cam, dist, (cam.intrinsics.width, cam.intrinsics.height), &params);
        patches += fuse_view(img, &seen, &ImageTower(&model), &params, &mut acc, &|| false).expect("fuses");
        // The same decisions for the reference loop; pixels of points that do not project are parked at 0.
        let mut vis = vec![0u8; points.len()];
        seen.iter().for_each(|v| vis[v.point] = 1);
        let pixels: Vec<[i64; 2]> = points
            .iter()
            .map(|p| {
                cam.project(glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                    .map_or([0, 0], |uv| [uv.x.floor() as i64, uv.y.floor() as i64])
            })
            .collect();
        job_views.push(serde_json::json!({ "image": path, "pixels": pixels, "visible": vis }));
    }
    let ours = t.elapsed().as_secs_f64();
    let (seen, _) = acc.finish();

    let job = serde_json::json!({ "model": model_dir.join("image.onnx"), "threads": threads, "chunk": 16, "patch": params.patch, "views": job_views });
    let job_path = dir.path().join("job.json");
    std::fs::write(&job_path, serde_json::to_vec(&job).expect("json")).expect("job");
    let out = std::process::Command::new(&python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/fuse_reference.py"))
        .arg(&job_path)
        .output()
        .expect("runs python");
    assert!(out.status.success(), "fuse_reference.py failed: {}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("reference output");
    let (ref_s, ref_patches) = (r["seconds"].as_f64().expect("seconds"), r["patches"].as_u64().expect("patches"));
    assert_eq!(r["seen"].as_u64(), Some(seen.len() as u64), "both loops must see the same points");
    println!(
        "fuse_clip, {} points x {} views: n2p {patches} patches in {ours:.1} s = {:.2} patches/s ({:.2} points/s); reference loop {ref_patches} patches in {ref_s:.1} s = {:.2} patches/s",
        points.len(),
        views.len(),
        patches as f64 / ours,
        points.len() as f64 / ours,
        ref_patches as f64 / ref_s,
    );
    println!(
        "fuse_clip speed-up over the reference loop on the same scene: {:.2}x wall time ({:.2}x from encoding only visible slots, {:.2}x per patch)",
        ref_s / ours,
        ref_patches as f64 / patches as f64,
        (ref_s / ref_patches as f64) / (ours / patches as f64)
    );

    // Regression: 50 000 source points, 400 000 queries, K = 5, 512-d.
    let mut s = 7u64;
    let dim = 512;
    let n_src = 50_000;
    let mut vectors: Vec<f32> = (0..n_src * dim).map(|_| lcg(&mut s) - 0.5).collect();
    n2p_clip::runtime::normalize_rows(&mut vectors, dim);
    let positions: Vec<[f32; 3]> = (0..n_src).map(|_| [lcg(&mut s), lcg(&mut s), lcg(&mut s)]).collect();
    let source =
        n2p_kinds::artifacts::Features { model: "m".into(), dim, vectors, positions: Some((positions, Space::World)), names: None };
    let names: Vec<String> = ["oak", "steel", "glass", "ceramic", "polypropylene"].map(String::from).to_vec();
    let mut tv: Vec<f32> = (0..names.len() * dim).map(|_| lcg(&mut s) - 0.5).collect();
    n2p_clip::runtime::normalize_rows(&mut tv, dim);
    let texts = n2p_kinds::artifacts::Features { model: "m".into(), dim, vectors: tv, positions: None, names: Some(names.clone()) };
    let dict = MaterialDict {
        format: 1,
        property: "density".into(),
        unit: "kg/m^3".into(),
        temperature: 0.1,
        integrated: true,
        entries: names
            .iter()
            .enumerate()
            .map(|(i, n)| Entry { name: n.clone(), low: 500.0 * (i + 1) as f64, high: 600.0 * (i + 1) as f64 })
            .collect(),
        provider: "bench".into(),
        model: "bench".into(),
        replies: Vec::new(),
        structured: None,
    };
    let queries: Vec<[f32; 3]> = (0..400_000).map(|_| [lcg(&mut s), lcg(&mut s), lcg(&mut s)]).collect();
    let t = Instant::now();
    let field: PropertyField = regress(&source, &texts, &dict, &queries, 0.1).expect("regresses");
    let reg = t.elapsed().as_secs_f64();
    println!(
        "regress: {n_src} source points x 5 materials (512-d) and {} nearest-neighbour queries in {:.0} ms = {:.2} M query points/s",
        queries.len(),
        reg * 1e3,
        queries.len() as f64 / reg / 1e6
    );
    let thickness: Vec<(f64, f64)> = (0..5).map(|i| (0.002 * (i + 1) as f64, 0.003 * (i + 1) as f64)).collect();
    let t = Instant::now();
    let reps = 10;
    for _ in 0..reps {
        std::hint::black_box(cuboid_mass(&field, &thickness, 0.002));
    }
    let int = t.elapsed().as_secs_f64() / reps as f64;
    println!(
        "integrate (cuboid sums, without carving): {} points in {:.1} ms = {:.1} M points/s",
        queries.len(),
        int * 1e3,
        queries.len() as f64 / int / 1e6
    );
}
