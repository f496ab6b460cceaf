//! Training a field on posed RGBA views: random rays from every view, random background colours
//! (so masks are learnt: the target is the image composited over the same background), MSE,
//! backward through rendering and the network, Adam, and periodic occupancy updates.
//! Deterministic for a seed: rays split into a fixed number of chunks whose gradients are
//! summed in order, whatever the thread count.

use glam::{DVec2, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::net::{FieldConfig, Layout, Rng, SampleCache, Scratch};
use super::render::{MarchConfig, Occupancy, composite, composite_backward, march, median_depth};
use n2p_scene::{Camera, FieldTransform};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub steps: usize,
    pub rays_per_step: usize,
    pub lr: f32,
    pub seed: u64,
    pub near: f32,
    pub far: f32,
    /// Samples across the box diagonal (sets the marching step).
    pub samples_per_diagonal: usize,
    pub max_samples: usize,
    pub occupancy_res: usize,
    pub occupancy_every: usize,
    pub occupancy_warmup: usize,
    /// Stop when the training PSNR (mean of the last 10 steps) reaches this.
    pub target_psnr: Option<f32>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 20_000,
            rays_per_step: 4096,
            lr: 1e-2,
            seed: 0,
            near: 0.4,
            far: 6.0,
            samples_per_diagonal: 512,
            max_samples: 512,
            occupancy_res: 64,
            occupancy_every: 16,
            occupancy_warmup: 64,
            target_psnr: None,
        }
    }
}

impl TrainConfig {
    pub fn march(&self) -> MarchConfig {
        MarchConfig {
            near: self.near,
            far: self.far,
            step: 2.0 * 3f32.sqrt() / self.samples_per_diagonal as f32,
            max_samples: self.max_samples,
        }
    }
}

/// One training view: its world camera and straight (not premultiplied) RGBA in [0, 1].
pub struct View {
    pub camera: Camera,
    pub rgba: Vec<[f32; 4]>,
}

/// A trained (or training) field.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub config: FieldConfig,
    pub layout: Layout,
    pub params: Vec<f32>,
    pub occupancy: Occupancy,
    pub transform: FieldTransform,
    pub march: MarchConfig,
}

/// A unit-direction ray in field space.
pub fn field_ray(t: &FieldTransform, cam: &Camera, uv: DVec2) -> ([f32; 3], [f32; 3]) {
    let (o, d) = cam.ray(uv);
    let of = t.world_to_field(o);
    let df: DVec3 = (t.rotation * d).normalize();
    ([of.x as f32, of.y as f32, of.z as f32], [df.x as f32, df.y as f32, df.z as f32])
}

/// What rendering one ray gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayResult {
    pub color: [f32; 3],
    pub opacity: f32,
    /// Median depth along the ray in field units, when the ray is opaque enough to have one.
    pub median: Option<f32>,
    pub samples: usize,
}

impl Field {
    pub fn render_ray(&self, o: [f32; 3], d: [f32; 3], bg: [f32; 3], cache: &mut SampleCache, samples: &mut Vec<(f32, f32)>) -> RayResult {
        march(o, d, &self.march, &self.occupancy, samples);
        let mut sig = Vec::with_capacity(samples.len());
        let mut col = Vec::with_capacity(samples.len());
        let mut del = Vec::with_capacity(samples.len());
        let mut ts = Vec::with_capacity(samples.len());
        let mut trans = 1.0f32;
        for &(t, dt) in samples.iter() {
            let p = [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
            let u = [(p[0] + 1.0) * 0.5, (p[1] + 1.0) * 0.5, (p[2] + 1.0) * 0.5];
            let (s, c) = self.layout.forward(&self.params, u, d, cache);
            sig.push(s);
            col.push(c);
            del.push(dt);
            ts.push(t);
            trans *= (-s * dt).exp();
            // Early termination: nothing behind is visible.
            if trans < 1e-4 {
                break;
            }
        }
        let c = composite(&sig, &col, &del, bg);
        RayResult { color: c.color, opacity: c.opacity, median: median_depth(&c, &ts), samples: sig.len() }
    }
}

/// Per-step statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    pub step: usize,
    pub loss: f32,
    pub psnr: f32,
    pub samples: usize,
    pub occupied: f32,
}

