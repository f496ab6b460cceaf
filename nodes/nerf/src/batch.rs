//! The network over many samples at once, as the CPU backend trains and queries it: the hash-grid
//! encoding of a whole batch, then each dense layer as one matrix product on the SIMD kernels
//! ([`crate::simd`]), forward and backward. It computes what [`Layout::forward`] and
//! [`Layout::backward`] compute one sample at a time (those stay the reference the tests compare
//! against), with every layer padded to [`PAD`] columns and stored transposed as well, so the
//! kernels never meet a ragged edge.

use super::net::{Dense, Layout, SH_COEFFS, sh4};
use super::simd::{Init, Isa, Left, PAD, Then, gemm, padded};

/// One dense layer, padded: `wt` is `[in_p][out_p]` (forward), `w` is `[out_p][in_p]` (the
/// input gradient), zeros outside the real sizes.
#[derive(Debug, Clone)]
struct PaddedLayer {
    dense: Dense,
    in_p: usize,
    out_p: usize,
    wt: Vec<f32>,
    w: Vec<f32>,
    b: Vec<f32>,
    /// Where this layer's gradient starts in a dense-gradient buffer: `in_p * out_p` weight
    /// gradients (transposed) then `out_p` bias gradients.
    grad_offset: usize,
}

impl PaddedLayer {
    fn new(dense: Dense, params: &[f32], grad_offset: usize) -> Self {
        let (n_in, n_out) = (dense.inputs, dense.outputs);
        let (in_p, out_p) = (padded(n_in), padded(n_out));
        let mut wt = vec![0.0; in_p * out_p];
        let mut w = vec![0.0; out_p * in_p];
        let mut b = vec![0.0; out_p];
        for o in 0..n_out {
            for i in 0..n_in {
                let v = params[dense.offset + o * n_in + i];
                wt[i * out_p + o] = v;
                w[o * in_p + i] = v;
            }
            b[o] = params[dense.offset + n_in * n_out + o];
        }
        Self { dense, in_p, out_p, wt, w, b, grad_offset }
    }

    fn grad_len(&self) -> usize {
        self.in_p * self.out_p + self.out_p
    }

    /// `y = x W^T + b` for `n` rows, through a ReLU when asked.
    #[inline(always)]
    fn forward(&self, isa: Isa, x: &[f32], y: &mut [f32], n: usize, relu: bool) {
        let then = if relu { Then::Relu } else { Then::Store };
        gemm(
            isa,
            Left { data: x, row_stride: self.in_p, depth_stride: 1 },
            &self.wt,
            y,
            n,
            self.dense.inputs,
            self.out_p,
            Init::Bias(&self.b),
            then,
        );
    }

    /// Accumulates this layer's weight and bias gradients from inputs `x` and output gradients
    /// `dy`, and writes the input gradient into `dx` when asked: masked by the inputs' ReLU
    /// when `x` came out of one.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn backward(&self, isa: Isa, x: &[f32], dy: &[f32], n: usize, grads: &mut [f32], dx: Option<&mut [f32]>, x_relu: bool) {
        let (gw, gb) = grads[self.grad_offset..self.grad_offset + self.grad_len()].split_at_mut(self.in_p * self.out_p);
        // dW^T[i][o] += Σ_s x[s][i] dy[s][o]: the transpose of x is read in place.
        gemm(
            isa,
            Left { data: x, row_stride: 1, depth_stride: self.in_p },
            dy,
            gw,
            self.dense.inputs,
            n,
            self.out_p,
            Init::Accumulate,
            Then::Store,
        );
        for row in dy[..n * self.out_p].chunks_exact(self.out_p) {
            for (g, d) in gb.iter_mut().zip(row) {
                *g += d;
            }
        }
        if let Some(dx) = dx {
            let then = if x_relu { Then::KeepWherePositive(x) } else { Then::Store };
            gemm(
                isa,
                Left { data: dy, row_stride: self.out_p, depth_stride: 1 },
                &self.w,
                dx,
                n,
                self.dense.outputs,
                self.in_p,
                Init::Zero,
                then,
            );
        }
    }
}

