//! Training a field on posed RGBA views: random rays from every view, random background colours
//! (so masks are learnt: the target is the image composited over the same background), MSE,
//! backward through rendering and the network, Adam, and periodic occupancy updates.
//! Every step runs on all the thread pool's cores: rays split into blocks of a fixed size
//! ([`RAYS_PER_BLOCK`]), each block's samples go through the network at once ([`crate::batch`]),
//! and the blocks' gradients are summed in block order, so a seed gives the same field whatever
//! the thread count (on one instruction set: FMA rounds differently from a multiply and an add).

use glam::DVec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::background::{EnvironmentMap, TrainedBackground};
use super::batch::{AdamStep, BackScratch, BatchNet, GridGradient, Tape};
use super::net::{FieldConfig, Layout, Rng, SampleCache};
use super::render::{
    GRID_OPAQUE_DEPTH, MarchConfig, OCCUPANCY_DECAY, OCCUPANCY_THRESHOLD, Occupancy, composite, composite_backward, march, march_until,
    median_depth,
};
use super::simd::Isa;
pub use super::views::{View, field_ray};
use super::views::{initial_occupancy, starting_background};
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
    /// What views without masks see behind the field box.
    #[serde(default)]
    pub background: BackgroundMode,
}

/// The background of a view without a mask (alpha 1 everywhere). Views with masks always train
/// over random colours, which is how the field learns where the object ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundMode {
    /// Random colours too: the field must paint the surroundings inside its box.
    #[default]
    Random,
    /// An environment map learnt with the field ([`crate::background`]), for every ray.
    Learned,
    /// The environment map for the rays that leave the box through its sides or top; a ray
    /// that leaves through the bottom has crossed the ground the cameras stand over, which is
    /// near (the floor under the object) and must be geometry, so it trains over random
    /// colours. With the map behind every ray, a dark object on a dark floor, or a terracotta
    /// pot on a wooden one, is explained by the map's ground colour and left empty.
    LearnedAboveGround,
}

impl BackgroundMode {
    /// Whether views without masks learn an environment map.
    pub fn learns_a_map(self) -> bool {
        matches!(self, BackgroundMode::Learned | BackgroundMode::LearnedAboveGround)
    }
}

/// Whether a field-space ray leaves the field's box, `[-1, 1]^3`, through its bottom face
/// (`z = -1`, the field's up axis being +z) rather than a side or the top.
pub fn leaves_through_bottom(o: [f32; 3], d: [f32; 3]) -> bool {
    if d[2] >= 0.0 {
        return false;
    }
    let t_bottom = (-1.0 - o[2]) / d[2];
    (0..2).all(|a| d[a] == 0.0 || (d[a].signum() - o[a]) / d[a] >= t_bottom)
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
            background: BackgroundMode::Random,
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

/// A trained (or training) field.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub config: FieldConfig,
    pub layout: Layout,
    pub params: Vec<f32>,
    pub occupancy: Occupancy,
    pub transform: FieldTransform,
    pub march: MarchConfig,
    /// What views without masks saw beyond the box, when trained with a mode that learns a map.
    pub background: Option<EnvironmentMap>,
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
    /// Wall time of the step spent computing on the host (all of it, on the CPU backend).
    #[serde(default)]
    pub host_seconds: f32,
    /// Wall time of the step spent submitting to and waiting for a device (GPU backends).
    #[serde(default)]
    pub device_seconds: f32,
}

/// Whether training has reached `target` PSNR: the mean MSE of the last 10 steps.
pub fn reached_target(history: &[StepStats], target: Option<f32>) -> bool {
    let Some(target) = target else { return false };
    let recent = &history[history.len().saturating_sub(10)..];
    let mean_mse = recent.iter().map(|s| s.loss).sum::<f32>() / recent.len().max(1) as f32;
    recent.len() == 10 && -10.0 * mean_mse.log10() >= target
}

