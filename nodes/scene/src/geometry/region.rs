//! The object in a capture without masks: a region of space (a box, above the floor when there
//! is one) and the masks it gives each view with depth.
//!
//! Found from the depth maps alone: the point the cameras look at (nearest, in least squares,
//! to every optical axis), the floor as the dominant plane below it (RANSAC, facing the way the
//! cameras hold up, with a band as wide as the depth's own scatter of it), and the object as the
//! connected cluster of the remaining points with the most points near that point, reaching down
//! to the floor.
//! Without a floor only what every view sees can be the object. A view's mask is then the
//! pixels whose depth lands inside the region, with enclosed unmeasured holes filled (a LiDAR
//! dropout on the object is not a view through it).

use std::collections::{HashMap, HashSet};

use glam::{DMat3, DVec2, DVec3};

use crate::Camera;

mod consistency;
mod floor;
mod footprint;
mod mask;

use floor::{cameras_up, find_floor, seen_by_all};
pub use footprint::Footprint;
pub use mask::{Masked, mask_from_depth, mask_views, mask_views_with, z_depth_from_distance};

/// A plane `normal · p = offset`; "above" is the side the normal points to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: DVec3,
    pub offset: f64,
}

impl Plane {
    pub fn height(&self, p: DVec3) -> f64 {
        self.normal.dot(p) - self.offset
    }
}

/// Where the object is: inside the box and, when a floor was found, above it, or in the floor's
/// band where the object stands (its footprint).
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    pub min: DVec3,
    pub max: DVec3,
    pub floor: Option<Plane>,
    /// Points within this height of the floor belong to it, except over the footprint.
    pub floor_tolerance: f64,
    /// Where the object meets the floor, when a floor was found.
    pub footprint: Option<Footprint>,
}

impl Region {
    /// A box without a floor (a crop box given by the user).
    pub fn from_box(min: DVec3, max: DVec3) -> Self {
        Region { min, max, floor: None, floor_tolerance: 0.0, footprint: None }
    }

    pub fn contains(&self, p: DVec3) -> bool {
        if !(p.cmpge(self.min).all() && p.cmple(self.max).all()) {
            return false;
        }
        match self.floor {
            None => true,
            Some(f) => {
                let h = f.height(p);
                // In the floor's band, a point is the object's foot, or what a vessel holds at
                // its bottom, when it lies over the footprint; the floor elsewhere.
                h > self.floor_tolerance || (h > -self.floor_tolerance && self.footprint.as_ref().is_some_and(|fp| fp.covers(p)))
            }
        }
    }
}

/// The point nearest, in least squares, to every camera's optical axis: what an object-centred
/// capture looks at. `None` when the axes are (nearly) parallel.
pub fn look_at_point(cameras: &[Camera]) -> Option<DVec3> {
    let (mut a, mut b) = (DMat3::ZERO, DVec3::ZERO);
    for c in cameras {
        let d = -c.camera_to_world.z_axis.truncate().normalize();
        let proj = DMat3::IDENTITY - DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        a += proj;
        b += proj * c.center();
    }
    (a.determinant().abs() > 1e-6 * cameras.len().pow(3) as f64).then(|| a.inverse() * b)
}

/// World points of a view's z-depth map (0: not measured), every `stride`-th pixel.
pub fn depth_points(camera: &Camera, depth: &[f32], stride: u32) -> Vec<DVec3> {
    let k = camera.intrinsics;
    let mut out = Vec::new();
    for y in (0..k.height).step_by(stride.max(1) as usize) {
        for x in (0..k.width).step_by(stride.max(1) as usize) {
            if let Some(p) = pixel_point(camera, depth, x, y) {
                out.push(p);
            }
        }
    }
    out
}

fn pixel_point(camera: &Camera, depth: &[f32], x: u32, y: u32) -> Option<DVec3> {
    let k = camera.intrinsics;
    let z = depth[(y * k.width + x) as usize];
    if !(z > 0.0 && z.is_finite()) {
        return None;
    }
    let uv = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
    let (o, d) = camera.ray(uv);
    Some(o + d * (z as f64 * k.unproject_cv(uv).length()))
}

