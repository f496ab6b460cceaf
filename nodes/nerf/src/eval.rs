//! Judging a trained field against ground truth: PSNR on held-out views, median-depth error,
//! and the Chamfer distance of the extracted points to the true surface.

use glam::DVec2;

use super::train::{Field, View, render_view};
use n2p_scene::geometry::Knn;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewScore {
    pub psnr: f32,
    /// Median |predicted − true| distance from the camera, world units, over pixels both see.
    pub depth_median_abs_error: f32,
    pub depth_pixels: usize,
}

/// PSNR over white (the reference's background) and depth error for one view; `true_z` is the
/// true z-depth per pixel (0 where the ray misses).
pub fn score_view(field: &Field, view: &View, true_z: &[f32]) -> ViewScore {
    let (color, _opacity, depth) = render_view(field, &view.camera, [1.0; 3]);
    let mut se = 0.0f64;
    for (c, px) in color.iter().zip(&view.rgba) {
        for k in 0..3 {
            let target = px[k] * px[3] + (1.0 - px[3]);
            se += ((c[k] - target) as f64).powi(2);
        }
    }
    let mse = se / (3 * color.len()) as f64;
    let w = view.camera.intrinsics.width as usize;
    let mut errs: Vec<f32> = Vec::new();
    for (k, (&pred, &z)) in depth.iter().zip(true_z).enumerate() {
        if pred > 0.0 && z > 0.0 {
            let dir = view.camera.intrinsics.unproject_cv(DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5));
            let true_dist = z as f64 * dir.length();
            errs.push((pred as f64 - true_dist).abs() as f32);
        }
    }
    errs.sort_by(f32::total_cmp);
    ViewScore {
        psnr: (-10.0 * mse.max(1e-12).log10()) as f32,
        depth_median_abs_error: errs.get(errs.len() / 2).copied().unwrap_or(f32::NAN),
        depth_pixels: errs.len(),
    }
}

/// Symmetric Chamfer distance (mean nearest-neighbour distance both ways, averaged).
pub fn chamfer(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    if a.is_empty() || b.is_empty() {
        return f32::INFINITY;
    }
    let one_way = |from: &[[f32; 3]], to: &[[f32; 3]]| {
        let knn = Knn::new(to);
        from.iter().map(|p| knn.nearest_one(p).map_or(0.0, |n| n.1 as f64)).sum::<f64>() / from.len() as f64
    };
    (0.5 * (one_way(a, b) + one_way(b, a))) as f32
}