/// The dense layers' parameters of one step, padded for the kernels. Built from the flat
/// parameter vector at the start of every step (the layers hold ~10^4 values).
#[derive(Debug, Clone)]
pub struct BatchNet {
    pub isa: Isa,
    layers: [PaddedLayer; 5],
    levels: Vec<Level>,
    features: usize,
    geo: usize,
    enc_p: usize,
    grad_len: usize,
}

/// One hash-grid level: its resolution and whether it is stored densely (no hashing).
#[derive(Debug, Clone, Copy)]
struct Level {
    res: u32,
    dense: bool,
    /// Entries in the level's table (a power of two).
    table: usize,
    offset: usize,
}

impl BatchNet {
    pub fn new(layout: &Layout, params: &[f32], isa: Isa) -> Self {
        let mut offset = 0;
        let mut layer = |d: Dense| {
            let l = PaddedLayer::new(d, params, offset);
            offset += l.grad_len();
            l
        };
        let layers = [layer(layout.d1), layer(layout.d2), layer(layout.c1), layer(layout.c2), layer(layout.c3)];
        let f = layout.cfg.features;
        let levels = layout
            .level_res
            .iter()
            .enumerate()
            .map(|(l, &res)| Level {
                res,
                dense: ((res as usize) + 1).pow(3) <= layout.table,
                table: layout.table,
                offset: l * layout.table * f,
            })
            .collect();
        Self { isa, layers, levels, features: f, geo: layout.cfg.geo_features, enc_p: padded(layout.enc_dim), grad_len: offset }
    }

    /// Length of a dense-gradient buffer (every layer's weights, transposed and padded, then biases).
    pub fn grad_len(&self) -> usize {
        self.grad_len
    }

    /// Row width of the encoding gradients [`BatchNet::backward`] writes.
    pub fn encoding_width(&self) -> usize {
        self.enc_p
    }

    fn hidden_p(&self) -> usize {
        self.layers[0].out_p
    }

    /// Hash-grid features of every position (rows of `enc_p`, padding zero).
    fn encode(&self, params: &[f32], pos: &[[f32; 3]], enc: &mut [f32]) {
        match self.isa {
            // SAFETY: the variant exists only where `Isa::available` detected the features.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { encode_avx512(self, params, pos, enc) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { encode_avx2(self, params, pos, enc) },
            _ => encode_rows(self, params, pos, enc),
        }
    }

    /// Densities of `n = pos.len()` positions in [0, 1]^3 (occupancy updates).
    pub fn density(&self, params: &[f32], pos: &[[f32; 3]], tape: &mut Tape) -> Vec<f32> {
        self.encode_into(params, pos, tape);
        self.density_layers(tape);
        tape.sigma[..pos.len()].to_vec()
    }

    /// The hash-grid stage: encodes `pos` onto the tape (and sizes the tape for them).
    pub fn encode_into(&self, params: &[f32], pos: &[[f32; 3]], tape: &mut Tape) {
        tape.reserve(self, pos.len());
        self.encode(params, pos, &mut tape.enc);
    }

    #[inline(always)]
    fn density_layers(&self, tape: &mut Tape) {
        let n = tape.len;
        let [d1, d2, ..] = &self.layers;
        d1.forward(self.isa, &tape.enc, &mut tape.h1, n, true);
        d2.forward(self.isa, &tape.h1, &mut tape.dens, n, false);
        for s in 0..n {
            tape.sigma[s] = trunc_exp(tape.dens[s * d2.out_p]);
        }
    }

    /// Density and colour of every sample (position in [0, 1]^3, unit direction), kept on the
    /// tape for [`BatchNet::backward`].
    pub fn forward(&self, params: &[f32], pos: &[[f32; 3]], dirs: &[[f32; 3]], tape: &mut Tape) {
        self.encode_into(params, pos, tape);
        self.forward_dense(dirs, tape);
    }

