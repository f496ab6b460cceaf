//! The wgpu kernels against the CPU reference, on whatever adapter exists (lavapipe on the build
//! machines: `scripts/setup.sh` installs it). Tiny sizes: correctness, not speed.

use super::gpu::{flatten, train_gpu};
use super::net::{FieldConfig, Layout, Rng, SampleCache, Scratch};
use super::render::Occupancy;
use super::train::tests::{assert_first_adam_step, reference_gradients, synthetic_views};
use super::train::{Field, TrainConfig, make_batch};
use n2p_nerf_gpu::{Gpu, GpuField};
use n2p_scene::FieldTransform;

fn gpu() -> Gpu {
    Gpu::new(true).unwrap_or_else(|e| panic!("the GPU tests need a wgpu adapter: {e}"))
}

fn small() -> FieldConfig {
    FieldConfig { levels: 4, features: 2, log2_table: 10, base_res: 4, max_res: 64, hidden: 16, geo_features: 5 }
}

fn random_samples(n: usize, seed: u64) -> (Vec<[f32; 4]>, Vec<[f32; 4]>) {
    let mut r = Rng::new(seed);
    let pos = (0..n).map(|_| [r.f32(), r.f32(), r.f32(), 0.01]).collect();
    let dirs = (0..n)
        .map(|_| {
            let v = [r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / l, v[1] / l, v[2] / l, 0.0]
        })
        .collect();
    (pos, dirs)
}

fn params_with_visible_tables(l: &Layout, seed: u64) -> Vec<f32> {
    let mut p = l.init(seed);
    let mut r = Rng::new(seed + 1);
    for v in &mut p[..l.cfg.levels * l.table * l.cfg.features] {
        *v = r.f32() - 0.5;
    }
    p
}

#[test]
fn gpu_forward_matches_the_cpu_backend() {
    let g = gpu();
    let l = Layout::new(&small());
    let p = params_with_visible_tables(&l, 3);
    let dev = GpuField::new(&g, l.gpu_desc(), &p).expect("field");
    let (pos, dirs) = random_samples(300, 5);
    let out = dev.forward(&pos, &dirs).expect("forward");
    let mut c = SampleCache::new(&l);
    for i in 0..pos.len() {
        let (s, rgb) = l.forward(&p, [pos[i][0], pos[i][1], pos[i][2]], [dirs[i][0], dirs[i][1], dirs[i][2]], &mut c);
        assert!((out[i][0] - s).abs() <= 1e-4 * s.max(1.0), "sigma {i}: gpu {} cpu {s}", out[i][0]);
        for k in 0..3 {
            assert!((out[i][k + 1] - rgb[k]).abs() < 1e-5, "rgb {i}.{k}");
        }
    }
    let dens = dev.density(&pos).expect("density");
    assert!((dens[7] - out[7][0]).abs() <= 1e-6 * out[7][0].max(1.0));
    eprintln!("adapter: {} ({:?})", g.info.name, g.info.device_type);
}

/// Regression: a dispatch of more than 65,535 workgroups continues in `id.y`, which the sample
/// kernels ignored, so past 65,535 x 64 = 4,194,240 samples the first ones were computed twice
/// and the rest never. Every sample past the first row, and a stride through the rest, must
/// match the CPU backend.
///
/// Slow (78 s on the 2-core CI machine, 2026-12-22): over 4.2 million samples is what it takes
/// to reach a second row of workgroups, and in CI lavapipe computes them on the CPU.
#[test]
fn a_batch_beyond_one_row_of_workgroups_is_computed_whole() {
    let g = gpu();
    let l = Layout::new(&small());
    let p = params_with_visible_tables(&l, 3);
    let dev = GpuField::new(&g, l.gpu_desc(), &p).expect("field");
    let row = 65_535 * 64;
    let n = row + 3_000;
    let (pos, dirs) = random_samples(n, 11);
    let out = dev.forward(&pos, &dirs).expect("forward");
    let dens = dev.density(&pos).expect("density");
    let mut c = SampleCache::new(&l);
    for i in (0..row).step_by(4_099).chain(row..n) {
        let (s, rgb) = l.forward(&p, [pos[i][0], pos[i][1], pos[i][2]], [dirs[i][0], dirs[i][1], dirs[i][2]], &mut c);
        assert!((out[i][0] - s).abs() <= 1e-4 * s.max(1.0), "sigma {i}: gpu {} cpu {s}", out[i][0]);
        assert!((dens[i] - s).abs() <= 1e-4 * s.max(1.0), "density {i}: gpu {} cpu {s}", dens[i]);
        for k in 0..3 {
            assert!((out[i][k + 1] - rgb[k]).abs() < 1e-5, "rgb {i}.{k}");
        }
    }
}

