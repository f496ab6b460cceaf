//! The CPU backend's SIMD kernels: one matrix-multiply micro-kernel (a block of up to 8 rows by
//! 32 columns of fused multiply-adds held in registers) and the peak-rate probe the benchmark
//! divides by. Each is compiled for AVX-512, for AVX2 with FMA and for a portable fallback, and the
//! instruction set is chosen at run time ([`Isa::detect`]), so one binary runs on any x86-64 and
//! uses the widest units the machine has.
//!
//! Every matrix is row-major `f32` with a column count that is a multiple of [`PAD`]; callers pad
//! their layers (see `batch.rs`), which keeps the kernels free of column tails.

use std::sync::OnceLock;

/// Matrix widths are padded to a multiple of this (one AVX-512 register, two AVX2 registers).
pub const PAD: usize = 16;

/// Rounds a width up to a multiple of [`PAD`].
pub fn padded(n: usize) -> usize {
    n.div_ceil(PAD) * PAD
}

/// The instruction set the kernels run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// 16-lane fused multiply-add (x86-64 with `avx512f`).
    Avx512,
    /// 8-lane fused multiply-add (x86-64 with `avx2` and `fma`).
    Avx2,
    /// Plain Rust the compiler vectorises for the baseline target (SSE2 on x86-64, NEON on Arm).
    Portable,
}

/// Forces an instruction set (`avx512`, `avx2`, `portable`), for benchmarks and debugging; one
/// the machine lacks is ignored.
pub const ISA_VARIABLE: &str = "N2P_CPU_SIMD";

impl Isa {
    /// The widest instruction set this machine supports (or the one [`ISA_VARIABLE`] names),
    /// probed once per process.
    pub fn detect() -> Isa {
        static CHOSEN: OnceLock<Isa> = OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let available = Isa::available();
            let forced = std::env::var(ISA_VARIABLE).ok().and_then(|v| available.iter().copied().find(|i| i.name() == v.trim()));
            forced.unwrap_or(available[0])
        })
    }

    /// Every instruction set this machine can run, widest first (always ends with `Portable`).
    pub fn available() -> Vec<Isa> {
        let mut out = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                out.push(Isa::Avx512);
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                out.push(Isa::Avx2);
            }
        }
        out.push(Isa::Portable);
        out
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }
}

/// How the output block starts before the products are added.
#[derive(Debug, Clone, Copy)]
pub enum Init<'a> {
    /// From zero.
    Zero,
    /// From a bias row (one value per column), as a dense layer's forward pass.
    Bias(&'a [f32]),
    /// From the output's current contents (gradient accumulation).
    Accumulate,
}

/// What happens to the output block after the products are added.
#[derive(Debug, Clone, Copy)]
pub enum Then<'a> {
    /// Stored as it is.
    Store,
    /// `max(x, 0)`: a ReLU layer's forward pass.
    Relu,
    /// Kept where the same element of this matrix (shaped as the output) is positive, zero
    /// elsewhere: the gradient through a ReLU whose outputs these are.
    KeepWherePositive(&'a [f32]),
}

/// The left operand: element (r, k) is `data[r * row_stride + k * depth_stride]`, so a stored
/// matrix and its transpose are read by the same kernel.
#[derive(Debug, Clone, Copy)]
pub struct Left<'a> {
    pub data: &'a [f32],
    pub row_stride: usize,
    pub depth_stride: usize,
}

