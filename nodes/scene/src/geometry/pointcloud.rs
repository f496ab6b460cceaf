//! Point clouds and the operations the pipeline needs: voxel down-sampling, box crops,
//! statistical outlier removal (Open3D's semantics), k-nearest neighbours (kiddo k-d tree) and
//! percentile bounding boxes.

use std::collections::BTreeMap;
use std::num::NonZero;

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PointCloud {
    pub positions: Vec<[f32; 3]>,
    /// Per-point RGB, when known.
    pub colors: Option<Vec<[u8; 3]>>,
}

impl PointCloud {
    pub fn new(positions: Vec<[f32; 3]>) -> Self {
        Self { positions, colors: None }
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The points at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Self {
        Self {
            positions: indices.iter().map(|&i| self.positions[i]).collect(),
            colors: self.colors.as_ref().map(|c| indices.iter().map(|&i| c[i]).collect()),
        }
    }

    /// Axis-aligned bounds, or `None` when empty.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.positions.first()?;
        Some(self.positions.iter().fold((first, first), |(lo, hi), p| {
            ([lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])], [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])])
        }))
    }
}

/// Averages the points (and colours) in each cubic voxel of side `voxel`, as Open3D's
/// `voxel_down_sample`: voxels are counted from `min_bound - voxel / 2`. Output is ordered by
/// voxel index (Open3D's order is unspecified), so it is deterministic.
pub fn voxel_downsample(cloud: &PointCloud, voxel: f32) -> PointCloud {
    let Some((lo, _)) = cloud.bounds() else {
        return PointCloud::default();
    };
    if voxel <= 0.0 {
        return cloud.clone();
    }
    let origin = [lo[0] - voxel * 0.5, lo[1] - voxel * 0.5, lo[2] - voxel * 0.5];
    let mut cells: BTreeMap<[i64; 3], ([f64; 3], [u64; 3], u64)> = BTreeMap::new();
    for (i, p) in cloud.positions.iter().enumerate() {
        let key = [0, 1, 2].map(|a| ((p[a] - origin[a]) as f64 / voxel as f64).floor() as i64);
        let e = cells.entry(key).or_insert(([0.0; 3], [0; 3], 0));
        for (sum, v) in e.0.iter_mut().zip(p) {
            *sum += *v as f64;
        }
        if let Some(c) = &cloud.colors {
            for (sum, v) in e.1.iter_mut().zip(c[i]) {
                *sum += v as u64;
            }
        }
        e.2 += 1;
    }
    let mut out = PointCloud::default();
    let mut colors = Vec::new();
    for (sum, csum, n) in cells.into_values() {
        out.positions.push([0, 1, 2].map(|a| (sum[a] / n as f64) as f32));
        colors.push([0, 1, 2].map(|a| ((csum[a] as f64 / n as f64).round()) as u8));
    }
    if cloud.colors.is_some() {
        out.colors = Some(colors);
    }
    out
}

/// Indices of the points inside the closed box `[lo, hi]`.
pub fn crop(cloud: &PointCloud, lo: [f32; 3], hi: [f32; 3]) -> Vec<usize> {
    cloud.positions.iter().enumerate().filter(|(_, p)| (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a])).map(|(i, _)| i).collect()
}

/// k-nearest-neighbour queries over a fixed set of points.
pub struct Knn {
    tree: ImmutableKdTree<f32, u64, 3, 32>,
    len: usize,
}

impl Knn {
    pub fn new(points: &[[f32; 3]]) -> Self {
        Self { tree: ImmutableKdTree::new_from_slice(points), len: points.len() }
    }

    /// The `k` nearest points to `q` (including a point equal to `q`), nearest first, as
    /// (index, Euclidean distance).
    pub fn nearest(&self, q: &[f32; 3], k: usize) -> Vec<(usize, f32)> {
        let Some(k) = NonZero::new(k.min(self.len)) else {
            return Vec::new();
        };
        self.tree.nearest_n::<SquaredEuclidean>(q, k).into_iter().map(|n| (n.item as usize, n.distance.max(0.0).sqrt())).collect()
    }

