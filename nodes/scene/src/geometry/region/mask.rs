//! A view's mask from its depth and the object's region, for every view without one.

use glam::DVec2;
use image::GrayImage;

use super::{Region, pixel_point};
use crate::Camera;

/// A view's mask from its depth: pixels whose point lies in the region, plus enclosed pixels
/// without depth (holes in the sensor's map, not views through the object).
pub fn mask_from_depth(camera: &Camera, depth: &[f32], region: &Region) -> GrayImage {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let mut inside = vec![false; (w * h) as usize];
    let mut unmeasured = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            match pixel_point(camera, depth, x, y) {
                Some(p) => inside[i] = region.contains(p),
                None => unmeasured[i] = true,
            }
        }
    }
    // Unmeasured pixels reachable from the border through unmeasured pixels are background.
    let mut open = vec![false; (w * h) as usize];
    let mut stack: Vec<(u32, u32)> = Vec::new();
    for x in 0..w {
        stack.extend([(x, 0), (x, h - 1)]);
    }
    for y in 0..h {
        stack.extend([(0, y), (w - 1, y)]);
    }
    while let Some((x, y)) = stack.pop() {
        let i = (y * w + x) as usize;
        if !unmeasured[i] || open[i] {
            continue;
        }
        open[i] = true;
        if x > 0 {
            stack.push((x - 1, y));
        }
        if y > 0 {
            stack.push((x, y - 1));
        }
        if x + 1 < w {
            stack.push((x + 1, y));
        }
        if y + 1 < h {
            stack.push((x, y + 1));
        }
    }
    // An enclosed hole belongs to the object only when the object surrounds it; a hole in the
    // floor stays background.
    let mut mask = GrayImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let hole = unmeasured[i] && !open[i] && next_to_object(&inside, &unmeasured, w, x, y);
            mask.put_pixel(x, y, image::Luma([if inside[i] || hole { 255 } else { 0 }]));
        }
    }
    mask
}

/// Whether the nearest measured pixels to the left and to the right of (x, y) in its row are
/// both object.
fn next_to_object(inside: &[bool], unmeasured: &[bool], w: u32, x: u32, y: u32) -> bool {
    let row = (y * w) as usize..((y + 1) * w) as usize;
    let (inside, unmeasured) = (&inside[row.clone()], &unmeasured[row]);
    let x = x as usize;
    let left = (0..x).rev().find(|&i| !unmeasured[i]).is_some_and(|i| inside[i]);
    let right = (x + 1..w as usize).find(|&i| !unmeasured[i]).is_some_and(|i| inside[i]);
    left && right
}

/// A z-depth map (along the optical axis, as [`mask_from_depth`] reads) from a map of distances
/// from the camera centre (as a field renders them); 0 stays unmeasured.
pub fn z_depth_from_distance(camera: &Camera, distance: &[f32]) -> Vec<f32> {
    let k = camera.intrinsics;
    distance
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let uv = DVec2::new((i as u32 % k.width) as f64 + 0.5, (i as u32 / k.width) as f64 + 0.5);
            if d > 0.0 { (d as f64 / k.unproject_cv(uv).length()) as f32 } else { 0.0 }
        })
        .collect()
}

/// What [`mask_views`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Masked {
    /// Views without a mask that now have one from their depth.
    pub masked: usize,
    /// Views without a mask and without depth, left as all object.
    pub without_depth: usize,
}

/// Gives every view without a mask the mask of `region` from its depth (a PNG mask,
/// [`crate::MaskSource::Region`]).
pub fn mask_views(scene: &mut crate::Scene, region: &Region) -> Result<Masked, crate::ViewError> {
    mask_views_with(scene, region, |scene, i| scene.depth(i))
}

/// [`mask_views`] with each view's z-depth from `depth_of` (`None`: the view has none).
pub fn mask_views_with(
    scene: &mut crate::Scene,
    region: &Region,
    mut depth_of: impl FnMut(&crate::Scene, usize) -> Result<Option<Vec<f32>>, crate::ViewError>,
) -> Result<Masked, crate::ViewError> {
    let mut done = Masked::default();
    for i in 0..scene.len() {
        if scene.header.views[i].mask != crate::MaskSource::None {
            continue;
        }
        let Some(depth) = depth_of(scene, i)? else {
            done.without_depth += 1;
            continue;
        };
        let view = &scene.header.views[i];
        let mask = mask_from_depth(&view.camera, &depth, region);
        let area = mask.pixels().filter(|p| p.0[0] > 0).count() as u64;
        let mut png = std::io::Cursor::new(Vec::new());
        mask.write_to(&mut png, image::ImageFormat::Png)
            .map_err(|e| crate::ViewError::new(format!("encoding the mask of {}: {e}", view.name)))?;
        scene.masks[i] = Some(png.into_inner());
        let view = &mut scene.header.views[i];
        view.mask = crate::MaskSource::Region;
        view.mask_area = area;
        done.masked += 1;
    }
    Ok(done)
}