/// The object's region from posed depth maps: see the module's documentation. `cell` is the
/// clustering resolution (world units); `Err` says why no object was found.
pub fn find_region(cameras: &[Camera], points: &[DVec3], cell: f64) -> Result<Region, String> {
    if points.is_empty() {
        return Err("no view has depth: without masks n2p finds the object from depth maps (or give a crop box)".into());
    }
    let target = look_at_point(cameras).ok_or("the cameras' axes are parallel: give a crop box, n2p cannot tell what they look at")?;
    let eye = cameras.iter().map(Camera::center).sum::<DVec3>() / cameras.len().max(1) as f64;
    let found = find_floor(points, target, eye, cameras_up(cameras), 1.5 * cell);
    let (floor, tolerance) = match found {
        Some((f, band)) => (Some(f), band),
        None => (None, 1.5 * cell),
    };
    // Without a floor, only what every view sees can be the object: never the whole field.
    let above: Vec<DVec3> = points
        .iter()
        .copied()
        .filter(|p| match floor {
            Some(f) => f.height(*p) > tolerance,
            None => seen_by_all(cameras, *p),
        })
        .collect();
    // Occupied cells and their connected components (26-neighbourhood).
    let key = |p: DVec3| ((p / cell).floor().as_i64vec3()).to_array();
    let mut cells: HashMap<[i64; 3], usize> = HashMap::new();
    for p in &above {
        *cells.entry(key(*p)).or_default() += 1;
    }
    if cells.is_empty() {
        return Err("every measured point lies on the floor: there is no object above it".into());
    }
    let radius = 0.25 * (cameras.iter().map(|c| (c.center() - target).length()).sum::<f64>() / cameras.len().max(1) as f64);
    let mut component =
        object_cluster(&cells, cell, target, radius).ok_or("every measured point lies on the floor: there is no object above it")?;
    // The band the floor's search needed can be far wider than the region's 1.5 cells (a field's
    // depth of an aliased floor texture scatters by a tenth of the camera distance) and hides the
    // object's lower part (a bottle's body under its neck): the cluster grows down into it
    // through cells as densely held as the object's own surface, which the floor's scatter is not.
    let mut below: Vec<DVec3> = Vec::new();
    if let Some(f) = floor {
        below = points.iter().copied().filter(|p| f.height(*p) > 1.5 * cell && f.height(*p) <= tolerance).collect();
        grow_into_band(&mut component, &cells, &below, cell);
    }
    let object: Vec<DVec3> = above.iter().chain(&below).copied().filter(|p| component.contains(&key(*p))).collect();
    let (mut min, mut max) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in &object {
        min = min.min(*p);
        max = max.max(*p);
    }
    // A margin of a cell, so points on the box's faces are inside.
    let (mut min, mut max) = (min - cell, max + cell);
    if let Some(f) = floor {
        // The object stands on the floor: the box reaches down to it (the band above the floor
        // held the object's foot too), along the world axis nearest the floor's normal.
        let axis = (0..3).max_by(|&a, &b| f.normal[a].abs().total_cmp(&f.normal[b].abs())).unwrap_or(2);
        let centre = (min + max) * 0.5;
        let rest: f64 = (0..3).filter(|&a| a != axis).map(|a| f.normal[a] * centre[a]).sum();
        let on_floor = (f.offset - rest) / f.normal[axis];
        if f.normal[axis] > 0.0 {
            min[axis] = min[axis].min(on_floor);
        } else {
            max[axis] = max[axis].max(on_floor);
        }
    }
    // Inside the box, the floor is what lies within a cell and a half of it, however wide the
    // band its search needed, except over the object's footprint: its lowest layer of points
    // (three cells up from its lowest point) marks where it stands.
    let footprint = floor.and_then(|f| {
        let lowest = object.iter().map(|p| f.height(*p)).fold(f64::INFINITY, f64::min);
        let foot: Vec<DVec3> = object.iter().copied().filter(|p| f.height(*p) <= lowest + 3.0 * cell).collect();
        Footprint::of(&foot, &f, cell)
    });
    Ok(Region { min, max, floor, floor_tolerance: 1.5 * cell, footprint })
}

