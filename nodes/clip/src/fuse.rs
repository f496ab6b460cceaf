//! Patch fusion: a CLIP feature per source point, averaged over the views that see it
//! (REFERENCE section 1, "fuse CLIP").
//!
//! Per view: project every point, keep it if the P x P patch around its pixel fits inside the
//! image and it is not occluded (`dist <= depth + occ_thr`, distances from the camera centre in
//! world units), crop, resize to 224 and normalise as OpenCLIP does, encode only those visible
//! pairs in full batches, and add each embedding to its point's sum. Views are decoded one at a
//! time, so memory is one image, one batch of pixels and the per-point sums.
//!
//! The threshold is given in field ("ns") units and divided by the scene scale to reach world
//! units, as the paper intends; the reference code multiplies by the scale instead.

use glam::DVec3;
use image::RgbImage;
use rayon::prelude::*;

use super::preprocess::{SIZE, preprocess};
use n2p_scene::Camera;

/// What turns preprocessed patches into embeddings (the CLIP image tower; tests use others).
pub trait PatchEncoder: Sync {
    fn dim(&self) -> usize;
    /// `n` patches of `3 * 224 * 224` values in, `n * dim` values out.
    fn encode(&self, pixels: &[f32], n: usize) -> Result<Vec<f32>, String>;
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuseParams {
    /// Patch side P in pixels of the view.
    pub patch: u32,
    /// Occlusion tolerance in world units.
    pub occlusion: f64,
    /// Patches per encoder call.
    pub batch: usize,
    /// Encode one patch per pixel of a view and share it among the points that project there.
    pub dedup: bool,
}

/// A point's patch in one view: the point and the patch's centre pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Visible {
    pub point: usize,
    pub pixel: (u32, u32),
}

/// The points of `points` (world space) that view `camera` sees with a whole patch, given the
/// view's distance map (`depth`, `dw x dh`, world units from the camera centre).
pub fn visible(points: &[[f32; 3]], camera: &Camera, depth: &[f32], (dw, dh): (u32, u32), params: &FuseParams) -> Vec<Visible> {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let half = params.patch / 2;
    let centre = camera.center();
    points
        .par_iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let pw = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let uv = camera.project(pw)?;
            if !(uv.x.is_finite() && uv.y.is_finite()) || uv.x < 0.0 || uv.y < 0.0 {
                return None;
            }
            let (x, y) = (uv.x.floor() as u32, uv.y.floor() as u32);
            if x < half || y < half || x + (params.patch - half) > w || y + (params.patch - half) > h {
                return None;
            }
            let (dx, dy) = ((x as u64 * dw as u64 / w as u64) as usize, (y as u64 * dh as u64 / h as u64) as usize);
            let observed = *depth.get(dy * dw as usize + dx)?;
            let dist = (pw - centre).length();
            // An unobserved pixel (no surface, depth 0 or non-finite) hides nothing.
            let occluded = observed.is_finite() && observed > 0.0 && dist > observed as f64 + params.occlusion;
            (!occluded).then_some(Visible { point: i, pixel: (x, y) })
        })
        .collect()
}

/// The P x P patch centred on `pixel`, preprocessed as OpenCLIP does (bicubic up to 224).
pub fn patch_pixels(img: &RgbImage, pixel: (u32, u32), patch: u32, out: &mut [f32]) {
    let half = patch / 2;
    let crop = image::imageops::crop_imm(img, pixel.0 - half, pixel.1 - half, patch, patch).to_image();
    out.copy_from_slice(&preprocess(&crop));
}

/// Running per-point sums of embeddings and view counts.
pub struct Accumulator {
    pub dim: usize,
    pub sums: Vec<f32>,
    pub counts: Vec<u32>,
}

impl Accumulator {
    pub fn new(points: usize, dim: usize) -> Self {
        Self { dim, sums: vec![0.0; points * dim], counts: vec![0; points] }
    }

    /// Averages and L2-normalises the points seen at least once; returns their indices and features.
    pub fn finish(self) -> (Vec<usize>, Vec<f32>) {
        let mut keep = Vec::new();
        let mut out = Vec::new();
        for (i, &c) in self.counts.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let row = &self.sums[i * self.dim..(i + 1) * self.dim];
            let n = row.iter().map(|x| x * x).sum::<f32>().sqrt();
            keep.push(i);
            out.extend(row.iter().map(|x| if n > 0.0 { x / n } else { 0.0 }));
        }
        (keep, out)
    }
}

