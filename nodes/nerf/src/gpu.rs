//! The wgpu backend's training loop, resident on the device ([`n2p_nerf_gpu::Resident`]): the
//! same rays (`make_batch`), the same marching and starting occupancy grid as the CPU backend;
//! marching, compaction, the network, compositing, Adam and the occupancy updates run on the
//! device. Gradient sums use atomics, so results are not bit-reproducible: the kind is `recorded`.
//! [`flatten`] marches a batch on the host, for the tests that compare single kernels.

use glam::DVec2;
use n2p_nerf_gpu::{Batch, Gpu, GpuError, GpuField, MarchParams, RenderMarch, Resident, ResidentViews, StartingOccupancy};

use super::net::{FieldConfig, Layout};
use super::render::{OCCUPANCY_DECAY, OCCUPANCY_THRESHOLD, Occupancy, march};
use super::train::{Field, RayResult, StepStats, TrainConfig, View, field_ray, make_batch, reached_target, target};
use super::views::initial_occupancy;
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

/// Every training pixel's colour and field-space ray, as the resident loop uploads them once.
pub struct ViewUpload {
    pub rgba: Vec<[f32; 4]>,
    pub dirs: Vec<[f32; 3]>,
    pub pixel_view: Vec<u32>,
    pub origins: Vec<[f32; 3]>,
    /// Each view's first pixel in the arrays above.
    pub first_pixel: Vec<u32>,
}

impl ViewUpload {
    pub fn new(transform: &FieldTransform, views: &[View]) -> Self {
        let total = views.iter().map(|v| v.rgba.len()).sum();
        let mut up = Self {
            rgba: Vec::with_capacity(total),
            dirs: Vec::with_capacity(total),
            pixel_view: Vec::with_capacity(total),
            origins: Vec::new(),
            first_pixel: Vec::new(),
        };
        for (vi, view) in views.iter().enumerate() {
            up.first_pixel.push(up.rgba.len() as u32);
            let w = view.camera.intrinsics.width as usize;
            let mut origin = [0.0f32; 3];
            for (k, px) in view.rgba.iter().enumerate() {
                let (o, d) = field_ray(transform, &view.camera, DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5));
                origin = o;
                up.rgba.push(*px);
                up.dirs.push(d);
                up.pixel_view.push(vi as u32);
            }
            up.origins.push(origin);
        }
        up
    }

    pub fn views(&self) -> ResidentViews<'_> {
        ResidentViews { rgba: &self.rgba, dirs: &self.dirs, pixel_view: &self.pixel_view, origins: &self.origins }
    }
}

/// The resident loop's marching and occupancy constants for a training configuration (the
/// CPU backend's march and update constants).
pub fn march_params(cfg: &TrainConfig) -> MarchParams {
    let m = cfg.march();
    MarchParams {
        near: m.near,
        far: m.far,
        step_len: m.step,
        max_samples: m.max_samples as u32,
        rays_per_step: cfg.rays_per_step as u32,
        decay: OCCUPANCY_DECAY,
        threshold: OCCUPANCY_THRESHOLD,
    }
}

/// Steps queued on the device between two reads of their losses: the progress bar and the
/// target-PSNR check see the losses this many steps late at most.
pub const READ_EVERY: u32 = 8;

/// Trains on the device: the views go up once, each step sends only its rays (the same rays as
/// the CPU backend: `make_batch`), and the losses come back every [`READ_EVERY`] steps.
pub fn train_gpu(
    gpu: &Gpu,
    views: &[View],
    transform: FieldTransform,
    field_cfg: &FieldConfig,
    cfg: &TrainConfig,
    mut on_step: impl FnMut(&StepStats) -> bool,
) -> Result<(Field, Vec<StepStats>), GpuError> {
    if cfg.background.learns_a_map() {
        return Err(GpuError::NotOnGpu("the learned background (views without masks)"));
    }
    let layout = Layout::new(field_cfg);
    let params = layout.init(cfg.seed);
    let mut dev = GpuField::new(gpu, layout.gpu_desc(), &params)?;
    let occupancy = initial_occupancy(cfg.occupancy_res, views, &transform);
    let march = cfg.march();
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let total: usize = pixels.iter().sum();
    let upload = ViewUpload::new(&transform, views);
    let rv = upload.views();
    let mp = march_params(cfg);
    let start = StartingOccupancy {
        res: cfg.occupancy_res as u32,
        density: &occupancy.density,
        occupied: &occupancy.occupied,
        hull: &occupancy.occupied,
    };
    let mut run = Resident::new(&mut dev, &rv, mp, &start, READ_EVERY)?;
    let mut history: Vec<StepStats> = Vec::new();
    let mut queued: Vec<(usize, f32)> = Vec::new();
    let mut stop = false;
    for step in 0..cfg.steps {
        let started = std::time::Instant::now();
        let rays: Vec<(u32, [f32; 3])> =
            make_batch(step, cfg, &pixels, total).into_iter().map(|(vi, k, bg)| (upload.first_pixel[vi] + k as u32, bg)).collect();
        let update = step + 1 >= cfg.occupancy_warmup && (step + 1) % cfg.occupancy_every == 0;
        run.step(&rays, cfg.lr, update.then_some((cfg.seed ^ step as u64) as u32));
        queued.push((step, started.elapsed().as_secs_f32()));
        if queued.len() as u32 == run.slots() || step + 1 == cfg.steps {
            let waited = std::time::Instant::now();
            let (records, occupied) = run.finish_steps()?;
            let device = waited.elapsed().as_secs_f32() / queued.len() as f32;
            for ((step, host), rec) in queued.drain(..).zip(records) {
                let stats = StepStats {
                    step,
                    loss: rec.loss,
                    psnr: -10.0 * rec.loss.max(1e-10).log10(),
                    samples: rec.samples as usize,
                    occupied,
                    host_seconds: host,
                    device_seconds: device,
                };
                history.push(stats);
                if stop {
                    continue;
                }
                if !on_step(&stats) {
                    stop = true;
                }
                if reached_target(&history, cfg.target_psnr) {
                    stop = true;
                }
            }
            if stop {
                break;
            }
        }
    }
    let (density, occupied) = run.occupancy()?;
    let params = run.params()?;
    let field = Field {
        config: field_cfg.clone(),
        params,
        layout,
        occupancy: Occupancy { res: cfg.occupancy_res, density, occupied },
        transform,
        march,
        background: None,
    };
    Ok((field, history))
}

/// Renders rays on the device, as [`crate::train::render_rays`] does on the CPU: `dev` holds the
/// field's parameters (`GpuField::new` with `field.params`).
pub fn render_rays_gpu(dev: &GpuField, field: &Field, rays: &[([f32; 3], [f32; 3])], bg: [f32; 3]) -> Result<Vec<RayResult>, GpuError> {
    let occ = &field.occupancy;
    let mut bits = vec![0u32; occ.occupied.len().div_ceil(32)];
    for (i, o) in occ.occupied.iter().enumerate() {
        if *o {
            bits[i / 32] |= 1 << (i % 32);
        }
    }
    let march = RenderMarch {
        near: field.march.near,
        far: field.march.far,
        step_len: field.march.step,
        max_samples: field.march.max_samples as u32,
        occ_res: occ.res as u32,
    };
    Ok(dev
        .render(rays, &bits, &march, bg)?
        .into_iter()
        .map(|r| RayResult { color: r.color, opacity: r.opacity, median: r.median, samples: r.samples })
        .collect())
}
