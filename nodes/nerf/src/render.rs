//! Ray marching through the field box with an occupancy grid, and volume rendering with its
//! backward pass. Field space: the box [-1, 1]^3; the network sees positions mapped to [0, 1]^3.

use serde::{Deserialize, Serialize};

use super::batch::{BatchNet, Tape};
use super::net::{Layout, Rng};
use super::simd::Isa;

/// The occupancy update's decay of each cell's maximum density, and the opacity over one
/// marching step above which a cell counts as occupied (Instant-NGP's).
pub const OCCUPANCY_DECAY: f32 = 0.95;
pub const OCCUPANCY_THRESHOLD: f32 = 0.01;

/// Which cells of the box may hold density; updated during training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Occupancy {
    pub res: usize,
    /// Decayed maximum density seen per cell.
    pub density: Vec<f32>,
    pub occupied: Vec<bool>,
}

impl Occupancy {
    /// Every cell occupied: training starts by looking everywhere.
    pub fn full(res: usize) -> Self {
        Self { res, density: vec![f32::MAX; res * res * res], occupied: vec![true; res * res * res] }
    }

    fn cell(&self, u: [f32; 3]) -> Option<usize> {
        let r = self.res as f32;
        let c = [u[0] * r, u[1] * r, u[2] * r];
        if c.iter().any(|v| *v < 0.0 || *v >= r) {
            return None;
        }
        Some(c[0] as usize + self.res * (c[1] as usize + self.res * c[2] as usize))
    }

    /// Leaves occupied only the cells `keep` holds (the same indexing): what a renderer then
    /// marches, every backend alike.
    pub fn restrict(&mut self, keep: &[bool]) {
        for ((occupied, density), keep) in self.occupied.iter_mut().zip(self.density.iter_mut()).zip(keep) {
            if !keep {
                *occupied = false;
                *density = 0.0;
            }
        }
    }

    pub fn is_occupied(&self, u: [f32; 3]) -> bool {
        self.cell(u).is_some_and(|c| self.occupied[c])
    }

    /// One random point inside every cell, in [0, 1]^3 (the same for every backend).
    pub fn sample_points(&self, rng_seed: u64) -> Vec<[f32; 3]> {
        let res = self.res;
        (0..res * res * res)
            .map(|i| {
                let mut rng = Rng::new(rng_seed ^ (i as u64).wrapping_mul(0x2545_F491_4F6C_DD1D));
                let (x, y, z) = (i % res, (i / res) % res, i / (res * res));
                [(x as f32 + rng.f32()) / res as f32, (y as f32 + rng.f32()) / res as f32, (z as f32 + rng.f32()) / res as f32]
            })
            .collect()
    }

    /// Re-estimates every cell's density at a random point inside it (decayed maximum, as
    /// Instant-NGP), and marks cells whose opacity over one marching step exceeds `threshold`.
    pub fn update(&mut self, layout: &Layout, params: &[f32], rng_seed: u64, step: f32, decay: f32, threshold: f32) {
        use rayon::prelude::*;
        let points = self.sample_points(rng_seed);
        let net = BatchNet::new(layout, params, Isa::detect());
        let fresh: Vec<f32> =
            points.par_chunks(4096).map_init(Tape::default, |tape, chunk| net.density(params, chunk, tape)).flatten_iter().collect();
        self.apply(&fresh, step, decay, threshold);
    }

    /// Folds fresh per-cell densities (at [`Occupancy::sample_points`]) into the grid.
    pub fn apply(&mut self, fresh: &[f32], step: f32, decay: f32, threshold: f32) {
        for (i, &f) in fresh.iter().enumerate() {
            let old = if self.density[i] == f32::MAX { 0.0 } else { self.density[i] * decay };
            self.density[i] = old.max(f);
            self.occupied[i] = 1.0 - (-self.density[i] * step).exp() > threshold;
        }
    }

    /// Empties every cell outside `hull` (one flag per cell): cells the masks showed empty stay
    /// empty whatever an update measures there (an untrained network has density everywhere).
    pub fn keep_within(&mut self, hull: &[bool]) {
        for (o, inside) in self.occupied.iter_mut().zip(hull) {
            *o &= inside;
        }
    }

    pub fn fraction_occupied(&self) -> f32 {
        self.occupied.iter().filter(|o| **o).count() as f32 / self.occupied.len() as f32
    }
}

/// Entry and exit distances of a ray through [-1, 1]^3.
pub fn ray_box(o: [f32; 3], d: [f32; 3]) -> Option<(f32, f32)> {
    let mut t0 = f32::NEG_INFINITY;
    let mut t1 = f32::INFINITY;
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if o[a].abs() > 1.0 {
                return None;
            }
            continue;
        }
        let (mut ta, mut tb) = ((-1.0 - o[a]) / d[a], (1.0 - o[a]) / d[a]);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    (t0 <= t1).then_some((t0, t1))
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarchConfig {
    pub near: f32,
    pub far: f32,
    /// Step length in field units.
    pub step: f32,
    pub max_samples: usize,
}