const CHUNKS: usize = 4;

/// A step's rays: (view, pixel, background colour), from the step's own generator, so every
/// backend trains on the same rays.
pub fn make_batch(step: usize, cfg: &TrainConfig, pixels: &[usize], total_pixels: usize) -> Vec<(usize, usize, [f32; 3])> {
    let mut rng = Rng::new(cfg.seed ^ (step as u64 + 1).wrapping_mul(0x9E37_79B9));
    (0..cfg.rays_per_step)
        .map(|_| {
            let mut k = (rng.u64() % total_pixels as u64) as usize;
            let mut vi = 0;
            while k >= pixels[vi] {
                k -= pixels[vi];
                vi += 1;
            }
            (vi, k, [rng.f32(), rng.f32(), rng.f32()])
        })
        .collect()
}

/// The training target of a pixel: its colour composited over the ray's background.
pub fn target(px: [f32; 4], bg: [f32; 3]) -> [f32; 3] {
    [px[0] * px[3] + bg[0] * (1.0 - px[3]), px[1] * px[3] + bg[1] * (1.0 - px[3]), px[2] * px[3] + bg[2] * (1.0 - px[3])]
}

/// Trains from scratch. `on_step` sees every step's statistics and returns `false` to stop
/// (cancellation); training also stops at the target PSNR.
pub fn train(
    views: &[View],
    transform: FieldTransform,
    field_cfg: &FieldConfig,
    cfg: &TrainConfig,
    mut on_step: impl FnMut(&StepStats) -> bool,
) -> (Field, Vec<StepStats>) {
    let layout = Layout::new(field_cfg);
    let mut field = Field {
        config: field_cfg.clone(),
        params: layout.init(cfg.seed),
        layout,
        occupancy: Occupancy::full(cfg.occupancy_res),
        transform,
        march: cfg.march(),
    };
    let n = field.layout.total;
    let (mut m, mut v) = (vec![0.0f32; n], vec![0.0f32; n]);
    let mut chunk_grads: Vec<Vec<f32>> = (0..CHUNKS).map(|_| vec![0.0f32; n]).collect();
    let mut grad = vec![0.0f32; n];
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let total_pixels: usize = pixels.iter().sum();
    let mut history = Vec::new();
    let (b1, b2, eps) = (0.9f32, 0.99f32, 1e-15f32);
    for step in 0..cfg.steps {
        let batch = make_batch(step, cfg, &pixels, total_pixels);
        let per = batch.len().div_ceil(CHUNKS);
        let f = &field;
        let results: Vec<(f64, usize)> = chunk_grads
            .par_iter_mut()
            .enumerate()
            .map(|(ci, g)| {
                g.iter_mut().for_each(|x| *x = 0.0);
                let mut loss = 0.0f64;
                let mut nsamples = 0;
                let mut caches: Vec<SampleCache> = Vec::new();
                let mut scratch = Scratch::new(&f.layout);
                let mut samples = Vec::new();
                let (mut sig, mut col, mut del) = (Vec::new(), Vec::new(), Vec::new());
                let (mut ds, mut dc) = (Vec::new(), Vec::new());
                for &(vi, k, bg) in batch.iter().skip(ci * per).take(per) {
                    let view = &views[vi];
                    let w = view.camera.intrinsics.width as usize;
                    let uv = DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                    let (o, d) = field_ray(&f.transform, &view.camera, uv);
                    march(o, d, &f.march, &f.occupancy, &mut samples);
                    if caches.len() < samples.len() {
                        caches.resize_with(samples.len(), || SampleCache::new(&f.layout));
                    }
                    sig.clear();
                    col.clear();
                    del.clear();
                    for (si, &(t, dt)) in samples.iter().enumerate() {
                        let p = [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
                        let u = [(p[0] + 1.0) * 0.5, (p[1] + 1.0) * 0.5, (p[2] + 1.0) * 0.5];
                        let (s, c) = f.layout.forward(&f.params, u, d, &mut caches[si]);
                        sig.push(s);
                        col.push(c);
                        del.push(dt);
                    }
                    nsamples += samples.len();
                    let comp = composite(&sig, &col, &del, bg);
                    let px = view.rgba[k];
                    let target = [
                        px[0] * px[3] + bg[0] * (1.0 - px[3]),
                        px[1] * px[3] + bg[1] * (1.0 - px[3]),
                        px[2] * px[3] + bg[2] * (1.0 - px[3]),
                    ];
                    let scale = 2.0 / (3.0 * batch.len() as f32);
                    let mut d_color = [0.0f32; 3];
                    for c in 0..3 {
                        let e = comp.color[c] - target[c];
                        loss += (e * e) as f64 / 3.0;
                        d_color[c] = scale * e;
                    }
                    composite_backward(&comp, &col, &del, d_color, &mut ds, &mut dc);
                    for si in 0..sig.len() {
                        f.layout.backward(&f.params, &caches[si], ds[si], dc[si], g, &mut scratch);
                    }
                }
                (loss, nsamples)
            })
            .collect();
        let loss = (results.iter().map(|r| r.0).sum::<f64>() / batch.len() as f64) as f32;
        let nsamples = results.iter().map(|r| r.1).sum();
        // Sum the chunks in a fixed order, then Adam.
        let step_t = (step + 1) as i32;
        let (c1, c2) = (1.0 - b1.powi(step_t), 1.0 - b2.powi(step_t));
        let lr = cfg.lr;
        let cg = &chunk_grads;
        grad.par_chunks_mut(1 << 14).enumerate().for_each(|(bi, gch)| {
            let base = bi << 14;
            for (j, gv) in gch.iter_mut().enumerate() {
                let mut s = 0.0;
                for c in cg {
                    s += c[base + j];
                }
                *gv = s;
            }
        });
        field
            .params
            .par_chunks_mut(1 << 14)
            .zip(m.par_chunks_mut(1 << 14))
            .zip(v.par_chunks_mut(1 << 14))
            .zip(grad.par_chunks(1 << 14))
            .for_each(|(((p, m), v), g)| {
                for i in 0..p.len() {
                    if g[i] == 0.0 && m[i] == 0.0 {
                        continue;
                    }
                    m[i] = b1 * m[i] + (1.0 - b1) * g[i];
                    v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
                    p[i] -= lr * (m[i] / c1) / ((v[i] / c2).sqrt() + eps);
                }
            });
        if step + 1 >= cfg.occupancy_warmup && (step + 1) % cfg.occupancy_every == 0 {
            let march = field.march;
            field.occupancy.update(&field.layout, &field.params, cfg.seed ^ step as u64, march.step, 0.95, 0.01);
        }
        let stats = StepStats {
            step,
            loss,
            psnr: -10.0 * loss.max(1e-10).log10(),
            samples: nsamples,
            occupied: field.occupancy.fraction_occupied(),
        };
        history.push(stats);
        if !on_step(&stats) {
            break;
        }
        if let Some(target) = cfg.target_psnr {
            let recent = &history[history.len().saturating_sub(10)..];
            let mean_mse = recent.iter().map(|s| s.loss).sum::<f32>() / recent.len() as f32;
            if recent.len() == 10 && -10.0 * mean_mse.log10() >= target {
                break;
            }
        }
    }
    (field, history)
}

/// Renders a full view: colour over a background, opacity, and median depth (world distance
/// from the camera centre, 0 where the opacity stays below one half).
pub fn render_view(field: &Field, camera: &Camera, bg: [f32; 3]) -> (Vec<[f32; 3]>, Vec<f32>, Vec<f32>) {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let rows: Vec<Vec<(RayResult, f32)>> = (0..h)
        .into_par_iter()
        .map_init(
            || (SampleCache::new(&field.layout), Vec::new()),
            |(cache, samples), y| {
                (0..w)
                    .map(|x| {
                        let (o, d) = field_ray(&field.transform, camera, DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                        let r = field.render_ray(o, d, bg, cache, samples);
                        let depth = r.median.map_or(0.0, |t| field.transform.length_to_world(t as f64) as f32);
                        (r, depth)
                    })
                    .collect()
            },
        )
        .collect();
    let mut color = Vec::with_capacity((w * h) as usize);
    let mut opacity = Vec::with_capacity((w * h) as usize);
    let mut depth = Vec::with_capacity((w * h) as usize);
    for row in rows {
        for (r, d) in row {
            color.push(r.color);
            opacity.push(r.opacity);
            depth.push(d);
        }
    }
    (color, opacity, depth)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use n2p_scene::synth::{Object, SynthOptions, render_view as synth_view};

    pub(crate) fn tiny_field() -> FieldConfig {
        FieldConfig { levels: 8, features: 2, log2_table: 14, base_res: 8, max_res: 128, hidden: 32, geo_features: 7 }
    }

    /// Synthetic views of a scene description, as training views, plus their true z-depths.
    pub(crate) fn synthetic_views(desc: &str, n: usize, size: u32) -> (Vec<View>, Vec<Vec<f32>>, Object) {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes").join(desc);
        let obj = Object::load(&path).expect("loads");
        let opts = SynthOptions { views: n, width: size, height: size, ..Default::default() };
        let mut views = Vec::new();
        let mut depths = Vec::new();
        for cam in obj.rig(&opts) {
            let r = synth_view(&obj, cam, 0);
            let rgba = r
                .rgba
                .pixels()
                .map(|p| [p.0[0] as f32 / 255.0, p.0[1] as f32 / 255.0, p.0[2] as f32 / 255.0, p.0[3] as f32 / 255.0])
                .collect();
            views.push(View { camera: cam, rgba });
            depths.push(r.depth_z);
        }
        (views, depths, obj)
    }

    /// Training on the CPU backend reaches a stated quality on held-out views of a synthetic
    /// scene (a small budget: the benchmark trains the table at 30 views of 200x200).
    #[test]
    fn training_reaches_a_stated_psnr_and_depth_accuracy_on_held_out_views() {
        let (mut views, mut depths, obj) = synthetic_views("mug.ron", 17, 48);
        let held = views.remove(8);
        let held_depth = depths.remove(8);
        let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
        let cfg = TrainConfig { steps: 120, rays_per_step: 1024, samples_per_diagonal: 256, max_samples: 256, ..Default::default() };
        let (field, history) = train(&views, t, &tiny_field(), &cfg, |_| true);
        let score = crate::eval::score_view(&field, &held, &held_depth);
        let (lo, hi) = obj.bounds();
        let size = (hi - lo).length() as f32;
        eprintln!(
            "after {} steps: training PSNR {:.2}, held-out PSNR {:.2} dB, depth error {:.4} m ({:.2}% of size)",
            history.len(),
            history.last().map_or(0.0, |s| s.psnr),
            score.psnr,
            score.depth_median_abs_error,
            score.depth_median_abs_error / size * 100.0
        );
        assert!(score.psnr > 20.0, "held-out PSNR {:.2} dB", score.psnr);
        assert!(score.depth_median_abs_error < 0.05 * size, "depth error {} m", score.depth_median_abs_error);
        assert!(score.depth_pixels > 100);
    }

    #[test]
    fn a_fixed_seed_gives_the_same_field() {
        let (views, _, _) = synthetic_views("plastic_box.ron", 4, 16);
        let t = FieldTransform::from_poses(&views.iter().map(|v| v.camera.camera_to_world).collect::<Vec<_>>());
        let cfg = TrainConfig {
            steps: 6,
            rays_per_step: 256,
            occupancy_warmup: 2,
            occupancy_every: 2,
            occupancy_res: 16,
            samples_per_diagonal: 64,
            max_samples: 64,
            ..Default::default()
        };
        let (a, _) = train(&views, t, &tiny_field(), &cfg, |_| true);
        let (b, _) = train(&views, t, &tiny_field(), &cfg, |_| true);
        assert_eq!(a.params, b.params);
        assert_eq!(a.occupancy, b.occupancy);
        let (c, _) = train(&views, t, &tiny_field(), &TrainConfig { seed: 1, ..cfg }, |_| true);
        assert_ne!(a.params, c.params);
    }
}