/// Grows the object's cells (`component`, from `cells` above the floor's band) into the band
/// (`below`: points between 1.5 cells above the floor and the band's top): a band cell joins
/// when it touches the object (26-neighbourhood) and holds at least a quarter of the points the
/// object's median cell holds (at least 3), as a surface does and a floor's scatter, spread thin
/// over many cells, does not.
fn grow_into_band(component: &mut HashSet<[i64; 3]>, cells: &HashMap<[i64; 3], usize>, below: &[DVec3], cell: f64) {
    let mut counts: Vec<usize> = component.iter().filter_map(|c| cells.get(c).copied()).collect();
    counts.sort_unstable();
    let dense = (counts.get(counts.len() / 2).copied().unwrap_or(0) / 4).max(3);
    let mut band: HashMap<[i64; 3], usize> = HashMap::new();
    for p in below {
        *band.entry(((*p / cell).floor().as_i64vec3()).to_array()).or_default() += 1;
    }
    let mut stack: Vec<[i64; 3]> = component.iter().copied().collect();
    while let Some(c) = stack.pop() {
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let n = [c[0] + dx, c[1] + dy, c[2] + dz];
                    if !component.contains(&n) && band.get(&n).is_some_and(|&k| k >= dense) {
                        component.insert(n);
                        stack.push(n);
                    }
                }
            }
        }
    }
}

/// The object's cells among occupied cells (`cells`: cell to point count, cells of side
/// `cell`): of the connected components (26-neighbourhood) coming within `radius` of `target`,
/// the one holding the most points and every other holding at least [`PART_SHARE`] of its
/// points (a floater in front of the object can lie nearer the point the cameras look at, but
/// holds few); the nearest where none comes that close.
fn object_cluster(cells: &HashMap<[i64; 3], usize>, cell: f64, target: DVec3, radius: f64) -> Option<HashSet<[i64; 3]>> {
    let mut order: Vec<[i64; 3]> = cells.keys().copied().collect();
    order.sort();
    let centre_of = |c: [i64; 3]| (DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) + 0.5) * cell;
    let mut label: HashMap<[i64; 3], usize> = HashMap::new();
    // Per component: its points and its nearest distance to the target.
    let mut components: Vec<(usize, f64)> = Vec::new();
    for &start in &order {
        if label.contains_key(&start) {
            continue;
        }
        let id = components.len();
        let (mut points, mut nearest) = (0usize, f64::INFINITY);
        label.insert(start, id);
        let mut stack = vec![start];
        while let Some(c) = stack.pop() {
            points += cells[&c];
            nearest = nearest.min((centre_of(c) - target).length());
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let n = [c[0] + dx, c[1] + dy, c[2] + dz];
                        if cells.contains_key(&n) && !label.contains_key(&n) {
                            label.insert(n, id);
                            stack.push(n);
                        }
                    }
                }
            }
        }
        components.push((points, nearest));
    }
    let near: Vec<usize> = (0..components.len()).filter(|&i| components[i].1 <= radius.max(2.0 * cell)).collect();
    let chosen: HashSet<usize> = if near.is_empty() {
        (0..components.len()).min_by(|&a, &b| components[a].1.total_cmp(&components[b].1)).into_iter().collect()
    } else {
        // A field's depth breaks thin parts apart (a shelf's boards from its posts): every part
        // near the target holding a share of the largest's points is the object too.
        let largest = near.iter().map(|&i| components[i].0).max().unwrap_or(0);
        near.into_iter().filter(|&i| components[i].0 as f64 >= PART_SHARE * largest as f64).collect()
    };
    if chosen.is_empty() {
        return None;
    }
    Some(label.into_iter().filter(|(_, id)| chosen.contains(id)).map(|(c, _)| c).collect())
}

