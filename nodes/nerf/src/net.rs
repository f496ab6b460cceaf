//! The radiance field's network on the CPU: a multiresolution hash-grid encoding, a density MLP
//! and a view-dependent colour MLP on a spherical-harmonics direction encoding, with hand-written
//! backward passes. All parameters live in one flat `f32` vector (see [`Layout`]) so one Adam
//! step updates everything.

use serde::{Deserialize, Serialize};

/// Sizes of the field. Defaults are nerfacto's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldConfig {
    pub levels: usize,
    pub features: usize,
    pub log2_table: u32,
    pub base_res: u32,
    pub max_res: u32,
    pub hidden: usize,
    pub geo_features: usize,
}

impl Default for FieldConfig {
    fn default() -> Self {
        Self { levels: 16, features: 2, log2_table: 19, base_res: 16, max_res: 2048, hidden: 64, geo_features: 15 }
    }
}

/// Real spherical harmonics of degree 4 (16 coefficients) of a unit direction.
pub const SH_COEFFS: usize = 16;

pub fn sh4(d: [f32; 3], out: &mut [f32; SH_COEFFS]) {
    let [x, y, z] = d;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    out[0] = 0.282_094_8;
    out[1] = -0.488_602_5 * y;
    out[2] = 0.488_602_5 * z;
    out[3] = -0.488_602_5 * x;
    out[4] = 1.092_548_4 * x * y;
    out[5] = -1.092_548_4 * y * z;
    out[6] = 0.315_391_57 * (3.0 * zz - 1.0);
    out[7] = -1.092_548_4 * x * z;
    out[8] = 0.546_274_2 * (xx - yy);
    out[9] = -0.590_043_6 * y * (3.0 * xx - yy);
    out[10] = 2.890_611_4 * x * y * z;
    out[11] = -0.457_045_8 * y * (5.0 * zz - 1.0);
    out[12] = 0.373_176_33 * z * (5.0 * zz - 3.0);
    out[13] = -0.457_045_8 * x * (5.0 * zz - 1.0);
    out[14] = 1.445_305_7 * z * (xx - yy);
    out[15] = -0.590_043_6 * x * (xx - 3.0 * yy);
}

/// Where each parameter block sits in the flat parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub cfg: FieldConfig,
    pub table: usize,
    pub level_res: Vec<u32>,
    /// Offsets of the hash tables (per level, `table * features` floats each).
    pub grid: usize,
    pub enc_dim: usize,
    pub d1: Dense,
    pub d2: Dense,
    pub c1: Dense,
    pub c2: Dense,
    pub c3: Dense,
    pub total: usize,
}

/// A dense layer's place in the parameter vector: weights `[out][in]` then biases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dense {
    pub inputs: usize,
    pub outputs: usize,
    pub offset: usize,
}

impl Dense {
    fn size(&self) -> usize {
        self.inputs * self.outputs + self.outputs
    }

    /// y = W x + b.
    pub fn forward(&self, p: &[f32], x: &[f32], y: &mut [f32]) {
        let w = &p[self.offset..self.offset + self.inputs * self.outputs];
        let b = &p[self.offset + self.inputs * self.outputs..self.offset + self.size()];
        for (o, yo) in y.iter_mut().enumerate().take(self.outputs) {
            let row = &w[o * self.inputs..(o + 1) * self.inputs];
            let mut acc = b[o];
            for (wi, xi) in row.iter().zip(x) {
                acc += wi * xi;
            }
            *yo = acc;
        }
    }

    /// Accumulates dW, db into `g` and writes dx (if given).
    pub fn backward(&self, p: &[f32], x: &[f32], dy: &[f32], g: &mut [f32], dx: Option<&mut [f32]>) {
        let n = self.inputs;
        let wo = self.offset;
        let bo = self.offset + n * self.outputs;
        for (o, &d) in dy.iter().enumerate().take(self.outputs) {
            if d == 0.0 {
                continue;
            }
            let gw = &mut g[wo + o * n..wo + (o + 1) * n];
            for (gwi, xi) in gw.iter_mut().zip(x) {
                *gwi += d * xi;
            }
            g[bo + o] += d;
        }
        if let Some(dx) = dx {
            dx.iter_mut().for_each(|v| *v = 0.0);
            let w = &p[wo..wo + n * self.outputs];
            for (o, &d) in dy.iter().enumerate().take(self.outputs) {
                if d == 0.0 {
                    continue;
                }
                for (dxi, wi) in dx.iter_mut().zip(&w[o * n..(o + 1) * n]) {
                    *dxi += d * wi;
                }
            }
        }
    }
}