    /// The dense layers of [`BatchNet::forward`], from the encoding already on the tape
    /// ([`BatchNet::encode_into`]); one direction per encoded sample.
    pub fn forward_dense(&self, dirs: &[[f32; 3]], tape: &mut Tape) {
        assert_eq!(dirs.len(), tape.len, "one direction per encoded sample");
        match self.isa {
            // SAFETY: the variant exists only where `Isa::available` detected the features.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { forward_dense_avx512(self, dirs, tape) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { forward_dense_avx2(self, dirs, tape) },
            _ => self.forward_dense_body(dirs, tape),
        }
    }

    // Inlined into per-instruction-set wrappers, so the element-wise loops around the matrix
    // products (activations, masks, bias sums) are vectorised as wide as the products.
    #[inline(always)]
    fn forward_dense_body(&self, dirs: &[[f32; 3]], tape: &mut Tape) {
        let n = tape.len;
        self.density_layers(tape);
        let [_, d2, c1, c2, c3] = &self.layers;
        let mut sh = [0.0f32; SH_COEFFS];
        for (s, &dir) in dirs.iter().enumerate().take(n) {
            sh4(dir, &mut sh);
            let row = &mut tape.cin[s * c1.in_p..(s + 1) * c1.in_p];
            row[..SH_COEFFS].copy_from_slice(&sh);
            row[SH_COEFFS..SH_COEFFS + self.geo].copy_from_slice(&tape.dens[s * d2.out_p + 1..s * d2.out_p + 1 + self.geo]);
        }
        c1.forward(self.isa, &tape.cin, &mut tape.c1, n, true);
        c2.forward(self.isa, &tape.c1, &mut tape.c2, n, true);
        c3.forward(self.isa, &tape.c2, &mut tape.out, n, false);
        for s in 0..n {
            let o = &tape.out[s * c3.out_p..s * c3.out_p + 3];
            tape.rgb[s] = [sigmoid(o[0]), sigmoid(o[1]), sigmoid(o[2])];
        }
    }

    /// Backward from dL/dσ and dL/drgb of every sample on the tape: accumulates the dense
    /// layers' gradients into `grads` (a dense-gradient buffer of [`BatchNet::grad_len`]) and writes dL/d(encoding) rows of
    /// [`BatchNet::encoding_width`] into `d_enc`, for [`GridGradient::scatter`].
    pub fn backward(&self, tape: &Tape, d_sigma: &[f32], d_rgb: &[[f32; 3]], grads: &mut [f32], d_enc: &mut Vec<f32>, s: &mut BackScratch) {
        assert!(d_sigma.len() >= tape.len && d_rgb.len() >= tape.len, "one gradient per sample on the tape");
        match self.isa {
            // SAFETY: the variant exists only where `Isa::available` detected the features.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { backward_avx512(self, tape, d_sigma, d_rgb, grads, d_enc, s) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { backward_avx2(self, tape, d_sigma, d_rgb, grads, d_enc, s) },
            _ => self.backward_body(tape, d_sigma, d_rgb, grads, d_enc, s),
        }
    }

    #[inline(always)]
    fn backward_body(
        &self,
        tape: &Tape,
        d_sigma: &[f32],
        d_rgb: &[[f32; 3]],
        grads: &mut [f32],
        d_enc: &mut Vec<f32>,
        s: &mut BackScratch,
    ) {
        let n = tape.len;
        let isa = self.isa;
        let [d1, d2, c1, c2, c3] = &self.layers;
        s.reserve(self, n);
        d_enc.clear();
        d_enc.resize(n * self.enc_p, 0.0);
        for (k, (d, rgb)) in d_rgb.iter().zip(&tape.rgb).enumerate().take(n) {
            let row = &mut s.d_out[k * c3.out_p..(k + 1) * c3.out_p];
            for c in 0..3 {
                row[c] = d[c] * rgb[c] * (1.0 - rgb[c]);
            }
        }
        c3.backward(isa, &tape.c2, &s.d_out, n, grads, Some(&mut s.d_c2), true);
        c2.backward(isa, &tape.c1, &s.d_c2, n, grads, Some(&mut s.d_c1), true);
        c1.backward(isa, &tape.cin, &s.d_c1, n, grads, Some(&mut s.d_cin), false);
        for (k, (&ds, &sigma)) in d_sigma.iter().zip(&tape.sigma).enumerate().take(n) {
            let row = &mut s.d_dens[k * d2.out_p..(k + 1) * d2.out_p];
            let x0 = tape.dens[k * d2.out_p];
            // dσ/dx = exp(x) inside the clamp, 0 outside (the truncated exponential).
            row[0] = if (-15.0..=15.0).contains(&x0) { ds * sigma } else { 0.0 };
            row[1..1 + self.geo].copy_from_slice(&s.d_cin[k * c1.in_p + SH_COEFFS..k * c1.in_p + SH_COEFFS + self.geo]);
        }
        d2.backward(isa, &tape.h1, &s.d_dens, n, grads, Some(&mut s.d_h1), true);
        d1.backward(isa, &tape.enc, &s.d_h1, n, grads, Some(d_enc), false);
    }