/// Rays per unit of parallel work. Fixed, so the gradient sums (and so the field) do not depend
/// on the thread count; small enough that a block's forward state stays a few megabytes.
pub const RAYS_PER_BLOCK: usize = 64;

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
        occupancy: initial_occupancy(cfg.occupancy_res, views, &transform),
        transform,
        march: cfg.march(),
        background: None,
    };
    let hull = field.occupancy.occupied.clone();
    let unmasked: Vec<bool> = views.iter().map(|v| v.rgba.iter().all(|p| p[3] >= 1.0)).collect();
    let mut background =
        cfg.background.learns_a_map().then(|| TrainedBackground::new(starting_background(views, &unmasked, &field.transform)));
    let isa = Isa::detect();
    let n = field.layout.total;
    let (mut m, mut v) = (vec![0.0f32; n], vec![0.0f32; n]);
    let mut grid = GridGradient::new(&field.layout);
    let grid_len = grid.values.len();
    let pixels: Vec<usize> = views.iter().map(|v| v.rgba.len()).collect();
    let total_pixels: usize = pixels.iter().sum();
    let mut history = Vec::new();
    for step in 0..cfg.steps {
        let started = std::time::Instant::now();
        let batch = make_batch(step, cfg, &pixels, total_pixels);
        let net = BatchNet::new(&field.layout, &field.params, isa);
        let f = &field;
        let above_ground = cfg.background == BackgroundMode::LearnedAboveGround;
        let env = background.as_ref().map(|b| Behind { map: &b.map, unmasked: &unmasked, above_ground });
        let blocks: Vec<Block> = batch
            .par_chunks(RAYS_PER_BLOCK)
            .map_init(Workspace::default, |ws, rays| train_block(f, views, env, &net, rays, batch.len(), ws))
            .collect();
        // Sums in block order, whatever thread computed each block.
        let loss = (blocks.iter().map(|b| b.loss).sum::<f64>() / batch.len() as f64) as f32;
        let nsamples = blocks.iter().map(|b| b.samples).sum();
        let mut dense = vec![0.0f32; net.grad_len()];
        for b in &blocks {
            dense.iter_mut().zip(&b.grads).for_each(|(a, g)| *a += g);
        }
        let mut layer_grad = vec![0.0f32; n - grid_len];
        net.add_to_flat(&dense, &mut layer_grad, grid_len);
        let parts: Vec<(&[[f32; 3]], &[f32])> = blocks.iter().map(|b| (&b.positions[..], &b.d_enc[..])).collect();
        grid.scatter(&net, &parts);
        let adam = AdamStep::new(step, cfg.lr);
        let (tables, layers) = field.params.split_at_mut(grid_len);
        let (m_tables, m_layers) = m.split_at_mut(grid_len);
        let (v_tables, v_layers) = v.split_at_mut(grid_len);
        grid.adam(tables, m_tables, v_tables, &adam);
        if let Some(bg) = background.as_mut() {
            let mut env_grads = vec![[0.0f32; 3]; bg.map.logits.len()];
            for b in &blocks {
                for (acc, g) in env_grads.iter_mut().zip(&b.env_grads) {
                    (0..3).for_each(|k| acc[k] += g[k]);
                }
            }
            bg.step(&adam, &env_grads);
        }
        for (i, &g) in layer_grad.iter().enumerate() {
            if g == 0.0 && m_layers[i] == 0.0 {
                continue;
            }
            adam.apply(&mut layers[i], &mut m_layers[i], &mut v_layers[i], g);
        }
        if step + 1 >= cfg.occupancy_warmup && (step + 1) % cfg.occupancy_every == 0 {
            let march = field.march;
            field.occupancy.update(&field.layout, &field.params, cfg.seed ^ step as u64, march.step, OCCUPANCY_DECAY, OCCUPANCY_THRESHOLD);
            field.occupancy.keep_within(&hull);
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
        if reached_target(&history, cfg.target_psnr) {
            break;
        }
    }
    field.background = background.map(|b| b.map);
    (field, history)
}

/// The learned background, and which views see it (those without masks).
#[derive(Clone, Copy)]
struct Behind<'a> {
    map: &'a EnvironmentMap,
    unmasked: &'a [bool],
    /// Only rays that do not leave through the box's bottom see the map.
    above_ground: bool,
}