#[test]
fn gpu_backward_matches_the_cpu_backend_and_finite_differences() {
    let g = gpu();
    let l = Layout::new(&small());
    let p = params_with_visible_tables(&l, 11);
    let dev = GpuField::new(&g, l.gpu_desc(), &p).expect("field");
    let (pos, dirs) = random_samples(40, 13);
    let mut r = Rng::new(17);
    let d_out: Vec<[f32; 4]> = (0..pos.len()).map(|_| [r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5]).collect();
    let gpu_g = dev.gradients(&pos, &dirs, &d_out).expect("gradients");
    // CPU reference.
    let mut cpu_g = vec![0.0f32; l.total];
    let mut c = SampleCache::new(&l);
    let mut s = Scratch::new(&l);
    for i in 0..pos.len() {
        l.forward(&p, [pos[i][0], pos[i][1], pos[i][2]], [dirs[i][0], dirs[i][1], dirs[i][2]], &mut c);
        l.backward(&p, &c, d_out[i][0], [d_out[i][1], d_out[i][2], d_out[i][3]], &mut cpu_g, &mut s);
    }
    let scale = cpu_g.iter().fold(0.0f32, |a, b| a.max(b.abs()));
    for i in 0..l.total {
        assert!((gpu_g[i] - cpu_g[i]).abs() <= 1e-4 * scale, "param {i}: gpu {} cpu {}", gpu_g[i], cpu_g[i]);
    }
    // Finite differences of the GPU forward pass against the GPU backward pass.
    let objective = |q: &[f32]| -> f64 {
        dev.set_params(q);
        let out = dev.forward(&pos, &dirs).expect("forward");
        out.iter().zip(&d_out).map(|(o, d)| (0..4).map(|k| (o[k] * d[k]) as f64).sum::<f64>()).sum()
    };
    let d = l.d1;
    for i in [0usize, 3, 50, d.offset + 5, d.offset + d.inputs * d.outputs + 2, l.c3.offset + 1, l.total - 1] {
        let h = 1e-2f32;
        let mut q = p.clone();
        q[i] += h;
        let up = objective(&q);
        q[i] -= 2.0 * h;
        let down = objective(&q);
        let fd = ((up - down) / (2.0 * h as f64)) as f32;
        assert!((fd - gpu_g[i]).abs() < 2e-3 + 3e-2 * fd.abs(), "param {i}: backward {} vs finite difference {fd}", gpu_g[i]);
    }
    dev.set_params(&p);
}

#[test]
fn one_training_step_on_the_gpu_matches_the_cpu_step() {
    let g = gpu();
    let (views, _, _) = synthetic_views("plastic_box.ron", 3, 12);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let fc = small();
    let cfg = TrainConfig {
        steps: 1,
        rays_per_step: 64,
        samples_per_diagonal: 48,
        max_samples: 48,
        occupancy_res: 8,
        occupancy_warmup: 100,
        ..Default::default()
    };
    let layout = Layout::new(&fc);
    let field = Field {
        config: fc.clone(),
        params: layout.init(cfg.seed),
        layout: layout.clone(),
        occupancy: Occupancy::full(8),
        transform: t,
        march: cfg.march(),
        background: None,
    };
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let total = pixels.iter().sum();
    let batch = make_batch(0, &cfg, &pixels, total);
    let flat = flatten(&field, &views, &batch);
    // CPU: composite, loss, backward, one Adam step (the first step moves by lr * sign(g)).
    let (loss, grads) = reference_gradients(&field, &flat);
    let mut dev = GpuField::new(&g, layout.gpu_desc(), &field.params).expect("field");
    let gpu_loss = dev.train_step(&flat.as_batch(), cfg.lr).expect("step");
    assert!((gpu_loss - loss).abs() < 1e-5 * loss.max(1.0), "loss gpu {gpu_loss} cpu {loss}");
    let after = dev.params().expect("params");
    // Where the gradient is clearly non-zero, both moved by lr against its sign.
    let compared = assert_first_adam_step(&field.params, &after, &grads, cfg.lr);
    assert!(compared > 100, "{compared} parameters compared");
}