    /// Adds a dense-gradient buffer (of [`BatchNet::grad_len`]) into a slice of the flat
    /// gradient vector of [`Layout`] that starts at parameter index `base`.
    pub fn add_to_flat(&self, grads: &[f32], flat: &mut [f32], base: usize) {
        for l in &self.layers {
            let d = l.dense;
            let at = d.offset - base;
            let (gw, gb) = grads[l.grad_offset..l.grad_offset + l.grad_len()].split_at(l.in_p * l.out_p);
            for o in 0..d.outputs {
                for i in 0..d.inputs {
                    flat[at + o * d.inputs + i] += gw[i * l.out_p + o];
                }
                flat[at + d.inputs * d.outputs + o] += gb[o];
            }
        }
    }

    /// The corners and trilinear weights of a position at a level: cell indices within the
    /// level's table, in the order and arithmetic of [`Layout::encode`].
    #[inline(always)]
    fn corners(level: &Level, x: [f32; 3]) -> ([u32; 8], [f32; 8]) {
        let scale = level.res as f32;
        let pos = [x[0] * scale, x[1] * scale, x[2] * scale];
        let base = [pos[0].floor(), pos[1].floor(), pos[2].floor()];
        let frac = [pos[0] - base[0], pos[1] - base[1], pos[2] - base[2]];
        let bi = [base[0] as i64, base[1] as i64, base[2] as i64];
        let mut cells = [0u32; 8];
        let mut weights = [0.0f32; 8];
        let r = level.res as i64 + 1;
        let mask = level.table as u32 - 1;
        for c in 0..8usize {
            let o = [(c & 1) as i64, ((c >> 1) & 1) as i64, ((c >> 2) & 1) as i64];
            let g = [bi[0] + o[0], bi[1] + o[1], bi[2] + o[2]];
            weights[c] = (if o[0] == 1 { frac[0] } else { 1.0 - frac[0] })
                * (if o[1] == 1 { frac[1] } else { 1.0 - frac[1] })
                * (if o[2] == 1 { frac[2] } else { 1.0 - frac[2] });
            cells[c] = if level.dense {
                (g[0].clamp(0, r - 1) + r * (g[1].clamp(0, r - 1) + r * g[2].clamp(0, r - 1))) as u32
            } else {
                // The table is a power of two, so the reference's `% table` is this mask.
                ((g[0] as u32).wrapping_mul(PRIMES[0]) ^ (g[1] as u32).wrapping_mul(PRIMES[1]) ^ (g[2] as u32).wrapping_mul(PRIMES[2]))
                    & mask
            };
        }
        (cells, weights)
    }
}

const PRIMES: [u32; 3] = [1, 2_654_435_761, 805_459_861];