/// Encodes the visible patches of one view in batches and adds them to `acc`; returns the
/// number of patches encoded. `cancelled` is polled between batches.
pub fn fuse_view(
    img: &RgbImage,
    seen: &[Visible],
    encoder: &dyn PatchEncoder,
    params: &FuseParams,
    acc: &mut Accumulator,
    cancelled: &dyn Fn() -> bool,
) -> Result<usize, String> {
    // With de-duplication each distinct pixel is one patch shared by its points.
    let mut groups: Vec<((u32, u32), Vec<usize>)> = Vec::new();
    if params.dedup {
        let mut sorted = seen.to_vec();
        sorted.sort_by_key(|v| (v.pixel.1, v.pixel.0, v.point));
        for v in sorted {
            match groups.last_mut() {
                Some((px, pts)) if *px == v.pixel => pts.push(v.point),
                _ => groups.push((v.pixel, vec![v.point])),
            }
        }
    } else {
        groups = seen.iter().map(|v| (v.pixel, vec![v.point])).collect();
    }
    let plane = (3 * SIZE * SIZE) as usize;
    let batch = params.batch.max(1);
    let mut pixels = vec![0.0f32; batch.min(groups.len()) * plane];
    for chunk in groups.chunks(batch) {
        if cancelled() {
            return Err("cancelled".into());
        }
        let buf = &mut pixels[..chunk.len() * plane];
        buf.par_chunks_mut(plane).zip(chunk.par_iter()).for_each(|(out, (px, _))| patch_pixels(img, *px, params.patch, out));
        let emb = encoder.encode(buf, chunk.len())?;
        if emb.len() != chunk.len() * acc.dim {
            return Err(format!("the encoder returned {} values for {} patches of {}", emb.len(), chunk.len(), acc.dim));
        }
        for ((_, pts), e) in chunk.iter().zip(emb.chunks_exact(acc.dim)) {
            for &p in pts {
                acc.counts[p] += 1;
                for (s, x) in acc.sums[p * acc.dim..(p + 1) * acc.dim].iter_mut().zip(e) {
                    *s += x;
                }
            }
        }
    }
    Ok(groups.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat4;
    use n2p_scene::{Camera, Intrinsics};

    /// A camera at (0, 0, 3) looking down -z (OpenGL convention), 100 x 80 pixels.
    fn camera() -> Camera {
        let intrinsics = Intrinsics { fx: 100.0, fy: 100.0, cx: 50.0, cy: 40.0, width: 100, height: 80, distortion: Default::default() };
        Camera { intrinsics, camera_to_world: DMat4::from_translation(DVec3::new(0.0, 0.0, 3.0)) }
    }

    fn params() -> FuseParams {
        FuseParams { patch: 10, occlusion: 0.01, batch: 4, dedup: false }
    }

    #[test]
    fn visibility_needs_a_whole_patch_and_an_unoccluded_point() {
        let cam = camera();
        // A wall at z = 0 (distance 3 along the axis); depth map at half resolution.
        let (dw, dh) = (50u32, 40u32);
        let mut depth = vec![0.0f32; (dw * dh) as usize];
        for y in 0..dh {
            for x in 0..dw {
                let uv = glam::DVec2::new(x as f64 * 2.0 + 1.0, y as f64 * 2.0 + 1.0);
                let (o, d) = cam.ray(uv);
                depth[(y * dw + x) as usize] = (-o.z / d.z * d.length()) as f32;
            }
        }
        let points = [
            [0.0, 0.0, 0.0],     // on the wall, centre: visible
            [0.0, 0.0, -0.5],    // behind the wall: occluded
            [0.0, 0.0, 0.005],   // just in front: visible
            [0.0, 0.0, -0.005],  // within the tolerance behind: visible
            [1.4, 0.0, 0.0],     // projects to x = 96.7: the patch does not fit
            [0.0, 0.0, 5.0],     // behind the camera
            [-1.45, -1.15, 0.0], // x = 1.7, y = 1.7: the patch does not fit
        ];
        let seen: Vec<usize> = visible(&points, &cam, &depth, (dw, dh), &params()).iter().map(|v| v.point).collect();
        assert_eq!(seen, vec![0, 2, 3]);
        // Without depth (zeros) nothing is occluded.
        let none = vec![0.0f32; (dw * dh) as usize];
        let seen: Vec<usize> = visible(&points, &cam, &none, (dw, dh), &params()).iter().map(|v| v.point).collect();
        assert_eq!(seen, vec![0, 1, 2, 3]);
    }

    /// Encodes a patch as its mean (r, g, b) after normalisation.
    struct MeanColour;
    impl PatchEncoder for MeanColour {
        fn dim(&self) -> usize {
            3
        }
        fn encode(&self, pixels: &[f32], n: usize) -> Result<Vec<f32>, String> {
            let plane = (SIZE * SIZE) as usize;
            Ok(pixels
                .chunks_exact(3 * plane)
                .take(n)
                .flat_map(|p| (0..3).map(move |c| p[c * plane..(c + 1) * plane].iter().sum::<f32>() / plane as f32 + 3.0))
                .collect())
        }
    }

    #[test]
    fn features_average_the_views_and_dedup_shares_patches() {
        // Left half red, right half blue.
        let img = RgbImage::from_fn(100, 80, |x, _| if x < 50 { image::Rgb([255, 0, 0]) } else { image::Rgb([0, 0, 255]) });
        let seen =
            vec![Visible { point: 0, pixel: (20, 40) }, Visible { point: 1, pixel: (80, 40) }, Visible { point: 2, pixel: (80, 40) }];
        for dedup in [false, true] {
            let mut acc = Accumulator::new(4, 3);
            let p = FuseParams { dedup, batch: 2, ..params() };
            let n = fuse_view(&img, &seen, &MeanColour, &p, &mut acc, &|| false).expect("fuses");
            assert_eq!(n, if dedup { 2 } else { 3 });
            let (keep, f) = acc.finish();
            assert_eq!(keep, vec![0, 1, 2], "point 3 is seen by no view and dropped");
            assert!(f[0] > f[2] && f[5] > f[3], "red left, blue right: {f:?}");
            assert_eq!(&f[3..6], &f[6..9]);
            assert!((f[..3].iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-5);
        }
    }

    /// On a synthetic scene: the decisions from the rendered depth maps agree with ray casting
    /// the analytic object (is the first hit from the camera the point itself?).
    #[test]
    fn visibility_on_a_synthetic_scene_matches_ray_casting_the_object() {
        let dir = tempfile::tempdir().expect("tmp");
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/mug.ron");
        let obj = n2p_scene::synth::Object::load(&root).expect("loads");
        let gt = n2p_scene::testing::scene_with_points("mug.ron", dir.path(), 6, 256, 3000).expect("synthetic scene");
        let scene = n2p_scene::nerfstudio::load(dir.path(), &Default::default()).expect("loads");
        let points: Vec<[f32; 3]> = gt.points.iter().map(|p| p.position.map(|x| x as f32)).collect();
        let tr = scene.header.transform;
        let p = FuseParams { patch: 8, occlusion: tr.length_to_world(0.01), batch: 8, dedup: false };
        let (mut agree, mut total, mut seen_total, mut false_occluded) = (0usize, 0usize, 0usize, 0usize);
        for (i, cam) in scene.cameras().iter().enumerate() {
            let z = scene.depth(i).expect("depth").expect("has depth");
            let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
            // z-depth to distance from the centre, per pixel centre.
            let dist: Vec<f32> = (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .map(|(x, y)| {
                    let (_, d) = cam.ray(glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                    let zc = cam.world_to_cv(cam.center() + d).z;
                    (z[(y * w + x) as usize] as f64 / zc) as f32
                })
                .collect();
            let decided: std::collections::HashSet<usize> = visible(&points, cam, &dist, (w, h), &p).iter().map(|v| v.point).collect();
            seen_total += decided.len();
            let half = p.patch / 2;
            for (k, q) in points.iter().enumerate() {
                let pw = DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64);
                let Some(uv) = cam.project(pw) else { continue };
                let (x, y) = (uv.x.floor(), uv.y.floor());
                if x < half as f64 || y < half as f64 || x + half as f64 > w as f64 || y + half as f64 > h as f64 {
                    continue;
                }
                let to = pw - cam.center();
                let truth = obj.intersect(cam.center(), to.normalize()).is_none_or(|(t, _, _)| t >= to.length() - p.occlusion);
                total += 1;
                agree += usize::from(truth == decided.contains(&k));
                if truth && !decided.contains(&k) {
                    false_occluded += 1;
                }
            }
        }
        assert!(seen_total > 500 && seen_total < total, "{seen_total} of {total} decisions visible");
        assert!(
            agree as f64 > 0.97 * total as f64,
            "{agree} of {total} decisions agree with ray casting ({false_occluded} falsely occluded)"
        );
    }
}