/// The share of the largest cluster's points another cluster near the target must hold to be
/// part of the object rather than a floater.
const PART_SHARE: f64 = 0.05;

/// The region of a scene's object, found from its depth maps at a cell of 1/100 of the median
/// camera distance to the point they look at.
pub fn find_scene_region(scene: &crate::Scene) -> Result<Region, String> {
    find_region_in(&scene.cameras(), |i| scene.depth(i).map_err(|e| e.to_string()))
}

/// The region of the object the cameras see, from each view's z-depth map (`depth_of(i)`:
/// `None` for a view without one), at a cell of 1/100 of the median camera distance to the
/// point they look at.
pub fn find_region_in(cameras: &[Camera], mut depth_of: impl FnMut(usize) -> Result<Option<Vec<f32>>, String>) -> Result<Region, String> {
    let (cell, stride) = clustering_grid(cameras)?;
    // One view's depth at a time: a capture's maps need not all fit in memory at once.
    let mut points = Vec::new();
    for (i, c) in cameras.iter().enumerate() {
        if let Some(d) = depth_of(i)? {
            points.extend(depth_points(c, &d, stride));
        }
    }
    find_region(cameras, &points, cell)
}

/// The region of the object in a radiance field's rendered z-depth (one map per camera, 0
/// where the ray stayed transparent): as [`find_region_in`], but a point that most of the other
/// views see through is left out first. A field explains what one view alone shows (an
/// aliased floor texture, a reflection) with haze in front of that view, which lies in free
/// space for the others; a surface is seen, or hidden behind something nearer, by every view.
pub fn find_region_in_field_depth(cameras: &[Camera], depths: &[Vec<f32>]) -> Result<Region, String> {
    let (cell, stride) = clustering_grid(cameras)?;
    let tolerance = consistency::SEE_THROUGH_CELLS * cell;
    let mut points = Vec::new();
    for (i, (c, d)) in cameras.iter().zip(depths).enumerate() {
        points.extend(depth_points(c, d, stride).into_iter().filter(|p| !consistency::seen_through(cameras, depths, i, *p, tolerance)));
    }
    find_region(cameras, &points, cell)
}

/// The clustering cell (1/100 of the median camera distance to the point the cameras look at)
/// and the pixel stride that samples about 400 000 depth points in all, whatever the maps' sizes.
fn clustering_grid(cameras: &[Camera]) -> Result<(f64, u32), String> {
    let target = look_at_point(cameras).ok_or("the cameras' axes are parallel: give a crop box, n2p cannot tell what they look at")?;
    let mut distances: Vec<f64> = cameras.iter().map(|c| (c.center() - target).length()).collect();
    distances.sort_by(f64::total_cmp);
    let cell = distances.get(distances.len() / 2).copied().unwrap_or(1.0) / 100.0;
    let pixels: u64 = cameras.iter().map(|c| c.intrinsics.width as u64 * c.intrinsics.height as u64).sum();
    let stride = ((pixels as f64 / 400_000.0).sqrt().ceil() as u32).max(1);
    Ok((cell, stride))
}

#[cfg(test)]
mod tests {
    use super::floor::SplitMix;
    use super::*;
    use crate::synth::{Floor, Object, Surroundings, SynthOptions, Texture, render_view};
    use image::GrayImage;

    /// The mug on a wooden floor with a backdrop, rendered as a camera without masks sees it:
    /// (cameras, depth maps, true silhouettes, the object's true bounds).
    /// Cameras, depth maps, true silhouettes and the object's true bounds.
    type Rendered = (Vec<Camera>, Vec<Vec<f32>>, Vec<GrayImage>, (DVec3, DVec3));