#[inline(always)]
fn encode_rows(net: &BatchNet, params: &[f32], pos: &[[f32; 3]], enc: &mut [f32]) {
    let f = net.features;
    // Level by level: a tile's lookups stay in one table at a time (each is megabytes).
    for (l, level) in net.levels.iter().enumerate() {
        let table = &params[level.offset..level.offset + level.table * f];
        for (s, &x) in pos.iter().enumerate() {
            let (cells, w) = BatchNet::corners(level, x);
            let mut acc = [0.0f32; 8];
            for c in 0..8 {
                let at = cells[c] as usize * f;
                for k in 0..f {
                    acc[k] += w[c] * table[at + k];
                }
            }
            enc[s * net.enc_p + l * f..s * net.enc_p + (l + 1) * f].copy_from_slice(&acc[..f]);
        }
    }
}

/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn encode_avx512(net: &BatchNet, params: &[f32], pos: &[[f32; 3]], enc: &mut [f32]) {
    // The same code, compiled so the corner arithmetic runs on 512-bit lanes.
    encode_rows(net, params, pos, enc)
}

/// # Safety
/// AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn encode_avx2(net: &BatchNet, params: &[f32], pos: &[[f32; 3]], enc: &mut [f32]) {
    encode_rows(net, params, pos, enc)
}

/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn forward_dense_avx512(net: &BatchNet, dirs: &[[f32; 3]], tape: &mut Tape) {
    net.forward_dense_body(dirs, tape)
}

/// # Safety
/// AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_dense_avx2(net: &BatchNet, dirs: &[[f32; 3]], tape: &mut Tape) {
    net.forward_dense_body(dirs, tape)
}

/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn backward_avx512(
    net: &BatchNet,
    tape: &Tape,
    d_sigma: &[f32],
    d_rgb: &[[f32; 3]],
    grads: &mut [f32],
    d_enc: &mut Vec<f32>,
    s: &mut BackScratch,
) {
    net.backward_body(tape, d_sigma, d_rgb, grads, d_enc, s)
}

/// # Safety
/// AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn backward_avx2(
    net: &BatchNet,
    tape: &Tape,
    d_sigma: &[f32],
    d_rgb: &[[f32; 3]],
    grads: &mut [f32],
    d_enc: &mut Vec<f32>,
    s: &mut BackScratch,
) {
    net.backward_body(tape, d_sigma, d_rgb, grads, d_enc, s)
}

/// The forward state of a batch of samples, reused from batch to batch (its buffers only grow).
#[derive(Debug, Default)]
pub struct Tape {
    len: usize,
    enc: Vec<f32>,
    h1: Vec<f32>,
    dens: Vec<f32>,
    cin: Vec<f32>,
    c1: Vec<f32>,
    c2: Vec<f32>,
    out: Vec<f32>,
    pub sigma: Vec<f32>,
    pub rgb: Vec<[f32; 3]>,
}

fn grow(v: &mut Vec<f32>, len: usize) {
    if v.len() < len {
        v.resize(len, 0.0);
    }
}

impl Tape {
    fn reserve(&mut self, net: &BatchNet, n: usize) {
        let [d1, d2, c1, c2, c3] = &net.layers;
        grow(&mut self.enc, n * net.enc_p);
        grow(&mut self.h1, n * d1.out_p);
        grow(&mut self.dens, n * d2.out_p);
        grow(&mut self.c1, n * c1.out_p);
        grow(&mut self.c2, n * c2.out_p);
        grow(&mut self.out, n * c3.out_p);
        // The direction encoding's padding columns must stay zero: written once, never touched.
        grow(&mut self.cin, n * c1.in_p);
        grow(&mut self.sigma, n);
        if self.rgb.len() < n {
            self.rgb.resize(n, [0.0; 3]);
        }
        self.len = n;
    }
}

/// Gradient buffers of a backward pass, reused from batch to batch.
#[derive(Debug, Default)]
pub struct BackScratch {
    d_out: Vec<f32>,
    d_c2: Vec<f32>,
    d_c1: Vec<f32>,
    d_cin: Vec<f32>,
    d_dens: Vec<f32>,
    d_h1: Vec<f32>,
}

