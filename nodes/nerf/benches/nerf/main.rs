//! NeRF benchmarks. Prints, and writes as JSON to `$N2P_BENCH_JSON` when set:
//! - the machine's peak fused-multiply-add rate per instruction set, measured here;
//! - the dense layers' forward + backward rate on the SIMD kernels against that peak;
//! - per backend (the CPU backend, the CPU backend as it was before the batched trainer, the wgpu
//!   backend where an adapter exists): rays/s, samples/s, the FLOP rate against the peak, the
//!   share of a step spent on the host and waiting for the device, and the time to 25 dB
//!   training PSNR (mean of 10 steps) on the synthetic table, 30 views of 200x200, with the
//!   paper-sized field (16 levels, 2^19 entries, 64-wide MLPs) and `nerf_train`'s defaults;
//! - the PSNR, depth error and Chamfer distance of the CPU backend's field on 3 of its views.
//!
//! - photos alone of the planter on a wooden floor, the learned map behind every ray against the
//!   map above the ground only (`photos.rs`).
//!
//! `N2P_NERF_BUDGET_S` caps each backend's training (default 120 s); a backend that does not
//! reach 25 dB within it is reported as such, with a lower bound on the speed-up.
//! `N2P_NERF_PHOTOS_ONLY=1` runs the photos-alone comparison alone.

mod baseline;
mod photos;

use std::time::Instant;

use glam::DVec2;
use n2p_nerf::batch::{BackScratch, BatchNet, Tape};
use n2p_nerf::eval::{chamfer, score_view};
use n2p_nerf::net::{FieldConfig, Layout, Rng};
use n2p_nerf::simd::{Isa, peak_gflops};
use n2p_nerf::train::{Field, StepStats, TrainConfig, View, train};
use n2p_scene::FieldTransform;
use n2p_scene::synth::{Object, SynthOptions, render_view};
use serde_json::{Value, json};

const TARGET_DB: f32 = 25.0;

/// Forward + backward FLOPs of the dense layers for one sample: forward, weight gradient and
/// input gradient are one multiply-add per weight each.
fn dense_flops(l: &Layout) -> f64 {
    let macs: usize = [l.d1, l.d2, l.c1, l.c2, l.c3].iter().map(|d| d.inputs * d.outputs).sum();
    (macs * 3 * 2) as f64
}

/// FLOPs of one training sample, tables included (8 corners x features, forward and scatter).
fn sample_flops(l: &Layout) -> f64 {
    dense_flops(l) + (l.cfg.levels * 8 * l.cfg.features * 2 * 2) as f64
}

/// The dense layers alone on the kernels: one tile of training size per thread, encoded once,
/// then forward and backward repeatedly (as training runs them: the tile's state stays in cache).
fn mlp_rate(isa: Isa, layout: &Layout, params: &[f32]) -> f64 {
    const TILE: usize = n2p_nerf::train::TILE_SAMPLES;
    let mut r = Rng::new(1);
    let pos: Vec<[f32; 3]> = (0..TILE).map(|_| [r.f32(), r.f32(), r.f32()]).collect();
    let dirs: Vec<[f32; 3]> = (0..TILE).map(|_| [0.0, 0.0, 1.0]).collect();
    let d_sigma: Vec<f32> = (0..TILE).map(|_| r.f32() - 0.5).collect();
    let d_rgb: Vec<[f32; 3]> = (0..TILE).map(|_| [r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5]).collect();
    let net = BatchNet::new(layout, params, isa);
    let threads = rayon::current_num_threads();
    let reps = 200;
    let seconds: Vec<f64> = rayon::broadcast(|_| {
        let (mut tape, mut back) = (Tape::default(), BackScratch::default());
        let mut grads = vec![0.0f32; net.grad_len()];
        let mut d_enc = Vec::new();
        net.encode_into(params, &pos, &mut tape);
        net.forward_dense(&dirs, &mut tape);
        let started = Instant::now();
        for _ in 0..reps {
            net.forward_dense(&dirs, &mut tape);
            net.backward(&tape, &d_sigma, &d_rgb, &mut grads, &mut d_enc, &mut back);
        }
        std::hint::black_box(grads[0]);
        started.elapsed().as_secs_f64()
    });
    let slowest = seconds.iter().fold(0.0f64, |a, b| a.max(*b));
    (threads * reps * TILE) as f64 * dense_flops(layout) / slowest / 1e9
}

