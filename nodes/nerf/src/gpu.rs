//! The wgpu backend's training loop: the same rays (`make_batch`), the same marching and
//! occupancy grid as the CPU backend, with the network, compositing and Adam on the device.
//! Gradient sums use atomics, so results are not bit-reproducible: the kind is `recorded`.

use glam::DVec2;
use n2p_nerf_gpu::{Batch, Gpu, GpuError, GpuField};

use super::net::{FieldConfig, Layout};
use super::render::march;
use super::train::{Field, StepStats, TrainConfig, View, field_ray, initial_occupancy, make_batch, target};
use n2p_scene::FieldTransform;

/// Marches the batch's rays and flattens their samples for the device.
pub struct FlatBatch {
    pub pos_dt: Vec<[f32; 4]>,
    pub dirs: Vec<[f32; 4]>,
    pub spans: Vec<[u32; 2]>,
    pub backgrounds: Vec<[f32; 4]>,
    pub targets: Vec<[f32; 4]>,
}

impl FlatBatch {
    pub fn as_batch(&self) -> Batch<'_> {
        Batch { pos_dt: &self.pos_dt, dirs: &self.dirs, spans: &self.spans, backgrounds: &self.backgrounds, targets: &self.targets }
    }
}

pub fn flatten(field: &Field, views: &[View], batch: &[(usize, usize, [f32; 3])]) -> FlatBatch {
    let mut fb = FlatBatch {
        pos_dt: Vec::new(),
        dirs: Vec::new(),
        spans: Vec::with_capacity(batch.len()),
        backgrounds: Vec::with_capacity(batch.len()),
        targets: Vec::with_capacity(batch.len()),
    };
    let mut samples = Vec::new();
    for &(vi, k, bg) in batch {
        let view = &views[vi];
        let w = view.camera.intrinsics.width as usize;
        let (o, d) = field_ray(&field.transform, &view.camera, DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5));
        march(o, d, &field.march, &field.occupancy, &mut samples);
        fb.spans.push([fb.pos_dt.len() as u32, samples.len() as u32]);
        for &(t, dt) in &samples {
            let p = [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
            fb.pos_dt.push([(p[0] + 1.0) * 0.5, (p[1] + 1.0) * 0.5, (p[2] + 1.0) * 0.5, dt]);
            fb.dirs.push([d[0], d[1], d[2], 0.0]);
        }
        fb.backgrounds.push([bg[0], bg[1], bg[2], 0.0]);
        let t = target(view.rgba[k], bg);
        fb.targets.push([t[0], t[1], t[2], 0.0]);
    }
    fb
}

pub fn train_gpu(
    gpu: &Gpu,
    views: &[View],
    transform: FieldTransform,
    field_cfg: &FieldConfig,
    cfg: &TrainConfig,
    mut on_step: impl FnMut(&StepStats) -> bool,
) -> Result<(Field, Vec<StepStats>), GpuError> {
    let layout = Layout::new(field_cfg);
    let params = layout.init(cfg.seed);
    let mut dev = GpuField::new(gpu, layout.gpu_desc(), &params)?;
    let mut field =
        Field { config: field_cfg.clone(), params, layout, occupancy: initial_occupancy(cfg.occupancy_res, views, &transform), transform, march: cfg.march() };
    let hull = field.occupancy.occupied.clone();
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let total: usize = pixels.iter().sum();
    let mut history = Vec::new();
    for step in 0..cfg.steps {
        let started = std::time::Instant::now();
        let batch = make_batch(step, cfg, &pixels, total);
        let flat = flatten(&field, views, &batch);
        let on_device = std::time::Instant::now();
        let loss = dev.train_step(&flat.as_batch(), cfg.lr)?;
        let mut device_seconds = on_device.elapsed().as_secs_f32();
        if step + 1 >= cfg.occupancy_warmup && (step + 1) % cfg.occupancy_every == 0 {
            let pts: Vec<[f32; 4]> =
                field.occupancy.sample_points(cfg.seed ^ step as u64).into_iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
            let on_device = std::time::Instant::now();
            let fresh = dev.density(&pts)?;
            device_seconds += on_device.elapsed().as_secs_f32();
            let step_len = field.march.step;
            field.occupancy.apply(&fresh, step_len, 0.95, 0.01);
            field.occupancy.keep_within(&hull);
        }
        let stats = StepStats {
            step,
            loss,
            psnr: -10.0 * loss.max(1e-10).log10(),
            samples: flat.pos_dt.len(),
            occupied: field.occupancy.fraction_occupied(),
            host_seconds: started.elapsed().as_secs_f32() - device_seconds,
            device_seconds,
        };
        history.push(stats);
        if !on_step(&stats) {
            break;
        }
        if let Some(t) = cfg.target_psnr {
            let recent = &history[history.len().saturating_sub(10)..];
            let mean = recent.iter().map(|s| s.loss).sum::<f32>() / recent.len() as f32;
            if recent.len() == 10 && -10.0 * mean.log10() >= t {
                break;
            }
        }
    }
    field.params = dev.params()?;
    Ok((field, history))
}