impl Layout {
    pub fn new(cfg: &FieldConfig) -> Self {
        let table = 1usize << cfg.log2_table;
        let b = if cfg.levels > 1 { ((cfg.max_res as f64).ln() - (cfg.base_res as f64).ln()) / (cfg.levels - 1) as f64 } else { 0.0 };
        let level_res = (0..cfg.levels).map(|l| ((cfg.base_res as f64) * (b * l as f64).exp()).floor() as u32).collect();
        let enc_dim = cfg.levels * cfg.features;
        let mut off = cfg.levels * table * cfg.features;
        let mut dense = |inputs: usize, outputs: usize| {
            let d = Dense { inputs, outputs, offset: off };
            off += d.size();
            d
        };
        let d1 = dense(enc_dim, cfg.hidden);
        let d2 = dense(cfg.hidden, 1 + cfg.geo_features);
        let c1 = dense(SH_COEFFS + cfg.geo_features, cfg.hidden);
        let c2 = dense(cfg.hidden, cfg.hidden);
        let c3 = dense(cfg.hidden, 3);
        Self { cfg: cfg.clone(), table, level_res, grid: 0, enc_dim, d1, d2, c1, c2, c3, total: off }
    }

    /// Initial parameters: tables uniform in ±1e-4, layers Xavier-uniform, biases 0.
    pub fn init(&self, seed: u64) -> Vec<f32> {
        let mut rng = Rng::new(seed);
        let mut p = vec![0.0f32; self.total];
        for v in &mut p[..self.cfg.levels * self.table * self.cfg.features] {
            *v = (rng.f32() * 2.0 - 1.0) * 1e-4;
        }
        for d in [self.d1, self.d2, self.c1, self.c2, self.c3] {
            let a = (6.0 / (d.inputs + d.outputs) as f32).sqrt();
            for v in &mut p[d.offset..d.offset + d.inputs * d.outputs] {
                *v = (rng.f32() * 2.0 - 1.0) * a;
            }
        }
        p
    }
}

/// The corners and weights of one point's trilinear lookups, kept for the backward pass.
#[derive(Debug, Clone)]
pub struct GridCache {
    pub idx: Vec<u32>,
    pub w: Vec<f32>,
}

const PRIMES: [u32; 3] = [1, 2_654_435_761, 805_459_861];

impl Layout {
    /// Hash-grid features of a point in [0, 1]^3.
    pub fn encode(&self, p: &[f32], x: [f32; 3], out: &mut [f32], cache: &mut GridCache) {
        let f = self.cfg.features;
        cache.idx.clear();
        cache.w.clear();
        for (l, &res) in self.level_res.iter().enumerate() {
            let scale = res as f32;
            let pos = [x[0] * scale, x[1] * scale, x[2] * scale];
            let base = [pos[0].floor(), pos[1].floor(), pos[2].floor()];
            let frac = [pos[0] - base[0], pos[1] - base[1], pos[2] - base[2]];
            let bi = [base[0] as i64, base[1] as i64, base[2] as i64];
            let dense = ((res as usize) + 1).pow(3) <= self.table;
            let level_off = l * self.table * f;
            let mut acc = [0.0f32; 8];
            for c in 0..8u32 {
                let o = [(c & 1) as i64, ((c >> 1) & 1) as i64, ((c >> 2) & 1) as i64];
                let g = [bi[0] + o[0], bi[1] + o[1], bi[2] + o[2]];
                let w = (if o[0] == 1 { frac[0] } else { 1.0 - frac[0] })
                    * (if o[1] == 1 { frac[1] } else { 1.0 - frac[1] })
                    * (if o[2] == 1 { frac[2] } else { 1.0 - frac[2] });
                let cell = if dense {
                    let r = res as i64 + 1;
                    (g[0].clamp(0, r - 1) + r * (g[1].clamp(0, r - 1) + r * g[2].clamp(0, r - 1))) as usize
                } else {
                    ((g[0] as u32).wrapping_mul(PRIMES[0]) ^ (g[1] as u32).wrapping_mul(PRIMES[1]) ^ (g[2] as u32).wrapping_mul(PRIMES[2]))
                        as usize
                        % self.table
                };
                let at = level_off + cell * f;
                for k in 0..f {
                    acc[k] += w * p[at + k];
                }
                cache.idx.push(at as u32);
                cache.w.push(w);
            }
            out[l * f..(l + 1) * f].copy_from_slice(&acc[..f]);
        }
    }