/// What one block of rays contributes to a step.
struct Block {
    loss: f64,
    samples: usize,
    /// The dense layers' gradient ([`BatchNet::grad_len`] values).
    grads: Vec<f32>,
    /// Every sample's position in [0, 1]^3 and its encoding gradient, for the table scatter.
    positions: Vec<[f32; 3]>,
    d_enc: Vec<f32>,
    /// The learned background's gradient, one per texel (empty without one).
    env_grads: Vec<[f32; 3]>,
}

/// Samples the network sees at once: whole rays, up to about this many, so a tile's forward
/// state (~1.2 KB a sample) stays in a core's L2 cache between the forward and backward pass.
pub const TILE_SAMPLES: usize = 768;

/// A thread's buffers, reused from tile to tile.
#[derive(Default)]
struct Workspace {
    tape: Tape,
    back: BackScratch,
    marched: Vec<(f32, f32)>,
    /// The tile: its rays and samples.
    rays: Vec<TileRay>,
    positions: Vec<[f32; 3]>,
    dirs: Vec<[f32; 3]>,
    deltas: Vec<f32>,
    d_sigma: Vec<f32>,
    d_rgb: Vec<[f32; 3]>,
    d_enc: Vec<f32>,
    ds: Vec<f32>,
    dc: Vec<[f32; 3]>,
}

/// A ray of a tile: its view and pixel, its background (`None`: the learned one, along `dir`),
/// and where its samples sit in the tile.
struct TileRay {
    view: usize,
    pixel: usize,
    background: Option<[f32; 3]>,
    dir: [f32; 3],
    first: usize,
    len: usize,
}