/// Finite differences of the GPU's batch loss (network, compositing, MSE) against its backward
/// kernels: checks the volume-rendering backward pass on the device end to end.
#[test]
fn gpu_rendering_backward_matches_finite_differences_of_the_loss() {
    let g = gpu();
    let (views, _, _) = synthetic_views("mug.ron", 3, 10);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let fc = small();
    let cfg =
        TrainConfig { steps: 1, rays_per_step: 48, samples_per_diagonal: 32, max_samples: 32, occupancy_res: 8, ..Default::default() };
    let layout = Layout::new(&fc);
    let mut params = params_with_visible_tables(&layout, 21);
    // A density bias that makes rays partly opaque, so compositing gradients are not trivial.
    params[layout.d2.offset + layout.d2.inputs * layout.d2.outputs] = 1.5;
    let field = Field {
        config: fc,
        params: params.clone(),
        layout: layout.clone(),
        occupancy: Occupancy::full(8),
        transform: t,
        march: cfg.march(),
        background: None,
    };
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let batch = make_batch(0, &cfg, &pixels, pixels.iter().sum());
    let flat = flatten(&field, &views, &batch);
    let dev = GpuField::new(&g, layout.gpu_desc(), &params).expect("field");
    let (_, grads) = dev.loss_and_gradients(&flat.as_batch()).expect("gradients");
    let loss_at = |q: &[f32]| -> f64 {
        dev.set_params(q);
        dev.loss_and_gradients(&flat.as_batch()).expect("loss").0 as f64
    };
    let mut order: Vec<usize> = (0..layout.total).collect();
    order.sort_by(|a, b| grads[*b].abs().total_cmp(&grads[*a].abs()));
    let mut checked = 0;
    for &i in order.iter().take(12) {
        let h = 2e-3f32;
        let mut q = params.clone();
        q[i] += h;
        let up = loss_at(&q);
        q[i] -= 2.0 * h;
        let down = loss_at(&q);
        let fd = ((up - down) / (2.0 * h as f64)) as f32;
        assert!((fd - grads[i]).abs() < 1e-4 + 0.05 * grads[i].abs(), "param {i}: backward {} vs finite difference {fd}", grads[i]);
        checked += 1;
    }
    assert_eq!(checked, 12);
}

/// One step of the device-resident loop (marching, compaction, network, compositing, Adam, all
/// on the device) against the CPU reference on the same rays; `fc` and the sizes set the batch.
fn resident_step_matches_the_cpu(fc: FieldConfig, cfg: TrainConfig, views: &[crate::train::View], t: FieldTransform) -> usize {
    let g = gpu();
    let layout = Layout::new(&fc);
    let field = Field {
        config: fc.clone(),
        params: layout.init(cfg.seed),
        layout: layout.clone(),
        occupancy: Occupancy::full(8),
        transform: t,
        march: cfg.march(),
        background: None,
    };
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let batch = make_batch(0, &cfg, &pixels, pixels.iter().sum());
    let flat = flatten(&field, views, &batch);
    let (loss, grads) = reference_gradients(&field, &flat);
    let upload = super::gpu::ViewUpload::new(&field.transform, views);
    let mut dev = GpuField::new(&g, layout.gpu_desc(), &field.params).expect("field");
    let occ = &field.occupancy;
    let start = n2p_nerf_gpu::StartingOccupancy { res: 8, density: &occ.density, occupied: &occ.occupied, hull: &occ.occupied };
    let mut run = n2p_nerf_gpu::Resident::new(&mut dev, &upload.views(), super::gpu::march_params(&cfg), &start, 4).expect("resident");
    let rays: Vec<(u32, [f32; 3])> = batch.iter().map(|&(vi, k, bg)| (upload.first_pixel[vi] + k as u32, bg)).collect();
    run.step(&rays, cfg.lr, None);
    let (records, _) = run.finish_steps().expect("history");
    assert_eq!(records.len(), 1);
    assert_eq!(records[0].samples as usize, flat.pos_dt.len(), "the device marched as many samples as the host");
    assert!((records[0].loss - loss).abs() < 1e-4 * loss.max(1.0), "loss gpu {} cpu {loss}", records[0].loss);
    let after = run.params().expect("params");
    let compared = assert_first_adam_step(&field.params, &after, &grads, cfg.lr);
    assert!(compared > 20, "{compared} parameters compared");
    flat.pos_dt.len()
}

#[test]
fn a_resident_training_step_matches_the_cpu_step() {
    let (views, _, _) = synthetic_views("plastic_box.ron", 3, 12);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let cfg =
        TrainConfig { steps: 1, rays_per_step: 200, samples_per_diagonal: 48, max_samples: 48, occupancy_res: 8, ..Default::default() };
    resident_step_matches_the_cpu(small(), cfg, &views, t);
}