/// `c[r][n] = init + Σ_k a(r, k) · b[k][n]` for `r < rows`, `k < depth`, `n < cols`; `b` is
/// `depth x cols` and `c` is `rows x cols`, both row-major; `cols` is a multiple of [`PAD`].
///
/// # Panics
/// When a slice is shorter than the sizes say, or `cols` is not a multiple of [`PAD`]: the
/// kernels read through raw pointers and these checks are what makes that sound.
#[allow(clippy::too_many_arguments)]
pub fn gemm(isa: Isa, a: Left<'_>, b: &[f32], c: &mut [f32], rows: usize, depth: usize, cols: usize, init: Init<'_>, then: Then<'_>) {
    assert!(cols.is_multiple_of(PAD), "gemm: {cols} columns is not a multiple of {PAD}");
    if rows == 0 || cols == 0 {
        return;
    }
    assert!(c.len() >= rows * cols, "gemm: output holds {} of {} values", c.len(), rows * cols);
    if let Init::Bias(bias) = init {
        assert!(bias.len() >= cols, "gemm: bias holds {} of {cols} values", bias.len());
    }
    if let Then::KeepWherePositive(h) = then {
        assert!(h.len() >= rows * cols, "gemm: mask holds {} of {} values", h.len(), rows * cols);
    }
    if depth > 0 {
        let last = (rows - 1) * a.row_stride + (depth - 1) * a.depth_stride;
        assert!(a.data.len() > last, "gemm: left operand holds {} values, index {last} read", a.data.len());
        assert!(b.len() >= depth * cols, "gemm: right operand holds {} of {} values", b.len(), depth * cols);
    }
    // Long reductions (weight gradients sum over a tile's samples) go in slices of the depth,
    // so the slice of both operands a pass re-reads stays in the L1 cache.
    let mut k0 = 0;
    loop {
        let slice = (depth - k0).min(DEPTH_SLICE);
        let args = Args {
            a: a.data[k0 * a.depth_stride..].as_ptr(),
            rs: a.row_stride,
            ks: a.depth_stride,
            b: b[k0 * cols..].as_ptr(),
            c: c.as_mut_ptr(),
            rows,
            depth: slice,
            cols,
            init: if k0 == 0 { init } else { Init::Accumulate },
            then: if k0 + slice >= depth { then } else { Then::Store },
        };
        run(isa, &args);
        k0 += slice;
        if k0 >= depth {
            break;
        }
    }
}

/// Reduction steps per pass: 96 rows of a 64-wide operand is 24 KB, half the L1 cache.
const DEPTH_SLICE: usize = 96;

fn run(isa: Isa, args: &Args<'_>) {
    match isa {
        // SAFETY: `Isa::Avx512` and `Isa::Avx2` come from `available()`, which detected the
        // features; `gemm` checked the bounds of the whole product, of which this is a slice.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { x86::gemm_avx512(args) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { x86::gemm_avx2(args) },
        // SAFETY: bounds checked in `gemm`; plain loads and stores.
        _ => unsafe { drive::<portable::Lanes8, 4, 4>(args) },
    }
}

/// The peak fused-multiply-add rate of `isa` on every thread of the current rayon pool, in GFLOP/s
/// (2 FLOPs per multiply-add), from independent accumulator chains long enough to hide latency.
pub fn peak_gflops(isa: Isa) -> f64 {
    use rayon::prelude::*;
    let threads = rayon::current_num_threads();
    let iterations = 20_000_000usize;
    let started = std::time::Instant::now();
    let flops: f64 = (0..threads)
        .into_par_iter()
        .map(|t| {
            let seed = 1.0 + t as f32 * 1e-7;
            let (lanes, sink) = match isa {
                // SAFETY: as in `gemm`, the variant proves the features are present.
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => unsafe { x86::chains_avx512(iterations, seed) },
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => unsafe { x86::chains_avx2(iterations, seed) },
                // Half the chains: each is two SSE registers, and there are 16.
                _ => chains::<portable::Lanes8, { CHAINS / 2 }>(iterations / 4, seed),
            };
            std::hint::black_box(sink);
            let its = if matches!(isa, Isa::Portable) { iterations / 4 } else { iterations };
            let chains = if matches!(isa, Isa::Portable) { CHAINS / 2 } else { CHAINS };
            (its * chains * lanes * 2) as f64
        })
        .sum();
    flops / started.elapsed().as_secs_f64() / 1e9
}

/// Independent accumulators in the probe: more than latency x FMA units on current cores.
const CHAINS: usize = 12;

/// Runs `N` multiply-add chains `iterations` times; returns (lanes per vector, a sum).
#[inline(always)]
fn chains<V: Lanes, const N: usize>(iterations: usize, seed: f32) -> (usize, f32) {
    // SAFETY: register-only operations on values built here.
    unsafe {
        let mul = V::splat(0.999_999);
        let add = V::splat(1e-7);
        let mut acc = [V::splat(seed); N];
        for _ in 0..iterations {
            for a in &mut acc {
                *a = a.fma(mul, add);
            }
        }
        let mut out = [0.0f32; 16];
        let mut sum = 0.0;
        for a in acc {
            a.store(out.as_mut_ptr());
            sum += out[..V::WIDTH].iter().sum::<f32>();
        }
        (V::WIDTH, sum)
    }
}

