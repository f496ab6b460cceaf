//! `n2p scene synth`: a deterministic CPU ray caster that writes complete nerfstudio-format
//! scenes of objects built from parts, with exact ground truth (mass, volume, per-part
//! materials, and surface points with their property values). Views sit on a hemisphere rig
//! like ABO-500's; each view is an RGBA PNG (alpha = mask), a 16-bit depth PNG (z-depth) and a
//! frame in `transforms.json`.

pub mod desc;
pub mod generate;
mod shading;
pub mod shapes;
mod surroundings;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{DMat3, DVec2, DVec3};
use image::RgbaImage;
use rayon::prelude::*;
use serde::Serialize;

use crate::{Camera, Distortion, Intrinsics};
pub use desc::{Floor, Material, Part, Shape, Surroundings, SynthScene, Texture};
use shading::{albedo, lit};
use shapes::{Solid, parse_obj, rotation_xyz_deg};

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{path}: {problem}")]
    Desc { path: String, problem: String },
    #[error("part `{part}`: {problem}")]
    Part { part: String, problem: String },
    #[error("writing {path}: {problem}")]
    Write { path: String, problem: String },
}

#[derive(Debug, Clone)]
pub struct SynthOptions {
    pub views: usize,
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    /// Vertical field of view, degrees.
    pub fov_deg: f64,
    /// Surface points with property values written to ground_truth.json.
    pub surface_points: usize,
    /// Write the object's silhouette as the images' alpha; without it the images are plain RGB
    /// (no mask), as a camera gives them.
    pub alpha: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self { views: 30, width: 256, height: 256, seed: 0, fov_deg: 40.0, surface_points: 2000, alpha: true }
    }
}

/// A part ready to render.
struct Placed {
    name: String,
    solid: Solid,
    rotation: DMat3,
    position: DVec3,
    material: String,
    texture: Tex,
    volume: f64,
    wall: Option<f64>,
}

pub(crate) enum Tex {
    Default,
    Solid(DVec3),
    Wood { light: DVec3, dark: DVec3, ring: f64 },
    Metal(DVec3),
    Fabric { warp: DVec3, weft: DVec3, period: f64 },
    Plastic(DVec3),
    Image { img: RgbaImage, scale: f64 },
}

/// An object assembled from a description.
pub struct Object {
    pub desc: SynthScene,
    parts: Vec<Placed>,
    surroundings: Option<surroundings::World>,
}

fn tex_of(t: &Texture, base: &Path) -> Result<Tex, String> {
    Ok(match t {
        Texture::Default => Tex::Default,
        Texture::Solid { color } => Tex::Solid(v3(*color)),
        Texture::Wood { light, dark, ring } => Tex::Wood { light: v3(*light), dark: v3(*dark), ring: *ring },
        Texture::BrushedMetal { color } => Tex::Metal(v3(*color)),
        Texture::Fabric { warp, weft, period } => Tex::Fabric { warp: v3(*warp), weft: v3(*weft), period: *period },
        Texture::Plastic { color } => Tex::Plastic(v3(*color)),
        Texture::Image { path, scale } => {
            let full: PathBuf = base.join(path);
            let img =
                crate::decode::DecodeBudget::global().image_file(&full).map_err(|e| format!("texture {}: {e}", full.display()))?.to_rgba8();
            Tex::Image { img, scale: *scale }
        }
    })
}

fn v3(t: (f64, f64, f64)) -> DVec3 {
    DVec3::new(t.0, t.1, t.2)
}