impl BackScratch {
    fn reserve(&mut self, net: &BatchNet, n: usize) {
        let [_, d2, c1, c2, c3] = &net.layers;
        // Columns past the colour outputs must be zero; the loop in `backward` writes only 3.
        grow(&mut self.d_out, n * c3.out_p);
        grow(&mut self.d_c2, n * c2.out_p);
        grow(&mut self.d_c1, n * c1.out_p);
        grow(&mut self.d_cin, n * c1.in_p);
        // Columns past 1 + geo must be zero; the loop in `backward` writes only those.
        grow(&mut self.d_dens, n * d2.out_p);
        grow(&mut self.d_h1, n * net.hidden_p());
    }
}

/// The hash tables' gradient of one step, and which cells it touched, per level: the scatter
/// and the sparse Adam step touch only those cells, never the whole table.
#[derive(Debug)]
pub struct GridGradient {
    /// `levels * table * features` values, zero outside the touched cells.
    pub values: Vec<f32>,
    touched: Vec<Vec<u32>>,
    marks: Vec<Vec<u64>>,
    features: usize,
    table: usize,
}

impl GridGradient {
    pub fn new(layout: &Layout) -> Self {
        let levels = layout.cfg.levels;
        Self {
            values: vec![0.0; levels * layout.table * layout.cfg.features],
            touched: vec![Vec::new(); levels],
            marks: vec![vec![0u64; layout.table.div_ceil(64)]; levels],
            features: layout.cfg.features,
            table: layout.table,
        }
    }

    /// Adds every sample's encoding gradient into the tables: one level per task, each level's
    /// samples in the order given, so the sums do not depend on the thread count.
    pub fn scatter(&mut self, net: &BatchNet, parts: &[(&[[f32; 3]], &[f32])]) {
        use rayon::prelude::*;
        let f = self.features;
        let enc_p = net.enc_p;
        self.values
            .par_chunks_mut(self.table * f)
            .zip(self.touched.par_iter_mut())
            .zip(self.marks.par_iter_mut())
            .zip(net.levels.par_iter())
            .enumerate()
            .for_each(|(l, (((g, touched), marks), level))| {
                let at = LevelScatter { level, l, f, enc_p, parts };
                match net.isa {
                    // SAFETY: the variant exists only where `Isa::available` detected the features.
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx512 => unsafe { scatter_avx512(&at, g, touched, marks) },
                    #[cfg(target_arch = "x86_64")]
                    Isa::Avx2 => unsafe { scatter_avx2(&at, g, touched, marks) },
                    _ => scatter_level(&at, g, touched, marks),
                }
            });
    }

    /// One Adam step on the tables from this gradient, then clears it. Cells with a zero
    /// gradient this step keep their value and moments (Instant-NGP's sparse update of the
    /// encoding; the dense layers get the full update).
    pub fn adam(&mut self, params: &mut [f32], m: &mut [f32], v: &mut [f32], adam: &AdamStep) {
        use rayon::prelude::*;
        let len = self.table * self.features;
        let f = self.features;
        let levels: Vec<_> = params
            .chunks_mut(len)
            .zip(m.chunks_mut(len))
            .zip(v.chunks_mut(len))
            .zip(self.values.chunks_mut(len))
            .zip(self.touched.iter_mut())
            .zip(self.marks.iter_mut())
            .collect();
        levels.into_par_iter().for_each(|(((((p, m), v), g), touched), marks)| {
            for &cell in touched.iter() {
                let cell = cell as usize;
                marks[cell >> 6] = 0;
                for i in cell * f..(cell + 1) * f {
                    let gi = std::mem::take(&mut g[i]);
                    if gi != 0.0 {
                        adam.apply(&mut p[i], &mut m[i], &mut v[i], gi);
                    }
                }
            }
            touched.clear();
        });
    }
}

/// One level's share of [`GridGradient::scatter`].
struct LevelScatter<'a> {
    level: &'a Level,
    l: usize,
    f: usize,
    enc_p: usize,
    parts: &'a [(&'a [[f32; 3]], &'a [f32])],
}

