//! NeRF benchmarks (CPU backend): training throughput (rays/s, samples/s), the arithmetic rate
//! it achieves against this machine's measured peak, time to a target PSNR on the synthetic
//! table (30 views of 200x200, 3 held out), and the held-out PSNR, depth error and Chamfer
//! distance. `N2P_NERF_BUDGET_S` sets the training budget (default 150 s).

use std::hint::black_box;
use std::time::Instant;

use glam::DVec2;
use n2p_nerf::eval::{chamfer, score_view};
use n2p_nerf::net::FieldConfig;
use n2p_nerf::train::{TrainConfig, View, field_ray, train};
use n2p_scene::FieldTransform;
use n2p_scene::synth::{Object, SynthOptions, render_view};

/// Peak multiply-add rate of a vectorisable f32 loop on all cores (GFLOP/s, 2 FLOPs per MAC).
fn measured_peak() -> f64 {
    use rayon::prelude::*;
    let n = 1 << 12;
    let a: Vec<f32> = (0..n).map(|i| i as f32 * 1e-3).collect();
    let b: Vec<f32> = (0..n).map(|i| 1.0 - i as f32 * 1e-4).collect();
    let reps = 20_000;
    let t = Instant::now();
    let s: f32 = (0..rayon::current_num_threads())
        .into_par_iter()
        .map(|_| {
            let mut acc = [0.0f32; 16];
            for _ in 0..reps {
                for (ca, cb) in a.chunks_exact(16).zip(b.chunks_exact(16)) {
                    for k in 0..16 {
                        acc[k] += ca[k] * cb[k];
                    }
                }
            }
            acc.iter().sum::<f32>()
        })
        .sum();
    black_box(s);
    (rayon::current_num_threads() * reps * n) as f64 * 2.0 / t.elapsed().as_secs_f64() / 1e9
}

/// Rays/s and samples/s of each backend on the same small configuration and rays.
fn backend_comparison(views: &[View], transform: FieldTransform) {
    let fc = FieldConfig { levels: 8, features: 2, log2_table: 14, base_res: 8, max_res: 256, hidden: 32, geo_features: 7 };
    let cfg = TrainConfig {
        steps: 8,
        rays_per_step: 1024,
        samples_per_diagonal: 128,
        max_samples: 128,
        occupancy_warmup: 1000,
        ..Default::default()
    };
    let t = Instant::now();
    let (_, h) = train(views, transform, &fc, &cfg, |_| true);
    let cpu_s = t.elapsed().as_secs_f64();
    let samples: usize = h.iter().map(|s| s.samples).sum();
    println!("backend comparison (8 steps of 1024 rays, 8-level field, 32-wide MLPs):");
    println!("  cpu: {:.0} rays/s, {:.0} samples/s", (8 * 1024) as f64 / cpu_s, samples as f64 / cpu_s);
    match n2p_nerf_gpu::Gpu::new(true) {
        Ok(g) => {
            let t = Instant::now();
            match n2p_nerf::gpu::train_gpu(&g, views, transform, &fc, &cfg, |_| true) {
                Ok((_, h)) => {
                    let s = t.elapsed().as_secs_f64();
                    let samples: usize = h.iter().map(|x| x.samples).sum();
                    println!(
                        "  gpu on {} ({:?}): {:.0} rays/s, {:.0} samples/s ({:.2}x the CPU backend)",
                        g.info.name,
                        g.info.device_type,
                        (8 * 1024) as f64 / s,
                        samples as f64 / s,
                        cpu_s / s
                    );
                }
                Err(e) => println!("  gpu: training failed: {e}"),
            }
        }
        Err(e) => println!("  gpu: not available ({e})"),
    }
}