impl Object {
    /// Reads a RON description; files it names are relative to it.
    pub fn load(path: &Path) -> Result<Self, SynthError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| SynthError::Desc { path: path.display().to_string(), problem: e.to_string() })?;
        let desc: SynthScene =
            ron::from_str(&text).map_err(|e| SynthError::Desc { path: path.display().to_string(), problem: e.to_string() })?;
        Self::build(desc, path.parent().unwrap_or(Path::new(".")))
    }

    pub fn build(desc: SynthScene, base: &Path) -> Result<Self, SynthError> {
        let mut parts = Vec::new();
        if desc.parts.is_empty() {
            return Err(SynthError::Desc { path: desc.name.clone(), problem: "a scene needs at least one part".into() });
        }
        for p in &desc.parts {
            let perr = |problem: String| SynthError::Part { part: p.name.clone(), problem };
            if !desc.materials.contains_key(&p.material) {
                let names: Vec<&str> = desc.materials.keys().map(String::as_str).collect();
                return Err(perr(format!("material `{}` is not defined (materials: {})", p.material, names.join(", "))));
            }
            let load_obj = |rel: &str| -> Result<Vec<[DVec3; 3]>, String> {
                let path = base.join(rel);
                let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                parse_obj(&text).map_err(|e| format!("{}: {e}", path.display()))
            };
            let solid = Solid::from_shape(&p.shape, &load_obj).map_err(perr)?;
            let volume = solid.volume(p.wall).map_err(perr)?;
            let texture = tex_of(&p.texture, base).map_err(perr)?;
            parts.push(Placed {
                name: p.name.clone(),
                solid,
                rotation: rotation_xyz_deg(p.rotation_deg),
                position: v3(p.position),
                material: p.material.clone(),
                texture,
                volume,
                wall: p.wall,
            });
        }
        let mut obj = Self { desc, parts, surroundings: None };
        if let Some(sur) = &obj.desc.surroundings {
            let floor = match &sur.floor {
                Some(f) => {
                    let tex = tex_of(&f.texture, base).map_err(|problem| SynthError::Part { part: "floor".into(), problem })?;
                    let (lo, hi) = obj.bounds();
                    Some(surroundings::Floor { texture: tex, z: lo.z, centre: ((lo + hi) * 0.5).truncate(), half: f.size * 0.5 })
                }
                None => None,
            };
            obj.surroundings = Some(surroundings::World { floor, backdrop: v3(sur.backdrop) });
        }
        Ok(obj)
    }

    /// World-space bounds of every part.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for p in &self.parts {
            let (a, b) = p.solid.bounds();
            for i in 0..8 {
                let c =
                    DVec3::new(if i & 1 == 0 { a.x } else { b.x }, if i & 2 == 0 { a.y } else { b.y }, if i & 4 == 0 { a.z } else { b.z });
                let w = p.rotation * c + p.position;
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
        (lo, hi)
    }

    pub fn volume(&self) -> f64 {
        self.parts.iter().map(|p| p.volume).sum()
    }

    pub fn mass(&self) -> f64 {
        self.parts.iter().map(|p| p.volume * self.desc.materials[&p.material].density).sum()
    }

    /// The enclosed volume and surface area of the whole object (docs/scenes.md, "Enclosed
    /// volume and surface area"): the union of the parts' enclosed solids, so a face where two
    /// parts touch is no one's surface and a part inside another's cavity adds no volume. Exact
    /// where parts neither touch nor overlap; elsewhere measured over 40 000 low-discrepancy
    /// samples per part (about 0.5% of the touching share).
    pub fn geometry(&self) -> ObjectGeometry {
        const SAMPLES: usize = 40_000;
        let inside_other = |i: usize, world: DVec3, eps: f64, only_before: bool| {
            self.parts
                .iter()
                .enumerate()
                .any(|(j, q)| j != i && (!only_before || j < i) && q.solid.contains(q.rotation.transpose() * (world - q.position), eps))
        };
        let mut parts = Vec::with_capacity(self.parts.len());
        for (i, p) in self.parts.iter().enumerate() {
            // Area: samples on the part's boundary that no other part covers (touching counts).
            let samples = p.solid.surface_samples(SAMPLES);
            let exposed: f64 =
                samples.iter().filter(|(q, _)| !inside_other(i, p.rotation * *q + p.position, 1e-7, false)).map(|(_, w)| w).sum();
            // Volume: the share of the part's enclosed solid not inside an earlier part (strictly).
            let own = p.solid.enclosed_volume();
            let (lo, hi) = p.solid.bounds();
            let (mut kept, mut total) = (0usize, 0usize);
            let (g1, g2, g3) = (0.819_172_513_396_164_4, 0.671_043_606_703_789_2, 0.549_700_477_901_970_4);
            for k in 0..SAMPLES {
                let u = DVec3::new((0.5 + g1 * k as f64).fract(), (0.5 + g2 * k as f64).fract(), (0.5 + g3 * k as f64).fract());
                let q = lo + (hi - lo) * u;
                if !p.solid.contains(q, 0.0) {
                    continue;
                }
                total += 1;
                kept += usize::from(!inside_other(i, p.rotation * q + p.position, -1e-9, true));
            }
            let enclosed = if total == 0 || kept == total { own } else { own * kept as f64 / total as f64 };
            parts.push(PartGeometry {
                enclosed_volume_m3: own,
                surface_area_m2: p.solid.surface_area(),
                exposed_area_m2: exposed,
                counted_volume_m3: enclosed,
                shell: p.solid.is_shell(p.wall),
            });
        }
        ObjectGeometry {
            enclosed_volume_m3: parts.iter().map(|p| p.counted_volume_m3).sum(),
            surface_area_m2: parts.iter().map(|p| p.exposed_area_m2).sum(),
            parts,
        }
    }

    /// The nearest hit of a world ray: distance, world normal, part index.
    pub fn intersect(&self, o: DVec3, d: DVec3) -> Option<(f64, DVec3, usize)> {
        let mut best: Option<(f64, DVec3, usize)> = None;
        for (i, p) in self.parts.iter().enumerate() {
            let rt = p.rotation.transpose();
            let lo = rt * (o - p.position);
            let ld = rt * d;
            if let Some((t, n)) = p.solid.intersect(lo, ld, 1e-9)
                && best.is_none_or(|b| t < b.0)
            {
                best = Some((t, p.rotation * n, i));
            }
        }
        best
    }

    /// The hemisphere rig: `n` cameras looking at the object's centre, elevations 5° to 65°.
    pub fn rig(&self, opts: &SynthOptions) -> Vec<Camera> {
        let (lo, hi) = self.bounds();
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo) * 0.5).length();
        let half_fov = (opts.fov_deg * 0.5).to_radians();
        let distance = radius / half_fov.sin() * 1.1;
        let f = opts.height as f64 * 0.5 / half_fov.tan();
        let k = Intrinsics {
            fx: f,
            fy: f,
            cx: opts.width as f64 * 0.5,
            cy: opts.height as f64 * 0.5,
            width: opts.width,
            height: opts.height,
            distortion: Distortion::default(),
        };
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let (s0, s1) = (5f64.to_radians().sin(), 65f64.to_radians().sin());
        (0..opts.views)
            .map(|i| {
                let frac = if opts.views > 1 { i as f64 / (opts.views - 1) as f64 } else { 0.5 };
                let elevation = (s0 + (s1 - s0) * frac).asin();
                let azimuth = i as f64 * golden + (opts.seed % 360) as f64 * 0.01745;
                let dir = DVec3::new(elevation.cos() * azimuth.cos(), elevation.cos() * azimuth.sin(), elevation.sin());
                Camera::look_at(k, centre + dir * distance, centre)
            })
            .collect()
    }

    fn shade(&self, part: usize, p_world: DVec3, n: DVec3, view: DVec3, seed: u64) -> DVec3 {
        let pt = &self.parts[part];
        let local = pt.rotation.transpose() * (p_world - pt.position);
        let (albedo, spec) = albedo(&pt.texture, local, pt.rotation.transpose() * n, seed);
        lit(albedo, spec, n, view)
    }
}