#[inline(always)]
fn scatter_level(at: &LevelScatter<'_>, g: &mut [f32], touched: &mut Vec<u32>, marks: &mut [u64]) {
    let (l, f, enc_p) = (at.l, at.f, at.enc_p);
    for (pos, d_enc) in at.parts {
        for (s, &x) in pos.iter().enumerate() {
            let (cells, w) = BatchNet::corners(at.level, x);
            let d = &d_enc[s * enc_p + l * f..s * enc_p + (l + 1) * f];
            for c in 0..8 {
                let cell = cells[c] as usize;
                let bit = 1u64 << (cell & 63);
                if marks[cell >> 6] & bit == 0 {
                    marks[cell >> 6] |= bit;
                    touched.push(cell as u32);
                }
                for j in 0..f {
                    g[cell * f + j] += w[c] * d[j];
                }
            }
        }
    }
}

/// # Safety
/// AVX-512F must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn scatter_avx512(at: &LevelScatter<'_>, g: &mut [f32], touched: &mut Vec<u32>, marks: &mut [u64]) {
    scatter_level(at, g, touched, marks)
}

/// # Safety
/// AVX2 and FMA must be available.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn scatter_avx2(at: &LevelScatter<'_>, g: &mut [f32], touched: &mut Vec<u32>, marks: &mut [u64]) {
    scatter_level(at, g, touched, marks)
}

/// Adam's constants for one step (β1 0.9, β2 0.99, ε 1e-15, as nerfacto).
#[derive(Debug, Clone, Copy)]
pub struct AdamStep {
    lr: f32,
    c1: f32,
    c2: f32,
}

impl AdamStep {
    pub const B1: f32 = 0.9;
    pub const B2: f32 = 0.99;
    pub const EPS: f32 = 1e-15;

    /// For step `step` (0-based) at learning rate `lr`.
    pub fn new(step: usize, lr: f32) -> Self {
        let t = (step + 1) as i32;
        Self { lr, c1: 1.0 - Self::B1.powi(t), c2: 1.0 - Self::B2.powi(t) }
    }

    #[inline]
    pub fn apply(&self, p: &mut f32, m: &mut f32, v: &mut f32, g: f32) {
        *m = Self::B1 * *m + (1.0 - Self::B1) * g;
        *v = Self::B2 * *v + (1.0 - Self::B2) * g * g;
        *p -= self.lr * (*m / self.c1) / ((*v / self.c2).sqrt() + Self::EPS);
    }
}

#[inline(always)]
fn trunc_exp(x: f32) -> f32 {
    x.clamp(-15.0, 15.0).exp()
}

#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

