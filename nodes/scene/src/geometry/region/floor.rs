//! The floor under the object: the dominant plane below the point the cameras look at, found by
//! RANSAC and refitted, with the band its points scatter in.

use glam::{DMat3, DVec3};

use super::Plane;
use crate::Camera;

/// A small deterministic generator for RANSAC's samples (the result must not vary per run).
pub(super) struct SplitMix(pub(super) u64);

impl SplitMix {
    pub(super) fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
    }
}

/// The dominant plane below `target` (the floor), with the band of heights its points scatter
/// in: among planes with the target above them, the cameras on the same side and (where the
/// cameras agree on which way is up) a normal within 37° of up, the one with the most points
/// within `tolerance`; `None` unless it holds at least 15% of the points. The band is three
/// robust standard deviations of the heights near it (a field's depth scatters a floor by a few
/// percent of the distance), at least `tolerance`.
pub(super) fn find_floor(points: &[DVec3], target: DVec3, eye: DVec3, up: Option<DVec3>, tolerance: f64) -> Option<(Plane, f64)> {
    if points.len() < 50 {
        return None;
    }
    let mut rng = SplitMix(points.len() as u64);
    let mut best: Option<(usize, Plane)> = None;
    // Scored at twice the tolerance: noisy depth leaves few points within a narrow band.
    let score_band = 2.0 * tolerance;
    for _ in 0..600 {
        let (a, b, c) = (points[rng.below(points.len())], points[rng.below(points.len())], points[rng.below(points.len())]);
        let n = (b - a).cross(c - a);
        if n.length_squared() < 1e-18 {
            continue;
        }
        let mut normal = n.normalize();
        if normal.dot(eye - a) < 0.0 {
            normal = -normal;
        }
        if up.is_some_and(|u| normal.dot(u) < 0.8) {
            continue;
        }
        let plane = Plane { normal, offset: normal.dot(a) };
        if plane.height(target) <= score_band {
            continue;
        }
        let inliers = points.iter().filter(|p| plane.height(**p).abs() <= score_band).count();
        if best.is_none_or(|(n, _)| inliers > n) {
            best = Some((inliers, plane));
        }
    }
    let (count, plane) = best?;
    if count * 100 < points.len() * 15 {
        return None;
    }
    // Refit to the inliers (least squares through their centroid) for a floor that is exact to
    // the depth's noise, not to three samples.
    let inliers: Vec<DVec3> = points.iter().copied().filter(|p| plane.height(*p).abs() <= score_band).collect();
    let centroid = inliers.iter().copied().sum::<DVec3>() / inliers.len() as f64;
    let mut cov = DMat3::ZERO;
    for p in &inliers {
        let q = *p - centroid;
        cov += DMat3::from_cols(q * q.x, q * q.y, q * q.z);
    }
    let normal = smallest_eigenvector(cov).unwrap_or(plane.normal);
    let normal = if normal.dot(plane.normal) < 0.0 { -normal } else { normal };
    let floor = Plane { normal, offset: normal.dot(centroid) };
    // The floor's own scatter: the median absolute height of the points near it, as a standard
    // deviation (1.4826 MAD).
    let mut heights: Vec<f64> = points.iter().map(|p| floor.height(*p).abs()).filter(|h| *h <= 3.0 * score_band).collect();
    heights.sort_by(f64::total_cmp);
    let sigma = 1.4826 * heights.get(heights.len() / 2).copied().unwrap_or(0.0);
    Some((floor, (3.0 * sigma).max(tolerance)))
}

/// The way the cameras agree is up (their mean up vector), where they do.
pub(super) fn cameras_up(cameras: &[Camera]) -> Option<DVec3> {
    let sum: DVec3 = cameras.iter().map(|c| c.camera_to_world.y_axis.truncate().normalize_or_zero()).sum();
    let mean = sum / cameras.len().max(1) as f64;
    (mean.length() > 0.5).then(|| mean.normalize())
}

/// Whether `p` lies in front of every camera and inside its image.
pub(super) fn seen_by_all(cameras: &[Camera], p: DVec3) -> bool {
    cameras.iter().all(|c| c.project(p).is_some_and(|uv| c.intrinsics.contains(uv)))
}

/// The eigenvector of a symmetric 3x3 matrix with the smallest eigenvalue, by inverse iteration.
fn smallest_eigenvector(m: DMat3) -> Option<DVec3> {
    let shifted = m + DMat3::IDENTITY * (m.determinant().abs().cbrt() * 1e-9 + 1e-15);
    let inv = shifted.inverse();
    if !inv.is_finite() {
        return None;
    }
    let mut v = DVec3::new(0.577, 0.577, 0.577);
    for _ in 0..50 {
        v = (inv * v).normalize();
    }
    v.is_finite().then_some(v)
}