/// Past 4,194,240 samples the sample passes' indirect dispatch continues in a second row of
/// workgroups: the whole batch is still computed once (a tiny network keeps lavapipe quick).
///
/// Slow (80 s on the 2-core CI machine, 2026-12-22): over 4.2 million samples, as above, through
/// the resident step, and on the CPU reference too.
#[test]
fn a_resident_step_beyond_one_row_of_workgroups_matches_the_cpu_step() {
    let (views, _, _) = synthetic_views("plastic_box.ron", 4, 48);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let fc = FieldConfig { levels: 1, features: 2, log2_table: 8, base_res: 4, max_res: 4, hidden: 4, geo_features: 1 };
    let cfg = TrainConfig {
        steps: 1,
        rays_per_step: 10_500,
        samples_per_diagonal: 1024,
        max_samples: 1024,
        occupancy_res: 8,
        ..Default::default()
    };
    let samples = resident_step_matches_the_cpu(fc, cfg, &views, t);
    assert!(samples > 4_194_240, "{samples} samples");
}

/// A short resident run lowers the loss and keeps the occupancy grid within the carved hull.
#[test]
fn a_resident_run_lowers_the_loss_and_updates_the_occupancy_on_the_device() {
    let g = gpu();
    let (views, _, _) = synthetic_views("plastic_box.ron", 4, 16);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let cfg = TrainConfig {
        steps: 20,
        rays_per_step: 128,
        samples_per_diagonal: 48,
        max_samples: 48,
        occupancy_res: 8,
        occupancy_warmup: 4,
        occupancy_every: 4,
        ..Default::default()
    };
    let mut seen = 0;
    let (field, history) = train_gpu(&g, &views, t, &small(), &cfg, |_| {
        seen += 1;
        true
    })
    .expect("trains");
    assert_eq!((history.len(), seen), (20, 20), "every step reported once");
    let early = history[..4].iter().map(|s| s.loss).sum::<f32>();
    let late = history[16..].iter().map(|s| s.loss).sum::<f32>();
    assert!(late < early, "loss {early} -> {late}");
    let hull = crate::views::initial_occupancy(8, &views, &t);
    for (i, o) in field.occupancy.occupied.iter().enumerate() {
        assert!(!*o || hull.occupied[i], "cell {i} occupied outside the carved hull");
    }
    assert!(field.occupancy.density.iter().any(|d| *d != f32::MAX && *d > 0.0), "the device measured densities");
}

/// Rendering on the device (marching, the network, early termination, median depth) matches the
/// CPU renderer on a trained field.
#[test]
fn gpu_rendering_matches_the_cpu_renderer() {
    let g = gpu();
    let (views, _, _) = synthetic_views("mug.ron", 6, 24);
    let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
    let cfg = TrainConfig { steps: 40, rays_per_step: 512, occupancy_warmup: 16, occupancy_every: 8, ..Default::default() };
    let fc = FieldConfig { levels: 4, features: 2, log2_table: 10, base_res: 16, max_res: 64, hidden: 16, geo_features: 15 };
    let (field, _) = crate::train::train(&views, t, &fc, &cfg, |_| true);
    let dev = GpuField::new(&g, field.layout.gpu_desc(), &field.params).expect("field");
    let rays = crate::train::view_rays(&field, &views[2].camera);
    let cpu = crate::train::render_rays(&field, &rays, [1.0; 3]);
    let gpu = super::gpu::render_rays_gpu(&dev, &field, &rays, [1.0; 3]).expect("renders");
    assert_eq!(cpu.len(), gpu.len());
    let (mut depth_pixels, mut depth_off) = (0, 0);
    for (i, (c, d)) in cpu.iter().zip(&gpu).enumerate() {
        for k in 0..3 {
            assert!((c.color[k] - d.color[k]).abs() < 2e-3, "ray {i} colour {k}: cpu {c:?} gpu {d:?}");
        }
        assert!((c.opacity - d.opacity).abs() < 2e-3, "ray {i} opacity: cpu {} gpu {}", c.opacity, d.opacity);
        if let (Some(a), Some(b)) = (c.median, d.median) {
            depth_pixels += 1;
            // A weight sum that crosses one half within rounding may pick the next sample.
            if (a - b).abs() > 1e-4 {
                depth_off += 1;
                assert!((a - b).abs() <= field.march.step * 1.01, "ray {i} median: cpu {a} gpu {b}");
            }
        }
    }
    assert!(depth_pixels > 50, "{depth_pixels} rays with a depth");
    assert!(depth_off * 100 <= depth_pixels, "{depth_off} of {depth_pixels} medians a sample apart");
}