// `PAD` is part of the contract of every buffer here: a layer narrower than it still gets a
// full register of columns.
const _: () = assert!(PAD >= 8);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::{FieldConfig, Rng, SampleCache, Scratch};

    fn layouts() -> Vec<Layout> {
        vec![
            // Odd sizes: every width padded, a dense and a hashed level.
            Layout::new(&FieldConfig { levels: 3, features: 2, log2_table: 8, base_res: 2, max_res: 40, hidden: 24, geo_features: 5 }),
            Layout::new(&FieldConfig { levels: 8, features: 2, log2_table: 12, base_res: 8, max_res: 256, hidden: 64, geo_features: 15 }),
        ]
    }

    fn params(l: &Layout, seed: u64) -> Vec<f32> {
        let mut p = l.init(seed);
        let mut r = Rng::new(seed + 9);
        for v in &mut p[..l.cfg.levels * l.table * l.cfg.features] {
            *v = r.f32() - 0.5;
        }
        for v in &mut p[l.d1.offset..] {
            *v += (r.f32() - 0.5) * 0.1;
        }
        p
    }

    fn samples(n: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let mut r = Rng::new(4);
        let pos = (0..n).map(|_| [r.f32(), r.f32(), r.f32()]).collect();
        let dirs = (0..n)
            .map(|_| {
                let v = [r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5];
                let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                [v[0] / l, v[1] / l, v[2] / l]
            })
            .collect();
        (pos, dirs)
    }

    fn close(a: f32, b: f32, scale: f32) -> bool {
        (a - b).abs() <= 1e-4 * scale.max(1.0) + 1e-5 * a.abs().max(b.abs())
    }

    /// Forward and backward on every instruction set equal the per-sample reference.
    #[test]
    fn the_batched_network_matches_the_per_sample_reference() {
        for l in layouts() {
            let p = params(&l, 3);
            let (pos, dirs) = samples(37);
            let mut rng = Rng::new(8);
            let d_sigma: Vec<f32> = (0..pos.len()).map(|_| rng.f32() - 0.5).collect();
            let d_rgb: Vec<[f32; 3]> = (0..pos.len()).map(|_| [rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5]).collect();
            // The reference.
            let mut want = vec![0.0f32; l.total];
            let mut cache = SampleCache::new(&l);
            let mut scratch = Scratch::new(&l);
            let mut outs = Vec::new();
            for s in 0..pos.len() {
                outs.push(l.forward(&p, pos[s], dirs[s], &mut cache));
                l.backward(&p, &cache, d_sigma[s], d_rgb[s], &mut want, &mut scratch);
            }
            for isa in Isa::available() {
                let net = BatchNet::new(&l, &p, isa);
                let mut tape = Tape::default();
                net.forward(&p, &pos, &dirs, &mut tape);
                for (s, (sigma, rgb)) in outs.iter().enumerate() {
                    assert!(close(tape.sigma[s], *sigma, *sigma), "{isa:?} sigma {s}: {} vs {sigma}", tape.sigma[s]);
                    for (c, (got, want)) in tape.rgb[s].iter().zip(rgb).enumerate() {
                        assert!(close(*got, *want, 1.0), "{isa:?} rgb {s}.{c}");
                    }
                }
                let mut grads = vec![0.0f32; net.grad_len()];
                let mut d_enc = Vec::new();
                net.backward(&tape, &d_sigma, &d_rgb, &mut grads, &mut d_enc, &mut BackScratch::default());
                let mut got = vec![0.0f32; l.total];
                net.add_to_flat(&grads, &mut got, 0);
                let mut grid = GridGradient::new(&l);
                grid.scatter(&net, &[(&pos, &d_enc)]);
                let grid_len = grid.values.len();
                got[..grid_len].copy_from_slice(&grid.values);
                let scale = want.iter().fold(0.0f32, |a, b| a.max(b.abs()));
                for i in 0..l.total {
                    assert!(close(got[i], want[i], scale), "{isa:?} gradient {i}: {} vs {}", got[i], want[i]);
                }
                let touched: usize = grid.touched.iter().map(Vec::len).sum();
                let nonzero = grid.values.chunks(l.cfg.features).filter(|c| c.iter().any(|v| *v != 0.0)).count();
                assert!(nonzero > 0 && touched >= nonzero, "{touched} cells marked, {nonzero} with a gradient");
            }
        }
    }

    /// The sparse Adam step moves exactly the touched cells with a gradient, then leaves the
    /// gradient clear for the next step.
    #[test]
    fn the_table_update_touches_only_cells_with_a_gradient_and_clears_them() {
        let l = &layouts()[0];
        let p0 = params(l, 1);
        let net = BatchNet::new(l, &p0, Isa::Portable);
        let (pos, _) = samples(3);
        let d_enc = vec![0.5f32; pos.len() * net.encoding_width()];
        let mut grid = GridGradient::new(l);
        grid.scatter(&net, &[(&pos, &d_enc)]);
        let grad = grid.values.clone();
        let n = grid.values.len();
        let mut p = p0[..n].to_vec();
        let (mut m, mut v) = (vec![0.0; n], vec![0.0; n]);
        grid.adam(&mut p, &mut m, &mut v, &AdamStep::new(0, 0.01));
        for i in 0..n {
            if grad[i] != 0.0 {
                assert!((p[i] - (p0[i] - 0.01 * grad[i].signum())).abs() < 1e-6, "entry {i}");
            } else {
                assert_eq!(p[i], p0[i]);
                assert_eq!(m[i], 0.0);
            }
        }
        assert!(grid.values.iter().all(|g| *g == 0.0));
        assert!(grid.touched.iter().all(Vec::is_empty) && grid.marks.iter().all(|m| m.iter().all(|b| *b == 0)));
    }
}
