//! The CPU backend as it was before the batched SIMD trainer (one sample at a time through
//! `Layout::forward`/`backward`, rays in a fixed 4 chunks, a full gradient vector per chunk, dense
//! Adam, per-sample occupancy updates), kept here and only here so the benchmark can measure the
//! new backend against it in the same run on the same machine.

use glam::DVec2;
use n2p_nerf::net::{FieldConfig, Layout, SampleCache, Scratch};
use n2p_nerf::render::{Occupancy, composite, composite_backward, march};
use n2p_nerf::train::{Field, StepStats, TrainConfig, View, field_ray, make_batch, target};
use n2p_scene::FieldTransform;
use rayon::prelude::*;

const CHUNKS: usize = 4;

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
        background: None,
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
        let started = std::time::Instant::now();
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
                    let target = target(view.rgba[k], bg);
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
            let points = field.occupancy.sample_points(cfg.seed ^ step as u64);
            let (layout, params) = (&field.layout, &field.params);
            let fresh: Vec<f32> = points.par_iter().map_init(|| SampleCache::new(layout), |c, u| layout.density(params, *u, c)).collect();
            let step_len = field.march.step;
            field.occupancy.apply(&fresh, step_len, 0.95, 0.01);
        }
        let stats = StepStats {
            step,
            loss,
            psnr: -10.0 * loss.max(1e-10).log10(),
            samples: nsamples,
            occupied: field.occupancy.fraction_occupied(),
            host_seconds: started.elapsed().as_secs_f32(),
            device_seconds: 0.0,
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
    (field, history)
}