    /// Scatters feature gradients into the tables.
    pub fn encode_backward(&self, cache: &GridCache, d_out: &[f32], g: &mut [f32]) {
        let f = self.cfg.features;
        for l in 0..self.cfg.levels {
            for c in 0..8 {
                let k = l * 8 + c;
                let at = cache.idx[k] as usize;
                let w = cache.w[k];
                for j in 0..f {
                    g[at + j] += w * d_out[l * f + j];
                }
            }
        }
    }
}

/// Forward state of one sample, kept for its backward pass.
#[derive(Debug, Clone)]
pub struct SampleCache {
    grid: GridCache,
    enc: Vec<f32>,
    h1: Vec<f32>,
    dens_out: Vec<f32>,
    cin: Vec<f32>,
    c1: Vec<f32>,
    c2: Vec<f32>,
    rgb: [f32; 3],
    pub sigma: f32,
}

impl SampleCache {
    pub fn new(l: &Layout) -> Self {
        let h = l.cfg.hidden;
        Self {
            grid: GridCache { idx: Vec::with_capacity(l.cfg.levels * 8), w: Vec::with_capacity(l.cfg.levels * 8) },
            enc: vec![0.0; l.enc_dim],
            h1: vec![0.0; h],
            dens_out: vec![0.0; 1 + l.cfg.geo_features],
            cin: vec![0.0; SH_COEFFS + l.cfg.geo_features],
            c1: vec![0.0; h],
            c2: vec![0.0; h],
            rgb: [0.0; 3],
            sigma: 0.0,
        }
    }
}

/// Scratch buffers for backward passes.
pub struct Scratch {
    d_h1: Vec<f32>,
    d_dens: Vec<f32>,
    d_enc: Vec<f32>,
    d_cin: Vec<f32>,
    d_c1: Vec<f32>,
    d_c2: Vec<f32>,
}

impl Scratch {
    pub fn new(l: &Layout) -> Self {
        let h = l.cfg.hidden;
        Self {
            d_h1: vec![0.0; h],
            d_dens: vec![0.0; 1 + l.cfg.geo_features],
            d_enc: vec![0.0; l.enc_dim],
            d_cin: vec![0.0; SH_COEFFS + l.cfg.geo_features],
            d_c1: vec![0.0; h],
            d_c2: vec![0.0; h],
        }
    }
}

/// exp with its argument clamped (nerfacto's truncated exponential).
fn trunc_exp(x: f32) -> f32 {
    x.clamp(-15.0, 15.0).exp()
}