/// Sample distances (step midpoints) and lengths along a unit-direction ray, in occupied cells.
pub fn march(o: [f32; 3], d: [f32; 3], cfg: &MarchConfig, occ: &Occupancy, out: &mut Vec<(f32, f32)>) {
    march_until(o, d, cfg, occ, f32::INFINITY, out);
}

/// The optical depth, summed from the occupancy grid's densities, past which a photo's ray
/// ([`march_until`]) stops: the grid holds each cell's decayed maximum, which overstates the
/// density a ray meets there, so this is far past where the field's own transmittance is
/// negligible (e^-9 is 1e-4, where rendering stops).
pub const GRID_OPAQUE_DEPTH: f32 = 40.0;

/// As [`march`], stopping once the occupancy grid's densities along the ray (cells never
/// measured count nothing) add up to the optical depth `opaque_at`. A photo's rays cross an
/// opaque floor and what lies under it, which no gradient reaches; a masked view's rays stay
/// inside the hull its mask carved and march in full.
pub fn march_until(o: [f32; 3], d: [f32; 3], cfg: &MarchConfig, occ: &Occupancy, opaque_at: f32, out: &mut Vec<(f32, f32)>) {
    out.clear();
    let Some((b0, b1)) = ray_box(o, d) else { return };
    let (t0, t1) = (b0.max(cfg.near), b1.min(cfg.far));
    let mut t = t0 + 0.5 * cfg.step;
    let mut optical_depth = 0.0f32;
    while t < t1 && out.len() < cfg.max_samples && optical_depth <= opaque_at {
        let p = [o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t];
        let u = [(p[0] + 1.0) * 0.5, (p[1] + 1.0) * 0.5, (p[2] + 1.0) * 0.5];
        if let Some(c) = occ.cell(u).filter(|&c| occ.occupied[c]) {
            out.push((t, cfg.step));
            let density = occ.density[c];
            if density != f32::MAX {
                optical_depth += density * cfg.step;
            }
        }
        t += cfg.step;
    }
}

/// Front-to-back compositing over a background colour.
#[derive(Debug, Clone, Default)]
pub struct Composite {
    pub color: [f32; 3],
    pub weights: Vec<f32>,
    /// Transmittance after each sample.
    pub after: Vec<f32>,
    pub t_end: f32,
    pub opacity: f32,
}

pub fn composite(sigmas: &[f32], colors: &[[f32; 3]], deltas: &[f32], bg: [f32; 3]) -> Composite {
    let mut t = 1.0f32;
    let mut c = Composite { weights: Vec::with_capacity(sigmas.len()), after: Vec::with_capacity(sigmas.len()), ..Default::default() };
    for i in 0..sigmas.len() {
        let alpha = 1.0 - (-sigmas[i] * deltas[i]).exp();
        let w = t * alpha;
        for (acc, v) in c.color.iter_mut().zip(colors[i]) {
            *acc += w * v;
        }
        t *= 1.0 - alpha;
        c.weights.push(w);
        c.after.push(t);
    }
    c.t_end = t;
    c.opacity = 1.0 - t;
    for (acc, b) in c.color.iter_mut().zip(bg) {
        *acc += t * b;
    }
    c
}

/// dL/dσ_i and dL/dc_i from dL/dC: ∂C/∂c_i = w_i and
/// ∂C/∂σ_i = δ_i (T_{i+1} c_i − (C − Σ_{k≤i} w_k c_k)), where C includes the background.
pub fn composite_backward(
    c: &Composite,
    colors: &[[f32; 3]],
    deltas: &[f32],
    d_color: [f32; 3],
    d_sigma: &mut Vec<f32>,
    d_colors: &mut Vec<[f32; 3]>,
) {
    d_sigma.clear();
    d_colors.clear();
    let mut prefix = [0.0f32; 3];
    for i in 0..colors.len() {
        for k in 0..3 {
            prefix[k] += c.weights[i] * colors[i][k];
        }
        let mut ds = 0.0;
        for k in 0..3 {
            let remaining = c.color[k] - prefix[k];
            ds += d_color[k] * deltas[i] * (c.after[i] * colors[i][k] - remaining);
        }
        d_sigma.push(ds);
        d_colors.push([d_color[0] * c.weights[i], d_color[1] * c.weights[i], d_color[2] * c.weights[i]]);
    }
}