    pub fn nearest_one(&self, q: &[f32; 3]) -> Option<(usize, f32)> {
        if self.len == 0 {
            return None;
        }
        let n = self.tree.nearest_one::<SquaredEuclidean>(q);
        Some((n.item as usize, n.distance.max(0.0).sqrt()))
    }
}

/// Indices of the points kept by statistical outlier removal, with Open3D's exact semantics
/// (`remove_statistical_outlier(nb_neighbors, std_ratio)`): each point's mean distance to its
/// `k` nearest neighbours, the point itself included; the cloud's mean and sample standard
/// deviation of those means (over points whose mean is > 0); a point is kept when its mean is
/// > 0 and < mean + std_ratio · std.
pub fn statistical_outlier_removal(cloud: &PointCloud, k: usize, std_ratio: f64) -> Vec<usize> {
    if cloud.is_empty() || k == 0 {
        return Vec::new();
    }
    let knn = Knn::new(&cloud.positions);
    let avg: Vec<f64> = cloud
        .positions
        .par_iter()
        .map(|p| {
            let n = knn.nearest(p, k);
            n.iter().map(|(_, d)| *d as f64).sum::<f64>() / n.len() as f64
        })
        .collect();
    let valid = avg.len();
    if valid < 2 {
        return Vec::new();
    }
    let mean = avg.iter().filter(|d| **d > 0.0).sum::<f64>() / valid as f64;
    let sq: f64 = avg.iter().filter(|d| **d > 0.0).map(|d| (d - mean) * (d - mean)).sum();
    let std = (sq / (valid - 1) as f64).sqrt();
    let threshold = mean + std_ratio * std;
    avg.iter().enumerate().filter(|(_, d)| **d > 0.0 && **d < threshold).map(|(i, _)| i).collect()
}

/// Per-axis percentiles (linear interpolation, as numpy's default) of the points: a bounding box
/// robust to stray points.
pub fn percentile_bounds(cloud: &PointCloud, lo_pct: f64, hi_pct: f64) -> Option<([f32; 3], [f32; 3])> {
    if cloud.is_empty() {
        return None;
    }
    let mut lo = [0.0f32; 3];
    let mut hi = [0.0f32; 3];
    for a in 0..3 {
        let mut v: Vec<f32> = cloud.positions.iter().map(|p| p[a]).collect();
        v.sort_by(f32::total_cmp);
        lo[a] = percentile_sorted(&v, lo_pct);
        hi[a] = percentile_sorted(&v, hi_pct);
    }
    Some((lo, hi))
}