fn main() {
    let budget: f64 = std::env::var("N2P_NERF_BUDGET_S").ok().and_then(|v| v.parse().ok()).unwrap_or(150.0);
    println!("n2p NeRF benchmarks ({} CPU threads)", rayon::current_num_threads());
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/table.ron");
    let obj = Object::load(&path).expect("table");
    let opts = SynthOptions { views: 30, width: 200, height: 200, ..Default::default() };
    let mut train_views = Vec::new();
    let mut held = Vec::new();
    for (i, cam) in obj.rig(&opts).into_iter().enumerate() {
        let r = render_view(&obj, cam, 0);
        let rgba =
            r.rgba.pixels().map(|p| [p.0[0] as f32 / 255.0, p.0[1] as f32 / 255.0, p.0[2] as f32 / 255.0, p.0[3] as f32 / 255.0]).collect();
        let v = View { camera: cam, rgba };
        if i % 10 == 5 { held.push((v, r.depth_z)) } else { train_views.push(v) }
    }
    let transform = FieldTransform::from_poses(&train_views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    backend_comparison(&train_views, transform);
    let field_cfg = FieldConfig { levels: 12, features: 2, log2_table: 17, base_res: 16, max_res: 1024, hidden: 32, geo_features: 7 };
    let cfg = TrainConfig {
        steps: 1_000_000,
        rays_per_step: 2048,
        samples_per_diagonal: 384,
        max_samples: 384,
        target_psnr: Some(28.0),
        ..Default::default()
    };
    let started = Instant::now();
    let mut last_print = Instant::now();
    let mut samples = 0usize;
    let mut rays = 0usize;
    let mut reached: Option<(f64, usize)> = None;
    let (field, history) = train(&train_views, transform, &field_cfg, &cfg, |s| {
        samples += s.samples;
        rays += cfg.rays_per_step;
        if last_print.elapsed().as_secs_f64() > 15.0 {
            println!(
                "  step {:>5}: loss {:.5}, PSNR {:.2} dB, {:.0} samples/ray, {:.1}% cells occupied",
                s.step,
                s.loss,
                s.psnr,
                s.samples as f64 / cfg.rays_per_step as f64,
                s.occupied * 100.0
            );
            last_print = Instant::now();
        }
        if reached.is_none() && s.psnr >= 25.0 {
            reached = Some((started.elapsed().as_secs_f64(), s.step));
        }
        started.elapsed().as_secs_f64() < budget
    });
    let secs = started.elapsed().as_secs_f64();
    let layout = &field.layout;
    // Forward MACs per sample; the backward pass costs about twice the forward.
    let flops_per_sample = layout.forward_macs() as f64 * 2.0 * 3.0;
    let achieved = flops_per_sample * samples as f64 / secs / 1e9;
    let peak = measured_peak();
    println!("training: {} steps in {secs:.1} s: {:.0} rays/s, {:.0} samples/s", history.len(), rays as f64 / secs, samples as f64 / secs);
    println!(
        "arithmetic: ~{:.0} FLOPs per sample (forward + backward) -> {achieved:.2} GFLOP/s against a measured peak of {peak:.1} GFLOP/s ({:.0}% of peak)",
        flops_per_sample,
        achieved / peak * 100.0
    );
    match reached {
        Some((t, step)) => println!("time to 25 dB training PSNR: {t:.1} s (step {step})"),
        None => println!("training PSNR did not reach 25 dB within {budget:.0} s"),
    }
    let (lo, hi) = obj.bounds();
    let size = (hi - lo).length() as f32;
    let mut truth_pts = Vec::new();
    let mut pred_pts = Vec::new();
    for (i, (v, z)) in held.iter().enumerate() {
        let s = score_view(&field, v, z);
        println!(
            "held-out view {i}: PSNR {:.2} dB; median depth error {:.4} m = {:.2}% of the object's size ({} pixels)",
            s.psnr,
            s.depth_median_abs_error,
            s.depth_median_abs_error / size * 100.0,
            s.depth_pixels
        );
        // Points from the field's median depth and from the true depth, for the Chamfer distance.
        let (_, opacity, depth) = n2p_nerf::train::render_view(&field, &v.camera, [1.0; 3]);
        let w = v.camera.intrinsics.width as usize;
        for k in 0..depth.len() {
            let uv = DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
            let (o, d) = v.camera.ray(uv);
            if opacity[k] > 0.5 && depth[k] > 0.0 {
                let p = o + d * depth[k] as f64;
                pred_pts.push([p.x as f32, p.y as f32, p.z as f32]);
            }
            if z[k] > 0.0 {
                let dist = z[k] as f64 * v.camera.intrinsics.unproject_cv(uv).length();
                let p = o + d * dist;
                truth_pts.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
        let _ = field_ray;
    }
    let ch = chamfer(&pred_pts, &truth_pts);
    println!(
        "Chamfer distance of held-out median-depth points to the true surface: {ch:.4} m ({:.2}% of the object's size)",
        ch / size * 100.0
    );
}