/// The distance of the first sample where the cumulative weight reaches 0.5, if it does.
pub fn median_depth(c: &Composite, ts: &[f32]) -> Option<f32> {
    let mut acc = 0.0;
    for (w, t) in c.weights.iter().zip(ts) {
        acc += w;
        if acc >= 0.5 {
            return Some(*t);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loss(s: &[f32], c: &[[f32; 3]], d: &[f32]) -> f32 {
        let out = composite(s, c, d, [0.2, 0.5, 0.9]);
        0.4 * out.color[0] - 1.1 * out.color[1] + 0.7 * out.color[2]
    }

    #[test]
    fn compositing_backward_matches_finite_differences() {
        let sigmas = vec![0.5f32, 3.0, 0.1, 8.0, 1.2];
        let colors = vec![[0.1f32, 0.9, 0.3], [0.8, 0.2, 0.4], [0.5, 0.5, 0.5], [0.9, 0.1, 0.7], [0.3, 0.6, 0.2]];
        let deltas = vec![0.1f32, 0.05, 0.2, 0.1, 0.15];
        let c = composite(&sigmas, &colors, &deltas, [0.2, 0.5, 0.9]);
        let (mut ds, mut dc) = (Vec::new(), Vec::new());
        composite_backward(&c, &colors, &deltas, [0.4, -1.1, 0.7], &mut ds, &mut dc);
        for i in 0..sigmas.len() {
            let h = 1e-3;
            let mut s = sigmas.clone();
            s[i] += h;
            let up = loss(&s, &colors, &deltas);
            s[i] -= 2.0 * h;
            let down = loss(&s, &colors, &deltas);
            let fd = (up - down) / (2.0 * h);
            assert!((fd - ds[i]).abs() < 1e-3, "sigma {i}: {} vs {fd}", ds[i]);
            for k in 0..3 {
                let mut cc = colors.clone();
                cc[i][k] += h;
                let up = loss(&sigmas, &cc, &deltas);
                cc[i][k] -= 2.0 * h;
                let down = loss(&sigmas, &cc, &deltas);
                let fd = (up - down) / (2.0 * h);
                assert!((fd - dc[i][k]).abs() < 1e-3, "colour {i}.{k}: {} vs {fd}", dc[i][k]);
            }
        }
        let total: f32 = c.weights.iter().sum();
        assert!((total + c.t_end - 1.0).abs() < 1e-6, "weights and transmittance sum to one");
    }

    #[test]
    fn median_depth_is_where_the_weight_reaches_half() {
        let c = composite(&[0.0, 100.0, 100.0], &[[0.0; 3]; 3], &[0.1, 0.1, 0.1], [1.0; 3]);
        assert_eq!(median_depth(&c, &[1.0, 2.0, 3.0]), Some(2.0));
        let empty = composite(&[0.0, 0.1], &[[0.0; 3]; 2], &[0.1, 0.1], [1.0; 3]);
        assert_eq!(median_depth(&empty, &[1.0, 2.0]), None);
    }

    #[test]
    fn rays_cross_the_box_where_expected() {
        assert_eq!(ray_box([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]), Some((4.0, 6.0)));
        assert_eq!(ray_box([3.0, 3.0, 5.0], [0.0, 0.0, -1.0]), None);
        let occ = Occupancy::full(4);
        let mut s = Vec::new();
        march([0.0, 0.0, 5.0], [0.0, 0.0, -1.0], &MarchConfig { near: 0.0, far: 100.0, step: 0.5, max_samples: 100 }, &occ, &mut s);
        assert_eq!(s.len(), 4);
        assert!((s[0].0 - 4.25).abs() < 1e-6);
    }

    #[test]
    fn a_photos_ray_stops_where_the_grid_says_it_is_opaque() {
        let cfg = MarchConfig { near: 0.0, far: 100.0, step: 0.1, max_samples: 100 };
        // A column of 4 cells along z; the third from the top is dense.
        let mut occ = Occupancy::full(4);
        occ.density = vec![0.5; 64];
        for c in 0..64 {
            if c / 16 == 1 {
                occ.density[c] = 1000.0;
            }
        }
        let (mut all, mut until) = (Vec::new(), Vec::new());
        march([0.1, 0.1, 5.0], [0.0, 0.0, -1.0], &cfg, &occ, &mut all);
        march_until([0.1, 0.1, 5.0], [0.0, 0.0, -1.0], &cfg, &occ, GRID_OPAQUE_DEPTH, &mut until);
        assert_eq!(all.len(), 20);
        // Down through the top two cells (10 samples at 0.5 * 0.1 each), then one sample of the
        // dense cell takes the depth to 100.5: that sample is the last.
        assert_eq!(until.len(), 11);
        assert_eq!(until[..], all[..11]);
        // Cells never measured (the starting grid) count nothing.
        march_until([0.1, 0.1, 5.0], [0.0, 0.0, -1.0], &cfg, &Occupancy::full(4), GRID_OPAQUE_DEPTH, &mut until);
        assert_eq!(until.len(), 20);
    }
}