/// Marches a block's rays and trains on them tile by tile: the network over a tile's samples
/// at once, each ray composited, the loss (MSE over the whole batch of `batch_len` rays)
/// back-propagated into the block's gradient.
fn train_block(
    field: &Field,
    views: &[View],
    env: Option<Behind<'_>>,
    net: &BatchNet,
    rays: &[(usize, usize, [f32; 3])],
    batch_len: usize,
    ws: &mut Workspace,
) -> Block {
    let mut block = Block {
        loss: 0.0,
        samples: 0,
        grads: vec![0.0; net.grad_len()],
        positions: Vec::new(),
        d_enc: Vec::new(),
        env_grads: env.map_or_else(Vec::new, |e| vec![[0.0; 3]; e.map.logits.len()]),
    };
    for &(vi, k, bg) in rays {
        let view = &views[vi];
        let w = view.camera.intrinsics.width as usize;
        let uv = DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
        let (o, d) = field_ray(&field.transform, &view.camera, uv);
        // A photo's ray (a view without a mask, with a map behind it) stops once the grid
        // says it is opaque; a masked view's ray marches the hull its mask carved in full.
        let photo = env.is_some_and(|e| e.unmasked[vi]);
        let opaque_at = if photo && env.is_some_and(|e| e.above_ground) { GRID_OPAQUE_DEPTH } else { f32::INFINITY };
        march_until(o, d, &field.march, &field.occupancy, opaque_at, &mut ws.marched);
        if !ws.rays.is_empty() && ws.positions.len() + ws.marched.len() > TILE_SAMPLES {
            train_tile(field, views, env, net, batch_len, ws, &mut block);
        }
        let learned = env.is_some_and(|e| e.unmasked[vi] && !(e.above_ground && leaves_through_bottom(o, d)));
        ws.rays.push(TileRay {
            view: vi,
            pixel: k,
            background: (!learned).then_some(bg),
            dir: d,
            first: ws.positions.len(),
            len: ws.marched.len(),
        });
        for &(t, dt) in &ws.marched {
            let p = [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
            ws.positions.push([(p[0] + 1.0) * 0.5, (p[1] + 1.0) * 0.5, (p[2] + 1.0) * 0.5]);
            ws.dirs.push(d);
            ws.deltas.push(dt);
        }
    }
    if !ws.rays.is_empty() {
        train_tile(field, views, env, net, batch_len, ws, &mut block);
    }
    block
}

fn train_tile(
    field: &Field,
    views: &[View],
    env: Option<Behind<'_>>,
    net: &BatchNet,
    batch_len: usize,
    ws: &mut Workspace,
    block: &mut Block,
) {
    let n = ws.positions.len();
    net.forward(&field.params, &ws.positions, &ws.dirs, &mut ws.tape);
    ws.d_sigma.resize(n, 0.0);
    ws.d_rgb.resize(n, [0.0; 3]);
    let scale = 2.0 / (3.0 * batch_len as f32);
    for ray in &ws.rays {
        let (a, len) = (ray.first, ray.len);
        let (sig, col, del) = (&ws.tape.sigma[a..a + len], &ws.tape.rgb[a..a + len], &ws.deltas[a..a + len]);
        let learned = ray.background.is_none().then_some(env).flatten();
        let bg = match (ray.background, learned) {
            (Some(bg), _) => bg,
            (None, Some(e)) => e.map.color(ray.dir),
            (None, None) => [0.0; 3],
        };
        let comp = composite(sig, col, del, bg);
        let target = target(views[ray.view].rgba[ray.pixel], bg);
        let mut d_color = [0.0f32; 3];
        for c in 0..3 {
            let e = comp.color[c] - target[c];
            block.loss += (e * e) as f64 / 3.0;
            d_color[c] = scale * e;
        }
        if let Some(e) = learned {
            // The background shows through what the field leaves transparent.
            e.map.backward(ray.dir, d_color.map(|g| g * comp.t_end), &mut block.env_grads);
        }
        composite_backward(&comp, col, del, d_color, &mut ws.ds, &mut ws.dc);
        ws.d_sigma[a..a + len].copy_from_slice(&ws.ds);
        ws.d_rgb[a..a + len].copy_from_slice(&ws.dc);
    }
    net.backward(&ws.tape, &ws.d_sigma[..n], &ws.d_rgb[..n], &mut block.grads, &mut ws.d_enc, &mut ws.back);
    block.samples += n;
    block.positions.extend_from_slice(&ws.positions);
    block.d_enc.extend_from_slice(&ws.d_enc);
    ws.rays.clear();
    ws.positions.clear();
    ws.dirs.clear();
    ws.deltas.clear();
}

/// Every pixel's field-space ray of a view, row by row.
pub fn view_rays(field: &Field, camera: &Camera) -> Vec<([f32; 3], [f32; 3])> {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| field_ray(&field.transform, camera, DVec2::new(x as f64 + 0.5, y as f64 + 0.5)))
        .collect()
}

/// Renders rays on the CPU backend.
pub fn render_rays(field: &Field, rays: &[([f32; 3], [f32; 3])], bg: [f32; 3]) -> Vec<RayResult> {
    rays.par_chunks(256)
        .map_init(
            || (SampleCache::new(&field.layout), Vec::new()),
            |(cache, samples), chunk| chunk.iter().map(|(o, d)| field.render_ray(*o, *d, bg, cache, samples)).collect::<Vec<_>>(),
        )
        .flatten_iter()
        .collect()
}

/// A view's colour, opacity and median depth (world distance from the camera centre, 0 where
/// the opacity stays below one half) from its rendered rays.
pub fn view_images(field: &Field, results: &[RayResult]) -> (Vec<[f32; 3]>, Vec<f32>, Vec<f32>) {
    let color = results.iter().map(|r| r.color).collect();
    let opacity = results.iter().map(|r| r.opacity).collect();
    let depth = results.iter().map(|r| r.median.map_or(0.0, |t| field.transform.length_to_world(t as f64) as f32)).collect();
    (color, opacity, depth)
}

/// Renders a full view on the CPU backend: colour over a background, opacity, and median depth
/// (world distance from the camera centre, 0 where the opacity stays below one half).
pub fn render_view(field: &Field, camera: &Camera, bg: [f32; 3]) -> (Vec<[f32; 3]>, Vec<f32>, Vec<f32>) {
    view_images(field, &render_rays(field, &view_rays(field, camera), bg))
}

#[cfg(test)]
pub(crate) mod tests;