/// One image row: pixels, z-depths, hits.
type RenderedRow = (Vec<[u8; 4]>, Vec<f32>, Vec<(u32, DVec3, usize)>);

/// One rendered view.
pub struct RenderedView {
    pub camera: Camera,
    pub rgba: RgbaImage,
    /// Depth along the optical axis, metres; 0 where the ray misses.
    pub depth_z: Vec<f32>,
    /// (pixel index, world point, part) of every hit.
    hits: Vec<(u32, DVec3, usize)>,
}

pub fn render_view(obj: &Object, camera: Camera, seed: u64) -> RenderedView {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let rows: Vec<RenderedRow> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut px = Vec::with_capacity(w as usize);
            let mut depth = Vec::with_capacity(w as usize);
            let mut hits = Vec::new();
            for x in 0..w {
                let (o, d) = camera.ray(DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                let hit = obj.intersect(o, d);
                if let Some(world) = &obj.surroundings
                    && let Some((colour, t)) = world.seen(o, d, hit.map(|h| h.0), seed)
                {
                    px.push([(colour.x * 255.0).round() as u8, (colour.y * 255.0).round() as u8, (colour.z * 255.0).round() as u8, 0]);
                    depth.push(if t.is_finite() { camera.world_to_cv(o + d * t).z as f32 } else { 0.0 });
                    continue;
                }
                match hit {
                    Some((t, n, part)) => {
                        let p = o + d * t;
                        let n = if n.dot(d) > 0.0 { -n } else { n };
                        let c = obj.shade(part, p, n, -d, seed);
                        px.push([(c.x * 255.0).round() as u8, (c.y * 255.0).round() as u8, (c.z * 255.0).round() as u8, 255]);
                        depth.push(camera.world_to_cv(p).z as f32);
                        hits.push((y * w + x, p, part));
                    }
                    None => {
                        px.push([0, 0, 0, 0]);
                        depth.push(0.0);
                    }
                }
            }
            (px, depth, hits)
        })
        .collect();
    let mut rgba = RgbaImage::new(w, h);
    let mut depth_z = Vec::with_capacity((w * h) as usize);
    let mut hits = Vec::new();
    for (y, (row, drow, hrow)) in rows.into_iter().enumerate() {
        for (x, p) in row.into_iter().enumerate() {
            rgba.put_pixel(x as u32, y as u32, image::Rgba(p));
        }
        depth_z.extend(drow);
        hits.extend(hrow);
    }
    RenderedView { camera, rgba, depth_z, hits }
}