/// What one backend's run to the target gave.
struct Run {
    name: String,
    steps: usize,
    seconds: f64,
    reached: Option<(f64, usize)>,
    rays: usize,
    samples: usize,
    host: f64,
    device: f64,
    field: Option<Field>,
}

impl Run {
    fn json(&self, layout: &Layout, peak: f64) -> Value {
        let gflops = sample_flops(layout) * self.samples as f64 / self.seconds / 1e9;
        json!({
            "backend": self.name,
            "steps": self.steps,
            "seconds": self.seconds,
            "time_to_25db_s": self.reached.map(|r| r.0),
            "steps_to_25db": self.reached.map(|r| r.1),
            "rays_per_s": self.rays as f64 / self.seconds,
            "samples_per_s": self.samples as f64 / self.seconds,
            "gflops": gflops,
            "percent_of_peak": gflops / peak * 100.0,
            "host_share": self.host / (self.host + self.device).max(1e-9),
            "device_share": self.device / (self.host + self.device).max(1e-9),
        })
    }

    fn print(&self, layout: &Layout, peak: f64) {
        let j = self.json(layout, peak);
        let f = |k: &str| j[k].as_f64().unwrap_or(0.0);
        println!(
            "  {}: {} steps in {:.1} s: {:.0} rays/s, {:.0} samples/s, {:.1} GFLOP/s ({:.0}% of the CPU peak), {:.0}% of the step on the host, {:.0}% waiting for the device",
            self.name,
            self.steps,
            self.seconds,
            f("rays_per_s"),
            f("samples_per_s"),
            f("gflops"),
            f("percent_of_peak"),
            f("host_share") * 100.0,
            f("device_share") * 100.0
        );
        match self.reached {
            Some((t, s)) => println!("    time to {TARGET_DB} dB: {t:.2} s (step {s})"),
            None => println!("    did not reach {TARGET_DB} dB within {:.0} s", self.seconds),
        }
    }
}

/// Trains with `run` until the target or the budget, timing from the first step.
fn to_target(
    name: &str,
    budget: f64,
    rays_per_step: usize,
    run: impl FnOnce(&mut dyn FnMut(&StepStats) -> bool) -> Option<(Field, Vec<StepStats>)>,
) -> Option<Run> {
    let started = Instant::now();
    let mut last_print = Instant::now();
    let mut recent: Vec<f32> = Vec::new();
    let mut out =
        Run { name: name.into(), steps: 0, seconds: 0.0, reached: None, rays: 0, samples: 0, host: 0.0, device: 0.0, field: None };
    let mut on_step = |s: &StepStats| {
        out.steps += 1;
        out.rays += rays_per_step;
        out.samples += s.samples;
        out.host += s.host_seconds as f64;
        out.device += s.device_seconds as f64;
        recent.push(s.loss);
        if recent.len() > 10 {
            recent.remove(0);
        }
        let mean = recent.iter().sum::<f32>() / recent.len() as f32;
        if out.reached.is_none() && recent.len() == 10 && -10.0 * mean.log10() >= TARGET_DB {
            out.reached = Some((started.elapsed().as_secs_f64(), s.step));
        }
        if last_print.elapsed().as_secs_f64() > 15.0 {
            println!(
                "    {name} step {:>5}: PSNR {:.2} dB, {:.0} samples/ray, {:.1}% cells occupied",
                s.step,
                s.psnr,
                s.samples as f64 / rays_per_step as f64,
                s.occupied * 100.0
            );
            last_print = Instant::now();
        }
        started.elapsed().as_secs_f64() < budget
    };
    let (field, _) = run(&mut on_step)?;
    out.seconds = started.elapsed().as_secs_f64();
    out.field = Some(field);
    Some(out)
}

/// The table, its 30 training views, three of them with their true depth, and the field transform.
type TableViews = (Object, Vec<View>, Vec<(View, Vec<f32>)>, FieldTransform);

fn table_views() -> TableViews {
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
        // Every view trains (the target is stated on 30 views); three are also scored.
        if i % 10 == 5 {
            held.push((View { camera: v.camera, rgba: v.rgba.clone() }, r.depth_z));
        }
        train_views.push(v);
    }
    let transform = FieldTransform::from_poses(&train_views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    (obj, train_views, held, transform)
}