fn relu_inplace(v: &mut [f32]) {
    v.iter_mut().for_each(|x| *x = x.max(0.0));
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl Layout {
    /// Density only (occupancy updates, depth): position in [0, 1]^3.
    pub fn density(&self, p: &[f32], x: [f32; 3], c: &mut SampleCache) -> f32 {
        self.encode(p, x, &mut c.enc, &mut c.grid);
        self.d1.forward(p, &c.enc, &mut c.h1);
        relu_inplace(&mut c.h1);
        self.d2.forward(p, &c.h1, &mut c.dens_out);
        c.sigma = trunc_exp(c.dens_out[0]);
        c.sigma
    }

    /// Density and colour of a sample at `x` in [0, 1]^3 seen along unit direction `dir`.
    pub fn forward(&self, p: &[f32], x: [f32; 3], dir: [f32; 3], c: &mut SampleCache) -> (f32, [f32; 3]) {
        let sigma = self.density(p, x, c);
        let mut sh = [0.0f32; SH_COEFFS];
        sh4(dir, &mut sh);
        c.cin[..SH_COEFFS].copy_from_slice(&sh);
        c.cin[SH_COEFFS..].copy_from_slice(&c.dens_out[1..]);
        self.c1.forward(p, &c.cin, &mut c.c1);
        relu_inplace(&mut c.c1);
        self.c2.forward(p, &c.c1, &mut c.c2);
        relu_inplace(&mut c.c2);
        let mut o = [0.0f32; 3];
        self.c3.forward(p, &c.c2, &mut o);
        c.rgb = [sigmoid(o[0]), sigmoid(o[1]), sigmoid(o[2])];
        (sigma, c.rgb)
    }

    /// Backward from dL/dσ and dL/drgb of one sample; accumulates into `g`.
    pub fn backward(&self, p: &[f32], c: &SampleCache, d_sigma: f32, d_rgb: [f32; 3], g: &mut [f32], s: &mut Scratch) {
        // Colour head.
        let d_o = [d_rgb[0] * c.rgb[0] * (1.0 - c.rgb[0]), d_rgb[1] * c.rgb[1] * (1.0 - c.rgb[1]), d_rgb[2] * c.rgb[2] * (1.0 - c.rgb[2])];
        self.c3.backward(p, &c.c2, &d_o, g, Some(&mut s.d_c2));
        for (d, h) in s.d_c2.iter_mut().zip(&c.c2) {
            if *h <= 0.0 {
                *d = 0.0;
            }
        }
        self.c2.backward(p, &c.c1, &s.d_c2, g, Some(&mut s.d_c1));
        for (d, h) in s.d_c1.iter_mut().zip(&c.c1) {
            if *h <= 0.0 {
                *d = 0.0;
            }
        }
        self.c1.backward(p, &c.cin, &s.d_c1, g, Some(&mut s.d_cin));
        // Density head: dσ/dx = exp(x) inside the clamp, 0 outside.
        let x0 = c.dens_out[0];
        s.d_dens[0] = if (-15.0..=15.0).contains(&x0) { d_sigma * c.sigma } else { 0.0 };
        s.d_dens[1..].copy_from_slice(&s.d_cin[SH_COEFFS..]);
        self.d2.backward(p, &c.h1, &s.d_dens, g, Some(&mut s.d_h1));
        for (d, h) in s.d_h1.iter_mut().zip(&c.h1) {
            if *h <= 0.0 {
                *d = 0.0;
            }
        }
        self.d1.backward(p, &c.enc, &s.d_h1, g, Some(&mut s.d_enc));
        self.encode_backward(&c.grid, &s.d_enc, g);
    }

    /// The same layout, described for the GPU kernels.
    pub fn gpu_desc(&self) -> n2p_nerf_gpu::NetDesc {
        n2p_nerf_gpu::NetDesc {
            levels: self.cfg.levels as u32,
            features: self.cfg.features as u32,
            table: self.table as u32,
            level_res: self.level_res.clone(),
            hidden: self.cfg.hidden as u32,
            geo: self.cfg.geo_features as u32,
            enc_dim: self.enc_dim as u32,
            d1: self.d1.offset as u32,
            d2: self.d2.offset as u32,
            c1: self.c1.offset as u32,
            c2: self.c2.offset as u32,
            c3: self.c3.offset as u32,
            total: self.total as u32,
        }
    }

    /// Multiply-adds of one sample's forward pass (for throughput figures).
    pub fn forward_macs(&self) -> usize {
        [self.d1, self.d2, self.c1, self.c2, self.c3].iter().map(|d| d.inputs * d.outputs).sum::<usize>()
            + self.cfg.levels * 8 * self.cfg.features
    }
}

/// A small deterministic generator (PCG-style LCG with xorshift output).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03)
    }

    pub fn u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let x = self.0;
        (x ^ (x >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9) ^ (x >> 32)
    }

    pub fn f32(&mut self) -> f32 {
        (self.u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Layout {
        Layout::new(&FieldConfig { levels: 3, features: 2, log2_table: 6, base_res: 2, max_res: 9, hidden: 8, geo_features: 3 })
    }

    /// A scalar loss of a sample's outputs, for finite differences.
    fn loss(l: &Layout, p: &[f32], x: [f32; 3], d: [f32; 3]) -> f32 {
        let mut c = SampleCache::new(l);
        let (s, rgb) = l.forward(p, x, d, &mut c);
        0.3 * s + 0.7 * rgb[0] - 0.2 * rgb[1] + 0.5 * rgb[2] * rgb[2]
    }

    #[test]
    fn backward_matches_finite_differences_for_every_parameter_block() {
        let l = tiny();
        let mut p = l.init(3);
        // Larger table values, so hash-grid gradients are visible at f32 precision.
        let mut rng = Rng::new(9);
        for v in &mut p[..l.cfg.levels * l.table * l.cfg.features] {
            *v = rng.f32() - 0.5;
        }
        let x = [0.31, 0.62, 0.47];
        let d = {
            let v = [0.3f32, -0.5, 0.81];
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        };
        let mut c = SampleCache::new(&l);
        let (_, rgb) = l.forward(&p, x, d, &mut c);
        let mut g = vec![0.0f32; l.total];
        let mut s = Scratch::new(&l);
        l.backward(&p, &c, 0.3, [0.7, -0.2, 1.0 * rgb[2]], &mut g, &mut s);
        // Check a spread of parameters in every block: tables (touched entries), each layer.
        let mut checked = 0;
        let touched: Vec<usize> = c.grid.idx.iter().map(|i| *i as usize).collect();
        let mut candidates: Vec<usize> = touched.iter().flat_map(|i| [*i, *i + 1]).collect();
        for dense in [l.d1, l.d2, l.c1, l.c2, l.c3] {
            candidates.extend((0..dense.inputs * dense.outputs + dense.outputs).step_by(7).map(|k| dense.offset + k));
        }
        for &i in &candidates {
            let h = 1e-2f32;
            let mut pp = p.clone();
            pp[i] += h;
            let up = loss(&l, &pp, x, d);
            pp[i] -= 2.0 * h;
            let down = loss(&l, &pp, x, d);
            let fd = (up - down) / (2.0 * h);
            let tol = 2e-3 + 2e-2 * fd.abs().max(g[i].abs());
            assert!((fd - g[i]).abs() < tol, "param {i}: analytic {} vs finite difference {fd}", g[i]);
            checked += 1;
        }
        assert!(checked > 50);
    }

    #[test]
    fn hash_grid_interpolation_is_trilinear_and_its_weights_sum_to_one() {
        let l = tiny();
        let p = l.init(1);
        let mut out = vec![0.0; l.enc_dim];
        let mut cache = GridCache { idx: Vec::new(), w: Vec::new() };
        l.encode(&p, [0.25, 0.5, 0.75], &mut out, &mut cache);
        for lvl in 0..l.cfg.levels {
            let s: f32 = cache.w[lvl * 8..lvl * 8 + 8].iter().sum();
            assert!((s - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn spherical_harmonics_are_orthonormal_on_the_sphere() {
        // Monte Carlo over a Fibonacci sphere: <Y_i, Y_j> = delta_ij.
        let n = 20000;
        let mut gram = [[0.0f64; SH_COEFFS]; SH_COEFFS];
        for k in 0..n {
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = k as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let mut y = [0.0f32; SH_COEFFS];
            sh4([(r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32], &mut y);
            for i in 0..SH_COEFFS {
                for j in 0..SH_COEFFS {
                    gram[i][j] += y[i] as f64 * y[j] as f64 * 4.0 * std::f64::consts::PI / n as f64;
                }
            }
        }
        for (i, row) in gram.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-2, "<Y{i}, Y{j}> = {v}");
            }
        }
    }
}