/// A part's share of [`Object::geometry`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartGeometry {
    /// The part's own enclosed volume and boundary area, as if it stood alone.
    pub enclosed_volume_m3: f64,
    pub surface_area_m2: f64,
    /// Its boundary that no other part covers, and its enclosed volume outside earlier parts.
    pub exposed_area_m2: f64,
    pub counted_volume_m3: f64,
    /// Its mass sits in a shell (a closed hollow shape or an open cup): it follows the area.
    pub shell: bool,
}

/// The whole object's enclosed volume and surface area, with each part's share.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectGeometry {
    pub enclosed_volume_m3: f64,
    pub surface_area_m2: f64,
    pub parts: Vec<PartGeometry>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartTruth {
    pub name: String,
    pub material: String,
    pub density: f64,
    /// Material volume.
    pub volume_m3: f64,
    pub mass_kg: f64,
    pub friction: Option<f64>,
    pub shore: Option<f64>,
    /// The part's own enclosed volume and surface area, and its surface no other part covers.
    pub enclosed_volume_m3: f64,
    pub surface_area_m2: f64,
    pub exposed_area_m2: f64,
    /// A shell (closed hollow shape or open cup): its mass follows its area, not its volume.
    pub shell: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointTruth {
    pub position: [f64; 3],
    pub part: String,
    pub material: String,
    pub density: f64,
    pub friction: Option<f64>,
    pub shore: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroundTruthFile {
    pub generator: String,
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub mass_kg: f64,
    /// Material volume (what the mass is made of).
    pub volume_m3: f64,
    /// The volume the object's outer surface encloses, and that surface's area
    /// (docs/scenes.md, "Enclosed volume and surface area").
    pub enclosed_volume_m3: f64,
    pub surface_area_m2: f64,
    pub parts: Vec<PartTruth>,
    pub points: Vec<PointTruth>,
}

/// Renders every view and writes the scene directory: `images/`, `depth/`, `transforms.json`,
/// `ground_truth.json`. Returns the ground truth.
pub fn write_scene(
    obj: &Object,
    out: &Path,
    opts: &SynthOptions,
    mut on_view: impl FnMut(usize, usize),
) -> Result<GroundTruthFile, SynthError> {
    let werr = |path: &Path, e: String| SynthError::Write { path: path.display().to_string(), problem: e };
    for sub in ["images", "depth"] {
        let p = out.join(sub);
        std::fs::create_dir_all(&p).map_err(|e| werr(&p, e.to_string()))?;
    }
    let cameras = obj.rig(opts);
    let (_, hi) = obj.bounds();
    let max_depth = cameras.iter().map(|c| (c.center() - hi).length() + (obj.bounds().1 - obj.bounds().0).length()).fold(0.0, f64::max);
    // 16-bit depth: 0.1 mm steps while they reach, else millimetres.
    let depth_scale = if max_depth < 6.0 { 1e-4 } else { 1e-3 };
    let mut frames = Vec::new();
    let mut all_hits: Vec<(DVec3, usize)> = Vec::new();
    for (i, cam) in cameras.iter().enumerate() {
        let v = render_view(obj, *cam, opts.seed);
        let img_rel = format!("images/frame_{i:05}.png");
        let depth_rel = format!("depth/frame_{i:05}.png");
        let saved = if opts.alpha {
            v.rgba.save(out.join(&img_rel))
        } else {
            image::DynamicImage::ImageRgba8(v.rgba).to_rgb8().save(out.join(&img_rel))
        };
        saved.map_err(|e| werr(&out.join(&img_rel), e.to_string()))?;
        let scaled: Vec<f32> = v.depth_z.iter().map(|d| (*d as f64 / depth_scale) as f32).collect();
        let png =
            crate::depth::encode_png16(&scaled, cam.intrinsics.width, cam.intrinsics.height).map_err(|e| werr(&out.join(&depth_rel), e))?;
        std::fs::write(out.join(&depth_rel), png).map_err(|e| werr(&out.join(&depth_rel), e.to_string()))?;
        let m = cam.camera_to_world;
        let rows: Vec<[f64; 4]> = (0..4).map(|r| [m.col(0)[r], m.col(1)[r], m.col(2)[r], m.col(3)[r]]).collect();
        frames.push(serde_json::json!({ "file_path": img_rel, "depth_file_path": depth_rel, "transform_matrix": rows }));
        all_hits.extend(v.hits.into_iter().map(|(_, p, part)| (p, part)));
        on_view(i + 1, cameras.len());
    }
    let k = cameras.first().map(|c| c.intrinsics).ok_or_else(|| werr(out, "no views requested".into()))?;
    let transforms = serde_json::json!({
        "camera_model": "PINHOLE",
        "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx, "cy": k.cy, "w": k.width, "h": k.height,
        "depth_unit_scale_factor": depth_scale,
        "frames": frames,
    });
    let tf = out.join("transforms.json");
    std::fs::write(&tf, serde_json::to_vec_pretty(&transforms).map_err(|e| werr(&tf, e.to_string()))?)
        .map_err(|e| werr(&tf, e.to_string()))?;

    let truth_of = |part: usize| {
        let p = &obj.parts[part];
        let m = &obj.desc.materials[&p.material];
        (p, m)
    };
    let stride = (all_hits.len() / opts.surface_points.max(1)).max(1);
    let points = all_hits
        .iter()
        .step_by(stride)
        .take(opts.surface_points)
        .map(|(pos, part)| {
            let (p, m) = truth_of(*part);
            PointTruth {
                position: [pos.x, pos.y, pos.z],
                part: p.name.clone(),
                material: p.material.clone(),
                density: m.density,
                friction: m.friction,
                shore: m.shore,
            }
        })
        .collect();
    let geometry = obj.geometry();
    let parts = (0..obj.parts.len())
        .map(|i| {
            let (p, m) = truth_of(i);
            let g = geometry.parts[i];
            PartTruth {
                name: p.name.clone(),
                material: p.material.clone(),
                density: m.density,
                volume_m3: p.volume,
                mass_kg: p.volume * m.density,
                friction: m.friction,
                shore: m.shore,
                enclosed_volume_m3: g.enclosed_volume_m3,
                surface_area_m2: g.surface_area_m2,
                exposed_area_m2: g.exposed_area_m2,
                shell: g.shell,
            }
        })
        .collect();
    let gt = GroundTruthFile {
        generator: format!("n2p scene synth {}", env!("CARGO_PKG_VERSION")),
        name: obj.desc.name.clone(),
        description: obj.desc.description.clone(),
        seed: opts.seed,
        mass_kg: obj.mass(),
        volume_m3: obj.volume(),
        enclosed_volume_m3: geometry.enclosed_volume_m3,
        surface_area_m2: geometry.surface_area_m2,
        parts,
        points,
    };
    let gp = out.join("ground_truth.json");
    std::fs::write(&gp, serde_json::to_vec_pretty(&gt).map_err(|e| werr(&gp, e.to_string()))?).map_err(|e| werr(&gp, e.to_string()))?;
    Ok(gt)
}

/// One scene of a synthetic dataset: its directory name under `scenes/` and its truth.
#[derive(Debug, Clone)]
pub struct DatasetScene {
    pub scene: String,
    pub truth: GroundTruthFile,
}

/// The ABO-500 scene name of a synthetic object: an upper-case "ASIN" without underscores (the
/// loader reads the ASIN up to the first `_`) and the marketplace `SYN`.
pub fn dataset_scene_name(object: &str) -> String {
    let asin: String = object.chars().filter(char::is_ascii_alphanumeric).map(|c| c.to_ascii_uppercase()).collect();
    format!("{asin}_SYN")
}

/// Writes an ABO-500-style dataset of synthetic objects: `scenes/<ASIN>_SYN/` (each a scene as
/// [`write_scene`] writes it, with the truth moved to `synth_truth.json` and the description to
/// `metadata.json`, so the ground truth comes from the weights table as for ABO),
/// `filtered_product_weights.json` and `splits.json` with every scene in `split`.
pub fn write_dataset(
    objects: &[Object],
    root: &Path,
    opts: &SynthOptions,
    split: &str,
    on_scene: impl FnMut(usize, &str),
) -> Result<Vec<DatasetScene>, SynthError> {
    let placed: Vec<(&Object, &str)> = objects.iter().map(|o| (o, split)).collect();
    write_abo_dataset(&placed, root, opts, on_scene)
}

/// The one ABO-500 writer, of [`write_dataset`] and [`generate::write_generated`]: each object
/// goes in the split named beside it.
pub(crate) fn write_abo_dataset(
    objects: &[(&Object, &str)],
    root: &Path,
    opts: &SynthOptions,
    mut on_scene: impl FnMut(usize, &str),
) -> Result<Vec<DatasetScene>, SynthError> {
    let werr = |path: &Path, e: String| SynthError::Write { path: path.display().to_string(), problem: e };
    let names: Vec<String> = objects.iter().map(|(o, _)| dataset_scene_name(&o.desc.name)).collect();
    // Checked before rendering anything, so a clash costs nothing.
    for (i, n) in names.iter().enumerate() {
        if n == "_SYN" {
            return Err(werr(root, format!("object `{}` needs a name with ASCII letters or digits for its ASIN", objects[i].0.desc.name)));
        }
        if names[..i].contains(n) {
            return Err(werr(root, format!("two objects map to the scene name {n}: give them distinct names")));
        }
    }
    let mut written = Vec::new();
    let mut weights = BTreeMap::new();
    let mut splits: BTreeMap<&str, Vec<String>> = ["train", "val", "test"].into_iter().map(|s| (s, Vec::new())).collect();
    for (i, (&(obj, split), scene)) in objects.iter().zip(names).enumerate() {
        on_scene(i, &scene);
        let dir = root.join("scenes").join(&scene);
        let truth = write_scene(obj, &dir, opts, |_, _| {})?;
        let (from, to) = (dir.join("ground_truth.json"), dir.join("synth_truth.json"));
        std::fs::rename(&from, &to).map_err(|e| werr(&to, e.to_string()))?;
        let meta = dir.join("metadata.json");
        let text = serde_json::to_vec_pretty(&serde_json::json!({ "name": truth.description })).map_err(|e| werr(&meta, e.to_string()))?;
        std::fs::write(&meta, text).map_err(|e| werr(&meta, e.to_string()))?;
        weights.insert(crate::dataset::asin(&scene).to_string(), truth.mass_kg);
        splits.entry(split).or_default().push(scene.clone());
        written.push(DatasetScene { scene, truth });
    }
    for (name, value) in [("filtered_product_weights.json", serde_json::json!(weights)), ("splits.json", serde_json::json!(splits))] {
        let p = root.join(name);
        let text = serde_json::to_vec_pretty(&value).map_err(|e| werr(&p, e.to_string()))?;
        std::fs::write(&p, text).map_err(|e| werr(&p, e.to_string()))?;
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dataset_loads_with_truth_from_its_weights_table() {
        let d = tempfile::tempdir().expect("tmp");
        let obj = mesh_scene(d.path());
        let mug = Object::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/mug.ron")).expect("mug");
        let opts = SynthOptions { views: 3, width: 24, height: 24, ..Default::default() };
        let root = d.path().join("ds");
        let written = write_dataset(&[mug, obj], &root, &opts, "test", |_, _| {}).expect("writes");
        assert_eq!(written[1].scene, "MESHY_SYN");
        let ds = crate::dataset::Dataset::open(&root).expect("opens");
        assert_eq!(ds.split("test"), Some(&["MUG_SYN".to_string(), "MESHY_SYN".to_string()][..]));
        assert_eq!(ds.split("train"), Some(&[][..]));
        assert_eq!(ds.mass("MUG_SYN"), Some(written[0].truth.mass_kg));
        let obj = Object::load(&d.path().join("meshy.ron")).expect("loads");
        let scene = crate::nerfstudio::load(&ds.scene_dir("MESHY_SYN"), &Default::default()).expect("loads");
        let gt = scene.header.ground_truth.expect("ground truth");
        assert_eq!(gt.source, "filtered_product_weights.json");
        assert!((gt.mass_kg.expect("mass") - obj.mass()).abs() < 1e-12);
        assert_eq!(scene.header.description.as_deref(), Some("a textured cube mesh beside a sphere"));
        assert_eq!(dataset_scene_name("plastic_box"), "PLASTICBOX_SYN");
        // Two objects with one name are refused before anything is rendered.
        let again = Object::load(&d.path().join("meshy.ron")).expect("loads");
        let twice = write_dataset(&[again, obj], &d.path().join("twice"), &opts, "test", |_, _| {});
        assert!(twice.is_err_and(|e| e.to_string().contains("MESHY_SYN")));
        assert!(!d.path().join("twice").exists());
    }

    const CUBE_OBJ: &str = "v -0.05 -0.05 0\nv 0.05 -0.05 0\nv 0.05 0.05 0\nv -0.05 0.05 0\nv -0.05 -0.05 0.1\nv 0.05 -0.05 0.1\nv 0.05 0.05 0.1\nv -0.05 0.05 0.1\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

    fn mesh_scene(dir: &Path) -> Object {
        std::fs::write(dir.join("cube.obj"), CUBE_OBJ).expect("obj");
        let tex = RgbaImage::from_fn(8, 8, |x, y| image::Rgba([(x * 30) as u8, (y * 30) as u8, 100, 255]));
        tex.save(dir.join("tex.png")).expect("tex");
        let desc = r#"SynthScene(
            name: "meshy", description: "a textured cube mesh beside a sphere",
            materials: { "clay": Material(density: 1800.0), "glass": Material(density: 2500.0, shore: Some(195.0)) },
            parts: [
                Part(name: "cube", shape: Mesh(obj: "cube.obj", scale: 2.0), material: "clay", texture: Image(path: "tex.png", scale: 0.05)),
                Part(name: "ball", shape: Sphere(radius: 0.05), position: (0.2, 0.0, 0.05), material: "glass", texture: Solid(color: (0.2, 0.6, 0.9))),
            ],
        )"#;
        std::fs::write(dir.join("meshy.ron"), desc).expect("desc");
        Object::load(&dir.join("meshy.ron")).expect("loads")
    }

    #[test]
    fn meshes_and_image_textures_render_with_exact_truth() {
        let d = tempfile::tempdir().expect("tmp");
        let obj = mesh_scene(d.path());
        let cube = 0.2f64.powi(3);
        let ball = 4.0 / 3.0 * std::f64::consts::PI * 0.05f64.powi(3);
        assert!((obj.volume() - (cube + ball)).abs() < 1e-12);
        assert!((obj.mass() - (cube * 1800.0 + ball * 2500.0)).abs() < 1e-9);
        let opts = SynthOptions { views: 4, width: 64, height: 64, surface_points: 100, ..Default::default() };
        let gt = write_scene(&obj, &d.path().join("out"), &opts, |_, _| {}).expect("writes");
        assert!(gt.points.iter().any(|p| p.part == "cube") && gt.points.iter().any(|p| p.part == "ball"));
        assert!(gt.points.iter().filter(|p| p.part == "ball").all(|p| p.shore == Some(195.0)));
    }

    #[test]
    fn touching_parts_hide_each_others_faces_and_cavities_add_no_volume() {
        let part = |name: &str, shape: Shape, z: f64, wall: Option<f64>| Part {
            name: name.into(),
            shape,
            position: (0.0, 0.0, z),
            rotation_deg: (0.0, 0.0, 0.0),
            material: "oak".into(),
            texture: Texture::Default,
            wall,
        };
        let desc = |parts| SynthScene {
            name: "t".into(),
            description: String::new(),
            materials: [("oak".to_string(), Material { density: 700.0, friction: None, shore: None })].into(),
            parts,
            surroundings: None,
        };
        // A 0.1 m cube on a 0.3 x 0.3 x 0.02 m board: the cube's bottom and the board's top
        // under it are hidden.
        let obj = Object::build(
            desc(vec![
                part("board", Shape::Box { size: (0.3, 0.3, 0.02) }, 0.01, None),
                part("cube", Shape::Box { size: (0.1, 0.1, 0.1) }, 0.07, None),
            ]),
            Path::new("."),
        )
        .expect("builds");
        let g = obj.geometry();
        let board = 2.0 * (0.09 + 0.3 * 0.02 * 2.0);
        let want = board + 6.0 * 0.01 - 2.0 * 0.01;
        assert!((g.surface_area_m2 - want).abs() < 0.002 * want, "{} vs {want}", g.surface_area_m2);
        assert!((g.enclosed_volume_m3 - (0.3 * 0.3 * 0.02 + 0.001)).abs() < 1e-12, "exact without overlap");
        // A ball inside a closed box shell adds neither volume nor area.
        let obj = Object::build(
            desc(vec![
                part("case", Shape::Box { size: (0.2, 0.2, 0.2) }, 0.1, Some(0.002)),
                part("ball", Shape::Sphere { radius: 0.05 }, 0.1, None),
            ]),
            Path::new("."),
        )
        .expect("builds");
        let g = obj.geometry();
        assert!((g.enclosed_volume_m3 - 0.008).abs() < 1e-12, "{}", g.enclosed_volume_m3);
        assert!((g.surface_area_m2 - 0.24).abs() < 1e-12, "{}", g.surface_area_m2);
        assert!(g.parts[0].shell && !g.parts[1].shell);
    }

    #[test]
    fn rendering_is_deterministic_for_a_seed() {
        let d = tempfile::tempdir().expect("tmp");
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes/table.ron");
        let obj = Object::load(&root).expect("table");
        let cam = obj.rig(&SynthOptions { views: 3, width: 48, height: 48, ..Default::default() })[1];
        let a = render_view(&obj, cam, 7);
        let b = render_view(&obj, cam, 7);
        assert_eq!(a.rgba, b.rgba);
        assert_eq!(a.depth_z, b.depth_z);
        let _ = d;
    }

    #[test]
    fn bad_descriptions_name_the_part_and_problem() {
        let d = tempfile::tempdir().expect("tmp");
        std::fs::write(d.path().join("bad.ron"), r#"SynthScene(name: "b", description: "", materials: {}, parts: [Part(name: "p", shape: Sphere(radius: 1.0), material: "unobtainium")])"#).expect("w");
        let e = Object::load(&d.path().join("bad.ron")).err().expect("fails").to_string();
        assert!(e.contains("part `p`") && e.contains("`unobtainium` is not defined"), "{e}");
        std::fs::write(d.path().join("syntax.ron"), "SynthScene(name: ").expect("w");
        assert!(Object::load(&d.path().join("syntax.ron")).err().expect("fails").to_string().contains("syntax.ron"));
    }
}
