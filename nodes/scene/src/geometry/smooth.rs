//! Gaussian smoothing of a field defined on part of a grid (the fused signed distance, which is
//! NaN where no view voted): a normalized convolution, so the undefined cells neither pull the
//! defined ones towards zero nor become defined themselves.

use rayon::prelude::*;

/// Smooths the finite values of `values` (x-fastest over `dims`) with a Gaussian of `sigma`
/// cells, truncated at three sigma. Each finite cell becomes the Gaussian-weighted mean of the
/// finite cells around it; NaN cells stay NaN. The kernel is separable, and numerator and
/// weights are convolved apart, so the result equals the 3-D normalized convolution.
pub fn smooth_finite(dims: [usize; 3], values: &mut [f32], sigma: f64) {
    if sigma.is_nan() || sigma <= 0.0 || values.is_empty() {
        return;
    }
    let kernel = gaussian_kernel(sigma);
    let mut sum: Vec<f64> = values.iter().map(|&v| if v.is_finite() { v as f64 } else { 0.0 }).collect();
    let mut weight: Vec<f64> = values.iter().map(|&v| if v.is_finite() { 1.0 } else { 0.0 }).collect();
    for axis in 0..3 {
        convolve_axis(dims, &mut sum, &kernel, axis);
        convolve_axis(dims, &mut weight, &kernel, axis);
    }
    for ((v, s), w) in values.iter_mut().zip(&sum).zip(&weight) {
        // A finite cell's own weight is at least the kernel's centre tap: never zero.
        if v.is_finite() {
            *v = (s / w) as f32;
        }
    }
}

/// Taps from `-r` to `r`, `r = ceil(3 sigma)`, summing to one.
fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as i64;
    let taps: Vec<f64> = (-r..=r).map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp()).collect();
    let total: f64 = taps.iter().sum();
    taps.into_iter().map(|t| t / total).collect()
}

/// Convolves every line of `field` along `axis` with `kernel` (centred; zero beyond the grid).
fn convolve_axis(dims: [usize; 3], field: &mut [f64], kernel: &[f64], axis: usize) {
    let [nx, ny, nz] = dims;
    let n = dims[axis];
    let stride = [1, nx, nx * ny][axis];
    let r = kernel.len() / 2;
    // One z-slice per task for x and y; for z, one y-row of every slice per task.
    let lines: Vec<usize> = match axis {
        0 => (0..ny * nz).map(|l| l * nx).collect(),
        1 => (0..nz).flat_map(|z| (0..nx).map(move |x| z * nx * ny + x)).collect(),
        _ => (0..nx * ny).collect(),
    };
    let source = field.to_vec();
    let results: Vec<Vec<f64>> = lines
        .par_iter()
        .map(|&start| {
            (0..n)
                .map(|i| {
                    let lo = i.saturating_sub(r);
                    let hi = (i + r).min(n - 1);
                    (lo..=hi).map(|j| kernel[j + r - i] * source[start + j * stride]).sum()
                })
                .collect()
        })
        .collect();
    for (&start, line) in lines.iter().zip(results) {
        for (i, v) in line.into_iter().enumerate() {
            field[start + i * stride] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 3-D normalized convolution, cell by cell.
    fn brute_force(dims: [usize; 3], values: &[f32], sigma: f64) -> Vec<f32> {
        let [nx, ny, nz] = dims;
        let r = (3.0 * sigma).ceil() as i64;
        let g = |d: i64| (-0.5 * (d as f64 / sigma).powi(2)).exp();
        (0..values.len())
            .map(|i| {
                if !values[i].is_finite() {
                    return f32::NAN;
                }
                let (x, y, z) = ((i % nx) as i64, ((i / nx) % ny) as i64, (i / (nx * ny)) as i64);
                let (mut s, mut w) = (0.0, 0.0);
                for dz in -r..=r {
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let (a, b, c) = (x + dx, y + dy, z + dz);
                            if a < 0 || b < 0 || c < 0 || a >= nx as i64 || b >= ny as i64 || c >= nz as i64 {
                                continue;
                            }
                            let v = values[(c as usize * ny + b as usize) * nx + a as usize];
                            if v.is_finite() {
                                let k = g(dx) * g(dy) * g(dz);
                                s += k * v as f64;
                                w += k;
                            }
                        }
                    }
                }
                (s / w) as f32
            })
            .collect()
    }

    #[test]
    fn smoothing_matches_the_normalized_convolution_and_keeps_undefined_cells_undefined() {
        let dims = [7, 5, 6];
        let values: Vec<f32> =
            (0..7 * 5 * 6).map(|i| if i % 7 == 3 || i % 11 == 0 { f32::NAN } else { ((i * 37 % 19) as f32 - 9.0) * 0.1 }).collect();
        let want = brute_force(dims, &values, 0.8);
        let mut got = values.clone();
        smooth_finite(dims, &mut got, 0.8);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(g.is_nan(), w.is_nan(), "cell {i}");
            if w.is_finite() {
                assert!((g - w).abs() < 1e-5, "cell {i}: {g} against {w}");
            }
        }
    }

    #[test]
    fn a_linear_field_is_unchanged_away_from_the_undefined_cells() {
        // A plane's signed distance is linear: a symmetric kernel leaves it where it is.
        let dims = [12, 12, 12];
        let values: Vec<f32> = (0..12 * 12 * 12).map(|i| ((i % 12) as f32 - 5.5) * 0.5 + ((i / 12) % 12) as f32 * 0.25).collect();
        let mut got = values.clone();
        smooth_finite(dims, &mut got, 1.0);
        for z in 3..9 {
            for y in 3..9 {
                for x in 3..9 {
                    let i = (z * 12 + y) * 12 + x;
                    assert!((got[i] - values[i]).abs() < 1e-5, "({x}, {y}, {z}): {} against {}", got[i], values[i]);
                }
            }
        }
    }
}