/// One SIMD register of `f32` lanes.
trait Lanes: Copy {
    const WIDTH: usize;
    /// # Safety
    /// The instruction set of `Self` must be available.
    unsafe fn splat(x: f32) -> Self;
    /// # Safety
    /// `p` must be valid for `WIDTH` reads.
    unsafe fn load(p: *const f32) -> Self;
    /// # Safety
    /// `p` must be valid for `WIDTH` writes.
    unsafe fn store(self, p: *mut f32);
    /// `self + a * b`, fused where the hardware has it.
    /// # Safety
    /// The instruction set of `Self` must be available.
    unsafe fn fma(self, a: Self, b: Self) -> Self;
    /// `max(self, 0)`.
    /// # Safety
    /// The instruction set of `Self` must be available.
    unsafe fn relu(self) -> Self;
    /// `self` where `h > 0`, else 0.
    /// # Safety
    /// The instruction set of `Self` must be available.
    unsafe fn keep_where_positive(self, h: Self) -> Self;
}

struct Args<'a> {
    a: *const f32,
    rs: usize,
    ks: usize,
    b: *const f32,
    c: *mut f32,
    rows: usize,
    depth: usize,
    cols: usize,
    init: Init<'a>,
    then: Then<'a>,
}

/// Walks the output in blocks of `RB` rows by two registers of columns, and where only one
/// register of columns is left, in blocks of `RN` rows (enough independent accumulators to keep
/// the multiply-add units busy either way).
///
/// # Safety
/// `args` must describe valid matrices (as `gemm` checks) and `V`'s instruction set must exist.
#[inline(always)]
unsafe fn drive<V: Lanes, const RB: usize, const RN: usize>(args: &Args<'_>) {
    let mut n = 0;
    while n < args.cols {
        let wide = args.cols - n >= 2 * V::WIDTH;
        let full = if wide { RB } else { RN };
        let mut r = 0;
        while r < args.rows {
            let left = args.rows - r;
            // SAFETY: r + rows-in-block <= rows and n + columns-in-block <= cols.
            let took = unsafe {
                if left >= full && wide {
                    block::<V, RB, 2>(args, r, n);
                    RB
                } else if left >= full {
                    block::<V, RN, 1>(args, r, n);
                    RN
                } else {
                    let k = left.min(5);
                    tail::<V>(args, r, n, k, wide);
                    k
                }
            };
            r += took;
        }
        n += if wide { 2 * V::WIDTH } else { V::WIDTH };
    }
}

/// The last rows of a column block, fewer than `RB`, with the largest block that fits.
///
/// # Safety
/// As [`drive`].
#[inline(always)]
unsafe fn tail<V: Lanes>(args: &Args<'_>, r: usize, n: usize, rows: usize, wide: bool) {
    // SAFETY: forwarded from the caller.
    unsafe {
        match (rows, wide) {
            (5, true) => block::<V, 5, 2>(args, r, n),
            (4, true) => block::<V, 4, 2>(args, r, n),
            (3, true) => block::<V, 3, 2>(args, r, n),
            (2, true) => block::<V, 2, 2>(args, r, n),
            (_, true) => block::<V, 1, 2>(args, r, n),
            (5, false) => block::<V, 5, 1>(args, r, n),
            (4, false) => block::<V, 4, 1>(args, r, n),
            (3, false) => block::<V, 3, 1>(args, r, n),
            (2, false) => block::<V, 2, 1>(args, r, n),
            (_, false) => block::<V, 1, 1>(args, r, n),
        }
    }
}

/// `R` rows by `C` registers of columns, starting at output row `r0`, column `n0`.
///
/// # Safety
/// As [`drive`], and the block must lie inside the output.
#[inline(always)]
unsafe fn block<V: Lanes, const R: usize, const C: usize>(args: &Args<'_>, r0: usize, n0: usize) {
    // SAFETY: every pointer offset stays inside the matrices `gemm` checked.
    unsafe {
        let mut acc = [[V::splat(0.0); C]; R];
        match args.init {
            Init::Zero => {}
            Init::Bias(bias) => {
                for row in &mut acc {
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = V::load(bias.as_ptr().add(n0 + j * V::WIDTH));
                    }
                }
            }
            Init::Accumulate => {
                for (i, row) in acc.iter_mut().enumerate() {
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = V::load(args.c.add((r0 + i) * args.cols + n0 + j * V::WIDTH));
                    }
                }
            }
        }
        let a0 = args.a.add(r0 * args.rs);
        for k in 0..args.depth {
            let brow = args.b.add(k * args.cols + n0);
            let mut bv = [V::splat(0.0); C];
            for (j, v) in bv.iter_mut().enumerate() {
                *v = V::load(brow.add(j * V::WIDTH));
            }
            let ak = a0.add(k * args.ks);
            for (i, row) in acc.iter_mut().enumerate() {
                let av = V::splat(*ak.add(i * args.rs));
                for (j, v) in row.iter_mut().enumerate() {
                    *v = v.fma(av, bv[j]);
                }
            }
        }
        for (i, row) in acc.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                let at = (r0 + i) * args.cols + n0 + j * V::WIDTH;
                let v = match args.then {
                    Then::Store => *v,
                    Then::Relu => v.relu(),
                    Then::KeepWherePositive(h) => v.keep_where_positive(V::load(h.as_ptr().add(at))),
                };
                v.store(args.c.add(at));
            }
        }
    }
}