fn percentile_sorted(v: &[f32], pct: f64) -> f32 {
    let pos = (pct.clamp(0.0, 100.0) / 100.0) * (v.len() - 1) as f64;
    let i = pos.floor() as usize;
    let frac = pos - i as f64;
    if i + 1 < v.len() { (v[i] as f64 * (1.0 - frac) + v[i + 1] as f64 * frac) as f32 } else { v[i] }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator, so the tests need no RNG crate.
    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 40) as f32) / (1u64 << 24) as f32
    }

    fn random_cloud(n: usize, seed: u64) -> PointCloud {
        let mut s = seed;
        PointCloud::new((0..n).map(|_| [lcg(&mut s), lcg(&mut s), lcg(&mut s)]).collect())
    }

    fn brute_knn(points: &[[f32; 3]], q: &[f32; 3], k: usize) -> Vec<f32> {
        let mut d: Vec<f32> =
            points.iter().map(|p| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()).collect();
        d.sort_by(f32::total_cmp);
        d.truncate(k);
        d
    }

    #[test]
    fn knn_matches_brute_force() {
        let c = random_cloud(3000, 7);
        let knn = Knn::new(&c.positions);
        let queries = random_cloud(50, 99);
        for q in &queries.positions {
            let got: Vec<f32> = knn.nearest(q, 8).into_iter().map(|(_, d)| d).collect();
            let want = brute_knn(&c.positions, q, 8);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-5, "{got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn outlier_removal_matches_a_hand_computed_case() {
        // Four points on a unit square and one far away; k = 2 (the point itself and its nearest).
        let c = PointCloud::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [10.0, 0.0, 0.0]]);
        // Means: 0.5, 0.5, 0.5, 0.5 and (0 + 9) / 2 = 4.5. Cloud mean 1.3, sample std
        // sqrt((4 * 0.64 + 10.24) / 4) = 1.7889; threshold with ratio 1: 3.0889.
        assert_eq!(statistical_outlier_removal(&c, 2, 1.0), vec![0, 1, 2, 3]);
        // With ratio 2 the threshold 4.878 keeps the far point too.
        assert_eq!(statistical_outlier_removal(&c, 2, 2.0), vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn outlier_removal_matches_brute_force_on_random_clouds() {
        let mut c = random_cloud(500, 3);
        c.positions.extend([[5.0, 5.0, 5.0], [-4.0, 0.5, 0.5]]);
        let kept = statistical_outlier_removal(&c, 10, 2.0);
        let avg: Vec<f64> =
            c.positions.iter().map(|p| brute_knn(&c.positions, p, 10).iter().map(|d| *d as f64).sum::<f64>() / 10.0).collect();
        let mean = avg.iter().sum::<f64>() / avg.len() as f64;
        let std = (avg.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (avg.len() - 1) as f64).sqrt();
        let want: Vec<usize> = (0..avg.len()).filter(|&i| avg[i] > 0.0 && avg[i] < mean + 2.0 * std).collect();
        assert_eq!(kept, want);
        assert!(!kept.contains(&500) && !kept.contains(&501));
    }

    #[test]
    fn voxel_downsample_averages_per_voxel_like_brute_force() {
        let mut c = random_cloud(2000, 11);
        c.colors = Some((0..2000).map(|i| [(i % 256) as u8, 0, 255]).collect());
        let v = 0.1f32;
        let out = voxel_downsample(&c, v);
        let lo = c.bounds().expect("bounds").0;
        let mut groups: BTreeMap<[i64; 3], Vec<[f32; 3]>> = BTreeMap::new();
        for p in &c.positions {
            let key = [0, 1, 2].map(|a| ((p[a] - (lo[a] - v * 0.5)) / v).floor() as i64);
            groups.entry(key).or_default().push(*p);
        }
        assert_eq!(out.len(), groups.len());
        for (got, pts) in out.positions.iter().zip(groups.values()) {
            let want = [0, 1, 2].map(|a| pts.iter().map(|p| p[a]).sum::<f32>() / pts.len() as f32);
            for a in 0..3 {
                assert!((got[a] - want[a]).abs() < 1e-5);
            }
        }
        assert_eq!(out.colors.as_ref().map(Vec::len), Some(out.len()));
    }

    #[test]
    fn crop_and_percentiles() {
        let c = PointCloud::new((0..=100).map(|i| [i as f32, 0.0, -(i as f32)]).collect());
        assert_eq!(crop(&c, [10.0, -1.0, -50.0], [20.0, 1.0, 0.0]).len(), 11);
        let (lo, hi) = percentile_bounds(&c, 5.0, 95.0).expect("bounds");
        assert_eq!((lo[0], hi[0]), (5.0, 95.0));
        assert_eq!((lo[2], hi[2]), (-95.0, -5.0));
        let (lo, _) = percentile_bounds(&PointCloud::new(vec![[0.0; 3], [1.0, 1.0, 1.0]]), 25.0, 75.0).expect("bounds");
        assert_eq!(lo[0], 0.25);
    }
}