    fn mug_on_floor(views: usize, size: u32) -> Rendered {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/mug.ron");
        let mut desc: crate::synth::SynthScene = ron::from_str(&std::fs::read_to_string(&path).expect("mug.ron")).expect("desc");
        let wood = Texture::Wood { light: (0.8, 0.65, 0.45), dark: (0.5, 0.35, 0.2), ring: 0.02 };
        desc.surroundings = Some(Surroundings { floor: Some(Floor { size: 2.0, texture: wood }), backdrop: (0.5, 0.55, 0.6) });
        let obj = Object::build(desc, path.parent().expect("dir")).expect("builds");
        let opts = SynthOptions { views, width: size, height: size, ..Default::default() };
        let rendered: Vec<_> = obj.rig(&opts).into_iter().map(|c| render_view(&obj, c, 0)).collect();
        let masks = rendered.iter().map(|v| GrayImage::from_fn(size, size, |x, y| image::Luma([v.rgba.get_pixel(x, y).0[3]]))).collect();
        let cameras = rendered.iter().map(|v| v.camera).collect();
        (cameras, rendered.into_iter().map(|v| v.depth_z).collect(), masks, obj.bounds())
    }

    /// The intersection over union, over all views, of the masks `region` gives each view's
    /// depth and the true silhouettes.
    fn masks_iou(cameras: &[Camera], depths: &[Vec<f32>], silhouettes: &[GrayImage], region: &Region) -> f64 {
        let (mut both, mut either) = (0u64, 0u64);
        for ((c, d), t) in cameras.iter().zip(depths).zip(silhouettes) {
            let m = mask_from_depth(c, d, region);
            for (a, b) in m.pixels().zip(t.pixels()) {
                both += (a.0[0] > 0 && b.0[0] > 0) as u64;
                either += (a.0[0] > 0 || b.0[0] > 0) as u64;
            }
        }
        both as f64 / either as f64
    }

    #[test]
    fn the_object_is_found_above_the_floor_and_its_masks_match_the_true_silhouettes() {
        let (cameras, depths, truth, (lo, hi)) = mug_on_floor(16, 96);
        let points: Vec<DVec3> = cameras.iter().zip(&depths).flat_map(|(c, d)| depth_points(c, d, 1)).collect();
        let target = look_at_point(&cameras).expect("an object-centred rig");
        assert!((target - (lo + hi) * 0.5).length() < 1e-6, "the rig looks at the object's centre: {target}");
        let distance = (cameras[0].center() - target).length();
        let region = find_region(&cameras, &points, distance / 100.0).expect("found");
        let floor = region.floor.expect("the floor is found");
        assert!(floor.normal.dot(DVec3::Z) > 0.999 && (floor.offset - lo.z).abs() < 1e-3, "{floor:?} against z = {}", lo.z);
        // The box holds the object and little else: within two cells of its true bounds.
        let cell = distance / 100.0;
        for (got, want, side) in [(region.min, lo, "min"), (region.max, hi, "max")] {
            let off = (got - want).abs().max_element();
            assert!(off < 2.5 * cell, "{side}: {got} against {want} ({off:.4} m off, cell {cell:.4})");
        }
        // Derived masks against the true silhouettes.
        let iou = masks_iou(&cameras, &depths, &truth, &region);
        assert!(iou > 0.97, "intersection over union {iou:.4}");
    }

    #[test]
    fn a_hole_in_the_depth_on_the_object_stays_object_and_one_in_the_floor_does_not() {
        let (cameras, mut depths, truth, _) = mug_on_floor(8, 64);
        let points: Vec<DVec3> = cameras.iter().zip(&depths).flat_map(|(c, d)| depth_points(c, d, 1)).collect();
        let distance = (cameras[0].center() - look_at_point(&cameras).expect("target")).length();
        let region = find_region(&cameras, &points, distance / 100.0).expect("found");
        // A LiDAR dropout in the middle of the object in view 0, and one on the floor.
        let (w, t) = (64u32, &truth[0]);
        // Inside the silhouette with every neighbour object and measured (a pixel beside the
        // handle's opening touches the unmeasured backdrop, which no rule can tell from a view
        // through the object).
        let on_object = (0..64 * 64).find(|&i| {
            let (x, y) = ((i % w) as i32, (i / w) as i32);
            (2..62).contains(&x)
                && (2..62).contains(&y)
                && (-1..=1).all(|dy| {
                    (-1..=1).all(|dx| {
                        let (nx, ny) = ((x + dx) as u32, (y + dy) as u32);
                        t.get_pixel(nx, ny).0[0] > 0 && depths[0][(ny * w + nx) as usize] > 0.0
                    })
                })
        });
        let on_floor = (0..64 * 64).rev().find(|&i| t.get_pixel(i % w, i / w).0[0] == 0 && depths[0][i as usize] > 0.0);
        let (a, b) = (on_object.expect("an object pixel") as usize, on_floor.expect("a floor pixel") as usize);
        depths[0][a] = 0.0;
        depths[0][b] = 0.0;
        let m = mask_from_depth(&cameras[0], &depths[0], &region);
        assert_eq!(m.get_pixel(a as u32 % w, a as u32 / w).0[0], 255, "a hole on the object is object");
        assert_eq!(m.get_pixel(b as u32 % w, b as u32 / w).0[0], 0, "a hole in the floor is background");
    }