mod portable {
    /// Eight lanes in plain Rust; the compiler maps them to whatever vectors the target has.
    #[derive(Clone, Copy)]
    pub struct Lanes8([f32; 8]);

    impl super::Lanes for Lanes8 {
        const WIDTH: usize = 8;
        unsafe fn splat(x: f32) -> Self {
            Self([x; 8])
        }
        unsafe fn load(p: *const f32) -> Self {
            // SAFETY: the caller guarantees 8 readable values.
            Self(unsafe { std::ptr::read_unaligned(p as *const [f32; 8]) })
        }
        unsafe fn store(self, p: *mut f32) {
            // SAFETY: the caller guarantees 8 writable values.
            unsafe { std::ptr::write_unaligned(p as *mut [f32; 8], self.0) }
        }
        #[inline(always)]
        unsafe fn fma(self, a: Self, b: Self) -> Self {
            let mut out = self.0;
            // Separate multiply and add: `mul_add` without hardware FMA is a library call.
            for ((o, x), y) in out.iter_mut().zip(a.0).zip(b.0) {
                *o += x * y;
            }
            Self(out)
        }
        #[inline(always)]
        unsafe fn relu(self) -> Self {
            Self(self.0.map(|x| x.max(0.0)))
        }
        #[inline(always)]
        unsafe fn keep_where_positive(self, h: Self) -> Self {
            let mut out = self.0;
            for (o, h) in out.iter_mut().zip(h.0) {
                if h <= 0.0 {
                    *o = 0.0;
                }
            }
            Self(out)
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{Args, CHAINS, Lanes, chains, drive};

    #[derive(Clone, Copy)]
    pub struct Avx512(__m512);

    impl Lanes for Avx512 {
        const WIDTH: usize = 16;
        #[inline(always)]
        unsafe fn splat(x: f32) -> Self {
            Self(unsafe { _mm512_set1_ps(x) })
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self {
            Self(unsafe { _mm512_loadu_ps(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            unsafe { _mm512_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        unsafe fn fma(self, a: Self, b: Self) -> Self {
            Self(unsafe { _mm512_fmadd_ps(a.0, b.0, self.0) })
        }
        #[inline(always)]
        unsafe fn relu(self) -> Self {
            Self(unsafe { _mm512_max_ps(self.0, _mm512_setzero_ps()) })
        }
        #[inline(always)]
        unsafe fn keep_where_positive(self, h: Self) -> Self {
            unsafe { Self(_mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(h.0, _mm512_setzero_ps()), self.0)) }
        }
    }

    #[derive(Clone, Copy)]
    pub struct Avx2(__m256);

    impl Lanes for Avx2 {
        const WIDTH: usize = 8;
        #[inline(always)]
        unsafe fn splat(x: f32) -> Self {
            Self(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self {
            Self(unsafe { _mm256_loadu_ps(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32) {
            unsafe { _mm256_storeu_ps(p, self.0) }
        }
        #[inline(always)]
        unsafe fn fma(self, a: Self, b: Self) -> Self {
            Self(unsafe { _mm256_fmadd_ps(a.0, b.0, self.0) })
        }
        #[inline(always)]
        unsafe fn relu(self) -> Self {
            Self(unsafe { _mm256_max_ps(self.0, _mm256_setzero_ps()) })
        }
        #[inline(always)]
        unsafe fn keep_where_positive(self, h: Self) -> Self {
            unsafe { Self(_mm256_and_ps(self.0, _mm256_cmp_ps::<_CMP_GT_OQ>(h.0, _mm256_setzero_ps()))) }
        }
    }

    /// # Safety
    /// AVX-512F must be available and `args` valid.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn gemm_avx512(args: &Args<'_>) {
        // 8 rows x 2 registers, or 16 rows x 1: 16 accumulators of 32 registers (measured
        // best of 6, 8 and 10 rows on the build machine).
        unsafe { drive::<Avx512, 8, 16>(args) }
    }

    /// # Safety
    /// AVX2 and FMA must be available and `args` valid.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn gemm_avx2(args: &Args<'_>) {
        // 6 rows x 2 registers = 12 accumulators of 16 registers.
        unsafe { drive::<Avx2, 6, 6>(args) }
    }

    /// # Safety
    /// AVX-512F must be available.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn chains_avx512(iterations: usize, seed: f32) -> (usize, f32) {
        chains::<Avx512, CHAINS>(iterations, seed)
    }

    /// # Safety
    /// AVX2 and FMA must be available.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn chains_avx2(iterations: usize, seed: f32) -> (usize, f32) {
        chains::<Avx2, CHAINS>(iterations, seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: Left<'_>, b: &[f32], rows: usize, depth: usize, cols: usize, init: &[f32]) -> Vec<f32> {
        let mut c = init.to_vec();
        for r in 0..rows {
            for n in 0..cols {
                let mut s = 0.0f64;
                for k in 0..depth {
                    s += a.data[r * a.row_stride + k * a.depth_stride] as f64 * b[k * cols + n] as f64;
                }
                c[r * cols + n] += s as f32;
            }
        }
        c
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n).map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ seed) % 1000) as f32 / 500.0 - 1.0).collect()
    }

    /// Every instruction set this machine has, every row tail (1-7 rows past a block), both
    /// column widths, a transposed left operand and all three starts agree with a plain sum.
    #[test]
    fn every_instruction_set_matches_a_plain_matrix_product() {
        for isa in Isa::available() {
            for &(rows, depth, cols) in &[(1, 1, 16), (7, 5, 16), (13, 33, 48), (64, 31, 64), (5, 200, 32), (6, 3, 80), (9, 250, 32)] {
                let a = values(rows * depth, 7);
                let b = values(depth * cols, 11);
                let bias = values(cols, 13);
                let start = values(rows * cols, 17);
                for transposed in [false, true] {
                    let left = if transposed {
                        Left { data: &a, row_stride: 1, depth_stride: rows }
                    } else {
                        Left { data: &a, row_stride: depth, depth_stride: 1 }
                    };
                    let zero = vec![0.0; rows * cols];
                    let biased: Vec<f32> = (0..rows * cols).map(|i| bias[i % cols]).collect();
                    for (init, from) in [(Init::Zero, &zero), (Init::Bias(&bias), &biased), (Init::Accumulate, &start)] {
                        let want = naive(left, &b, rows, depth, cols, from);
                        let mask = values(rows * cols, 19);
                        for then in [Then::Store, Then::Relu, Then::KeepWherePositive(&mask)] {
                            let mut c = start.clone();
                            gemm(isa, left, &b, &mut c, rows, depth, cols, init, then);
                            for (i, (x, y)) in c.iter().zip(&want).enumerate() {
                                let y = match then {
                                    Then::Store => *y,
                                    Then::Relu => y.max(0.0),
                                    Then::KeepWherePositive(h) => {
                                        if h[i] > 0.0 {
                                            *y
                                        } else {
                                            0.0
                                        }
                                    }
                                };
                                assert!(
                                    (x - y).abs() < 1e-4 * (depth as f32).max(1.0),
                                    "{isa:?} {rows}x{depth}x{cols} t={transposed} {then:?} [{i}]: {x} vs {y}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "not a multiple")]
    fn unpadded_columns_are_refused() {
        let a = [0.0f32; 4];
        gemm(Isa::Portable, Left { data: &a, row_stride: 1, depth_stride: 1 }, &a, &mut [0.0; 8], 1, 1, 8, Init::Zero, Then::Store);
    }

    /// The probe does the multiply-adds it counts: every lane of every chain runs the whole
    /// recurrence (a sum that skipped lanes or iterations would differ).
    #[test]
    fn the_peak_probe_runs_every_lane_of_every_chain() {
        let (iterations, seed) = (1000usize, 1.5f32);
        let mut one = seed;
        for _ in 0..iterations {
            one += 0.999_999 * 1e-7;
        }
        let check = |(lanes, sum): (usize, f32), chains: usize| {
            let want = one * (lanes * chains) as f32;
            assert!((sum - want).abs() < 1e-4 * want, "{lanes} lanes x {chains} chains: {sum} vs {want}");
        };
        check(chains::<portable::Lanes8, { CHAINS / 2 }>(iterations, seed), CHAINS / 2);
        #[cfg(target_arch = "x86_64")]
        for isa in Isa::available() {
            // SAFETY: `available` detected the instruction set.
            match isa {
                Isa::Avx512 => check(unsafe { x86::chains_avx512(iterations, seed) }, CHAINS),
                Isa::Avx2 => check(unsafe { x86::chains_avx2(iterations, seed) }, CHAINS),
                Isa::Portable => {}
            }
        }
        assert!(peak_gflops(Isa::Portable) > 0.0);
    }
}