fn quality(obj: &Object, field: &Field, held: &[(View, Vec<f32>)]) -> Value {
    let (lo, hi) = obj.bounds();
    let size = (hi - lo).length() as f32;
    let mut truth_pts = Vec::new();
    let mut pred_pts = Vec::new();
    let mut views = Vec::new();
    for (i, (v, z)) in held.iter().enumerate() {
        let s = score_view(field, v, z);
        println!(
            "  view {i}: PSNR {:.2} dB; median depth error {:.4} m = {:.2}% of the object's size ({} pixels)",
            s.psnr,
            s.depth_median_abs_error,
            s.depth_median_abs_error / size * 100.0,
            s.depth_pixels
        );
        views.push(json!({"psnr": s.psnr, "depth_error_m": s.depth_median_abs_error}));
        let (_, opacity, depth) = n2p_nerf::train::render_view(field, &v.camera, [1.0; 3]);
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
    }
    let ch = chamfer(&pred_pts, &truth_pts);
    println!("  Chamfer distance of median-depth points to the true surface: {ch:.4} m ({:.2}% of the object's size)", ch / size * 100.0);
    json!({"views": views, "chamfer_m": ch})
}

fn main() {
    if std::env::var("N2P_NERF_PHOTOS_ONLY").is_ok() {
        let report = json!({ "photos_alone": photos::photos_on_a_floor() });
        if let Ok(path) = std::env::var("N2P_BENCH_JSON") {
            if let Err(e) = std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap_or_default()) {
                eprintln!("could not write {path}: {e}");
            }
        }
        return;
    }
    let budget: f64 = std::env::var("N2P_NERF_BUDGET_S").ok().and_then(|v| v.parse().ok()).unwrap_or(120.0);
    let threads = rayon::current_num_threads();
    println!("n2p NeRF benchmarks ({threads} CPU threads)");
    let field_cfg = FieldConfig::default();
    let layout = Layout::new(&field_cfg);
    let params = layout.init(0);
    let isa = Isa::detect();
    let mut peaks = serde_json::Map::new();
    let mut mlp = serde_json::Map::new();
    for candidate in Isa::available().into_iter().filter(|i| *i != Isa::Portable) {
        // The machine's clock moves under load, from second to second: each of five rounds
        // probes the peak right before measuring the rate, and the share is the median of the
        // rounds' shares (the peak and rate printed are that round's).
        let mut rounds: Vec<(f64, f64)> = (0..5)
            .map(|_| {
                let peak = peak_gflops(candidate);
                (peak, mlp_rate(candidate, &layout, &params))
            })
            .collect();
        rounds.sort_by(|a, b| (a.1 / a.0).total_cmp(&(b.1 / b.0)));
        let (peak, rate) = rounds[2];
        println!(
            "{}: measured peak {peak:.1} GFLOP/s; dense layers forward + backward {rate:.1} GFLOP/s = {:.0}% of that peak",
            candidate.name(),
            rate / peak * 100.0
        );
        peaks.insert(candidate.name().into(), json!(peak));
        mlp.insert(candidate.name().into(), json!({"gflops": rate, "percent_of_peak": rate / peak * 100.0}));
    }
    // The portable path has no fused multiply-add to take a peak of; it is measured against
    // the machine's widest.
    let peak = peaks.get(isa.name()).or_else(|| peaks.values().next()).and_then(Value::as_f64).unwrap_or(f64::NAN);
    println!("the CPU backend runs on {} (peak {peak:.1} GFLOP/s)", isa.name());

    let (obj, views, held, transform) = table_views();
    let cfg = TrainConfig { target_psnr: Some(TARGET_DB), ..Default::default() };
    println!(
        "training the paper-sized field ({} levels, 2^{} entries, {}-wide) on the table (30 views of 200x200) to {TARGET_DB} dB, {} rays per step, at most {budget:.0} s each:",
        field_cfg.levels, field_cfg.log2_table, field_cfg.hidden, cfg.rays_per_step
    );
    // The same work on both CPU backends: views without masks (so nothing is carved and every
    // ray marches the whole box) for a few steps: samples/s of the kernels, not of the sampling.
    let opaque: Vec<View> =
        views.iter().map(|v| View { camera: v.camera, rgba: v.rgba.iter().map(|p| [p[0], p[1], p[2], 1.0]).collect() }).collect();
    let fixed = TrainConfig { steps: 4, target_psnr: None, ..cfg.clone() };
    let mut same_work = serde_json::Map::new();
    if std::env::var("N2P_NERF_SKIP_BASELINE").is_err() {
        let mut rate = |name: &str, f: &dyn Fn() -> Vec<StepStats>| {
            let started = Instant::now();
            let h = f();
            let secs = started.elapsed().as_secs_f64();
            let samples: usize = h.iter().map(|s| s.samples).sum();
            println!(
                "  same work ({} steps, {:.0} samples/ray): {name} {:.0} samples/s",
                h.len(),
                samples as f64 / (h.len() * fixed.rays_per_step) as f64,
                samples as f64 / secs
            );
            same_work.insert(name.into(), json!(samples as f64 / secs));
        };
        rate("cpu", &|| train(&opaque, transform, &field_cfg, &fixed, |_| true).1);
        rate("cpu-before", &|| baseline::train(&opaque, transform, &field_cfg, &fixed, |_| true).1);
        if let (Some(a), Some(b)) = (same_work.get("cpu").and_then(Value::as_f64), same_work.get("cpu-before").and_then(Value::as_f64)) {
            println!("  same work: {:.1}x the samples/s of the backend before", a / b);
        }
    }
    let mut runs = Vec::new();
    let cpu = to_target("cpu", budget, cfg.rays_per_step, |f| Some(train(&views, transform, &field_cfg, &cfg, f)));
    runs.extend(cpu);
    if std::env::var("N2P_NERF_SKIP_BASELINE").is_err() {
        let old = to_target("cpu-before", budget, cfg.rays_per_step, |f| Some(baseline::train(&views, transform, &field_cfg, &cfg, f)));
        runs.extend(old);
    }
    match n2p_nerf_gpu::Gpu::new(false) {
        Ok(g) => {
            println!("  (wgpu adapter: {} ({:?}))", g.info.name, g.info.device_type);
            let name = format!("gpu ({})", g.info.name);
            let r = to_target(&name, budget, cfg.rays_per_step, |f| {
                match n2p_nerf::gpu::train_gpu(&g, &views, transform, &field_cfg, &cfg, f) {
                    Ok(x) => Some(x),
                    Err(e) => {
                        println!("  gpu: training failed: {e}");
                        None
                    }
                }
            });
            runs.extend(r);
        }
        Err(e) => println!("  gpu: no hardware adapter ({e})"),
    }
    for r in &runs {
        r.print(&layout, peak);
    }
    let mut comparison = json!(null);
    if let (Some(new), Some(old)) = (runs.iter().find(|r| r.name == "cpu"), runs.iter().find(|r| r.name == "cpu-before")) {
        let throughput = (new.samples as f64 / new.seconds) / (old.samples as f64 / old.seconds);
        let to_target = match (new.reached, old.reached) {
            (Some(a), Some(b)) => {
                println!("time to {TARGET_DB} dB: {:.2} s against {:.2} s before: {:.1}x shorter", a.0, b.0, b.0 / a.0);
                json!({"ratio": b.0 / a.0, "lower_bound": false})
            }
            (Some(a), None) => {
                println!(
                    "time to {TARGET_DB} dB: {:.2} s; before, not within {:.0} s: at least {:.1}x shorter",
                    a.0,
                    old.seconds,
                    old.seconds / a.0
                );
                json!({"ratio": old.seconds / a.0, "lower_bound": true})
            }
            _ => json!(null),
        };
        println!("samples per second: {throughput:.1}x the backend before");
        comparison = json!({"samples_per_s_ratio": throughput, "time_to_25db": to_target});
    }
    println!("quality of the CPU backend's field on 3 of the 30 training views:");
    let q = runs.iter().find(|r| r.name == "cpu").and_then(|r| r.field.as_ref()).map(|f| quality(&obj, f, &held));
    let report = json!({
        "threads": threads,
        "isa": isa.name(),
        "peak_gflops": peaks,
        "dense_layers": mlp,
        "backends": runs.iter().map(|r| r.json(&layout, peak)).collect::<Vec<_>>(),
        "cpu_vs_before": comparison,
        "same_work_samples_per_s": same_work,
        "quality": q,
        "photos_alone": photos::photos_on_a_floor(),
    });
    if let Ok(path) = std::env::var("N2P_BENCH_JSON") {
        match std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap_or_default()) {
            Ok(()) => println!("figures written to {path}"),
            Err(e) => eprintln!("could not write {path}: {e}"),
        }
    }
}