    /// Depth as a field renders it: every distance off by a few percent, and a share of
    /// floaters well in front of the surface (deterministic).
    fn as_a_field_renders(depths: &mut [Vec<f32>], noise: f64, floaters: f64) {
        let mut rng = SplitMix(7);
        let mut uniform = || (rng.below(1 << 24) as f64 + 0.5) / (1u64 << 24) as f64;
        for d in depths.iter_mut().flat_map(|d| d.iter_mut()).filter(|d| **d > 0.0) {
            let gauss = (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
            let scale = if uniform() < floaters { 0.3 + 0.6 * uniform() } else { 1.0 + noise * gauss };
            *d = (*d as f64 * scale) as f32;
        }
    }

    #[test]
    fn the_floor_is_found_in_a_fields_noisy_depth_and_the_object_stays_small() {
        let (cameras, mut depths, silhouettes, (lo, hi)) = mug_on_floor(16, 64);
        as_a_field_renders(&mut depths, 0.02, 0.01);
        let region = find_region_in(&cameras, |i| Ok(Some(depths[i].clone()))).expect("found");
        let floor = region.floor.expect("the floor is found through the noise");
        assert!(floor.normal.dot(DVec3::Z) > 0.98, "{floor:?}");
        let (size, truth) = (region.max - region.min, hi - lo);
        let distance = (cameras[0].center() - look_at_point(&cameras).expect("target")).length();
        for a in 0..3 {
            assert!(size[a] < 1.3 * truth[a] + 0.08 * distance, "axis {a}: the region is {size} for an object of {truth}");
        }
        assert!(region.min.z < lo.z + 0.03 * distance, "the region reaches down to the floor: {} against {}", region.min.z, lo.z);
        let iou = masks_iou(&cameras, &depths, &silhouettes, &region);
        assert!(iou > 0.9, "intersection over union {iou:.4} from noisy depth");
    }

    /// Noise alone does not hide a floor: at a tenth of the distance and more (what a field's
    /// depth of an aliased floor scatters by) the search still finds it to within a few
    /// millimetres. A field that puts a haze over the floor biases its depth instead, which no
    /// plane fit undoes (docs/scenes.md, "Photos alone: the benchmark").
    #[test]
    fn the_floor_is_found_through_depth_noise_of_a_tenth_of_the_distance() {
        for noise in [0.08, 0.12] {
            let (cameras, mut depths, _, (lo, _)) = mug_on_floor(16, 64);
            as_a_field_renders(&mut depths, noise, 0.01);
            let region = find_region_in(&cameras, |i| Ok(Some(depths[i].clone()))).expect("found");
            let floor = region.floor.expect("the floor is found through the noise");
            assert!(floor.normal.dot(DVec3::Z) > 0.999, "noise {noise}: {floor:?}");
            assert!((floor.offset - lo.z).abs() < 0.005, "noise {noise}: the floor at {} against {}", floor.offset, lo.z);
        }
    }

    #[test]
    fn the_object_is_the_cluster_with_the_most_points_near_the_target_not_the_nearest_speck() {
        let mut cells = HashMap::new();
        // A floater of two cells right by the target, and the object: a 4x4x4 block of cells a
        // few cells off, ten points a cell.
        cells.insert([0, 0, 1], 3);
        cells.insert([0, 0, 2], 3);
        for x in 4..8 {
            for y in 0..4 {
                for z in 0..4 {
                    cells.insert([x, y, z], 10);
                }
            }
        }
        let chosen = object_cluster(&cells, 0.01, DVec3::ZERO, 0.1).expect("a cluster");
        assert_eq!(chosen.len(), 64, "the block, not the floater");
        // A part broken off the block (a shelf's post, apart in a field's depth) is the object too.
        for z in 0..6 {
            cells.insert([4, -3, z], 10);
        }
        assert_eq!(object_cluster(&cells, 0.01, DVec3::ZERO, 0.1).expect("a cluster").len(), 70, "the block and its post");
        for z in 0..6 {
            cells.remove(&[4, -3, z]);
        }
        // Beyond the radius, the nearest is all there is to go by.
        let far = object_cluster(&cells, 0.01, DVec3::splat(-1.0), 0.1).expect("a cluster");
        assert_eq!(far.len(), 2);
    }

    /// A ring foot (a mug's bottom) covers its inside, where the vessel's bottom lies; four feet
    /// (a table's) do not cover the floor between them; a point in the floor's band is object
    /// only over the footprint.
    #[test]
    fn a_footprint_fills_what_a_foot_encloses_and_nothing_between_separate_feet() {
        let floor = Plane { normal: DVec3::Z, offset: 0.0 };
        let cell = 0.01;
        let ring: Vec<DVec3> =
            (0..200).map(|i| i as f64 * std::f64::consts::TAU / 200.0).map(|a| DVec3::new(0.1 * a.cos(), 0.1 * a.sin(), 0.02)).collect();
        let fp = Footprint::of(&ring, &floor, cell).expect("a footprint");
        assert!(fp.covers(DVec3::new(0.0, 0.0, 0.0)) && fp.covers(DVec3::new(0.05, -0.03, 0.001)), "the ring's inside");
        assert!(!fp.covers(DVec3::new(0.2, 0.0, 0.0)) && !fp.covers(DVec3::new(0.0, -0.16, 0.0)), "the floor beyond it");
        let mut feet = Vec::new();
        for (x, y) in [(-0.3, -0.2), (0.3, -0.2), (-0.3, 0.2), (0.3, 0.2)] {
            for i in 0..20 {
                let a = i as f64 * std::f64::consts::TAU / 20.0;
                feet.push(DVec3::new(x + 0.015 * a.cos(), y + 0.015 * a.sin(), 0.02));
            }
        }
        let fp = Footprint::of(&feet, &floor, cell).expect("a footprint");
        assert!(fp.covers(DVec3::new(0.3, 0.2, 0.0)), "under a foot");
        assert!(!fp.covers(DVec3::new(0.0, 0.0, 0.0)), "the floor between the legs is not enclosed");
        let region = Region {
            min: DVec3::splat(-1.0),
            max: DVec3::splat(1.0),
            floor: Some(floor),
            floor_tolerance: 0.015,
            footprint: Footprint::of(&ring, &floor, cell),
        };
        assert!(region.contains(DVec3::new(0.0, 0.0, 0.005)), "a vessel's bottom, in the floor's band");
        assert!(!region.contains(DVec3::new(0.5, 0.0, 0.005)), "the floor beside it");
        assert!(region.contains(DVec3::new(0.5, 0.0, 0.05)), "above the band");
        assert!(!region.contains(DVec3::new(0.0, 0.0, -0.05)), "below the floor");
    }

    #[test]
    fn without_depth_or_a_target_the_reason_is_given() {
        let (cameras, _, _, _) = mug_on_floor(4, 16);
        assert!(find_region(&cameras, &[], 0.01).unwrap_err().contains("no view has depth"));
        let parallel = vec![cameras[0]; 3];
        assert!(find_region(&parallel, &[DVec3::ZERO], 0.01).unwrap_err().contains("parallel"));
    }
}
