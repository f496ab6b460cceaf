//! Colours for pictures of point features and fields: PCA of features to RGB, a perceptual
//! colour map for scalar values, and a palette for material indices.

/// Values coloured by viridis over their own range, and that range (`lo`, `hi`).
pub fn by_value(values: &[f32]) -> (Vec<[u8; 3]>, f32, f32) {
    let (lo, hi) = values.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let colours = values.iter().map(|&v| viridis(if hi > lo { ((v - lo) / (hi - lo)) as f64 } else { 0.5 })).collect();
    (colours, lo, hi)
}

/// The top three principal components of `n` rows of `dim`, each scaled to [0, 255] by its
/// 1st..99th percentile range: the usual way to look at a feature field.
pub fn pca_colours(vectors: &[f32], dim: usize) -> Vec<[u8; 3]> {
    let n = vectors.len() / dim.max(1);
    if n == 0 {
        return Vec::new();
    }
    let mut mean = vec![0.0f64; dim];
    for r in vectors.chunks_exact(dim) {
        for (m, x) in mean.iter_mut().zip(r) {
            *m += *x as f64 / n as f64;
        }
    }
    // Covariance, then power iteration with deflation for three components.
    let mut cov = vec![0.0f64; dim * dim];
    for r in vectors.chunks_exact(dim) {
        for i in 0..dim {
            let a = r[i] as f64 - mean[i];
            for j in i..dim {
                cov[i * dim + j] += a * (r[j] as f64 - mean[j]);
            }
        }
    }
    for i in 0..dim {
        for j in 0..i {
            cov[i * dim + j] = cov[j * dim + i];
        }
    }
    let mut comps: Vec<Vec<f64>> = Vec::new();
    for c in 0..3.min(dim) {
        let mut v: Vec<f64> = (0..dim).map(|i| 1.0 + ((i * 7 + c * 13) % 11) as f64).collect();
        for _ in 0..100 {
            let mut w = vec![0.0; dim];
            for i in 0..dim {
                w[i] = (0..dim).map(|j| cov[i * dim + j] * v[j]).sum();
            }
            for p in &comps {
                let d: f64 = w.iter().zip(p).map(|(a, b)| a * b).sum();
                w.iter_mut().zip(p).for_each(|(a, b)| *a -= d * b);
            }
            let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm == 0.0 {
                break;
            }
            v = w.into_iter().map(|x| x / norm).collect();
        }
        comps.push(v);
    }
    let proj: Vec<Vec<f64>> = comps
        .iter()
        .map(|c| vectors.chunks_exact(dim).map(|r| r.iter().zip(&mean).zip(c).map(|((x, m), w)| (*x as f64 - m) * w).sum()).collect())
        .collect();
    let ranges: Vec<(f64, f64)> = proj
        .iter()
        .map(|p| {
            let mut s = p.clone();
            s.sort_by(f64::total_cmp);
            (s[(0.01 * (n - 1) as f64) as usize], s[(0.99 * (n - 1) as f64) as usize])
        })
        .collect();
    (0..n)
        .map(|i| {
            let mut c = [128u8; 3];
            for (k, p) in proj.iter().enumerate() {
                let (lo, hi) = ranges[k];
                let t = if hi > lo { ((p[i] - lo) / (hi - lo)).clamp(0.0, 1.0) } else { 0.5 };
                c[k] = (t * 255.0).round() as u8;
            }
            c
        })
        .collect()
}

/// Viridis at `t` in [0, 1] (piecewise linear through 9 stops).
pub fn viridis(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 9] = [
        [68.0, 1.0, 84.0],
        [71.0, 44.0, 122.0],
        [59.0, 81.0, 139.0],
        [44.0, 113.0, 142.0],
        [33.0, 144.0, 141.0],
        [39.0, 173.0, 129.0],
        [92.0, 200.0, 99.0],
        [170.0, 220.0, 50.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * 8.0;
    let i = (t.floor() as usize).min(7);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round() as u8)
}

/// A distinct colour per material index.
pub fn palette(k: usize) -> [u8; 3] {
    const P: [[u8; 3]; 10] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ];
    P[k % P.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_separates_two_clusters_along_the_first_component() {
        // Two clusters apart along a diagonal of 8-d space, with small noise elsewhere.
        let mut v = Vec::new();
        for i in 0..200 {
            let s = if i < 100 { -1.0 } else { 1.0 };
            for d in 0..8 {
                let noise = ((i * 31 + d * 17) % 13) as f32 / 130.0;
                v.push(if d < 4 { s + noise } else { noise });
            }
        }
        let c = pca_colours(&v, 8);
        assert_eq!(c.len(), 200);
        let (a, b) = (c[..100].iter().map(|c| c[0] as f64).sum::<f64>() / 100.0, c[100..].iter().map(|c| c[0] as f64).sum::<f64>() / 100.0);
        assert!((a - b).abs() > 200.0, "the first component separates the clusters: {a} vs {b}");
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_ne!(palette(0), palette(1));
    }
}
