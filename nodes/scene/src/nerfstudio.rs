//! Loading a nerfstudio-format scene directory (`transforms.json` + images), validating it,
//! decoding images in parallel to check them, and keeping their original bytes.

use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DVec4};
use rayon::prelude::*;
use serde_json::{Map, Value as Json};

use super::{
    Camera, Distortion, FieldTransform, GroundTruth, Intrinsics, MaskSource, Scene, SceneError, SceneHeader, ViewMeta, depth,
    file_error as file_err,
};

/// Options for loading.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Ground-truth masses by ASIN (ABO's `filtered_product_weights.json`), looked up by the
    /// scene folder's name up to the first `_`. Without it, a scene at `<dataset>/scenes/<name>`
    /// uses its dataset's table when there is one.
    pub weights: Option<std::collections::BTreeMap<String, f64>>,
    /// Metres per unit of the poses (and of the stored depth after its unit factor), for captures
    /// whose poses are not metric (COLMAP's are up to scale); `None` is 1: already metres.
    pub scale: Option<f64>,
}

/// Camera parameters that may be given at the top level or per frame.
fn number(frame: &Map<String, Json>, top: &Map<String, Json>, key: &str) -> Option<f64> {
    frame.get(key).or_else(|| top.get(key)).and_then(Json::as_f64)
}

fn text<'a>(frame: &'a Map<String, Json>, top: &'a Map<String, Json>, key: &str) -> Option<&'a str> {
    frame.get(key).or_else(|| top.get(key)).and_then(Json::as_str)
}

/// Resolves a path from transforms.json inside the scene directory, refusing escapes.
fn inside(root_canonical: &Path, root: &Path, rel: &str) -> Result<PathBuf, String> {
    let joined = root.join(rel);
    let canonical = joined.canonicalize().map_err(|e| format!("`{rel}` cannot be opened: {e}"))?;
    if !canonical.starts_with(root_canonical) {
        return Err(format!("`{rel}` escapes the scene directory {}", root.display()));
    }
    Ok(canonical)
}

fn pose(frame: &Map<String, Json>) -> Result<DMat4, String> {
    let rows = frame.get("transform_matrix").and_then(Json::as_array).ok_or("no `transform_matrix`")?;
    let mut m = [[0.0f64; 4]; 4];
    if rows.len() != 4 && rows.len() != 3 {
        return Err(format!("`transform_matrix` has {} rows, expected 4", rows.len()));
    }
    for (r, row) in rows.iter().enumerate() {
        let row = row.as_array().ok_or("`transform_matrix` rows must be arrays")?;
        if row.len() != 4 {
            return Err(format!("`transform_matrix` row {r} has {} entries, expected 4", row.len()));
        }
        for (c, v) in row.iter().enumerate() {
            m[r][c] = v.as_f64().ok_or_else(|| format!("`transform_matrix`[{r}][{c}] is not a number"))?;
        }
    }
    if rows.len() == 3 {
        m[3] = [0.0, 0.0, 0.0, 1.0];
    }
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err("`transform_matrix` has a non-finite entry".into());
    }
    let c2w = DMat4::from_cols(
        DVec4::new(m[0][0], m[1][0], m[2][0], m[3][0]),
        DVec4::new(m[0][1], m[1][1], m[2][1], m[3][1]),
        DVec4::new(m[0][2], m[1][2], m[2][2], m[3][2]),
        DVec4::new(m[0][3], m[1][3], m[2][3], m[3][3]),
    );
    let r = DMat3::from_mat4(c2w);
    let orth = (r.transpose() * r - DMat3::IDENTITY).to_cols_array().iter().map(|v| v.abs()).fold(0.0, f64::max);
    if orth > 1e-3 || (r.determinant() - 1.0).abs() > 1e-3 {
        return Err(format!(
            "`transform_matrix` is not a rigid camera-to-world pose (rotation part off orthonormal by {orth:.2e}, determinant {:.4})",
            r.determinant()
        ));
    }
    if (c2w.row(3) - DVec4::new(0.0, 0.0, 0.0, 1.0)).abs().max_element() > 1e-9 {
        return Err("`transform_matrix` must end with the row [0, 0, 0, 1]".into());
    }
    Ok(c2w)
}

fn intrinsics(frame: &Map<String, Json>, top: &Map<String, Json>, image_size: Option<(u32, u32)>) -> Result<Intrinsics, String> {
    let model = text(frame, top, "camera_model").unwrap_or("OPENCV");
    let fx = number(frame, top, "fl_x").ok_or("no focal length `fl_x`")?;
    let fy = match model {
        "SIMPLE_PINHOLE" => fx,
        _ => number(frame, top, "fl_y").unwrap_or(fx),
    };
    let w = number(frame, top, "w").map(|v| v as u32).or(image_size.map(|s| s.0)).ok_or("no image width `w`")?;
    let h = number(frame, top, "h").map(|v| v as u32).or(image_size.map(|s| s.1)).ok_or("no image height `h`")?;
    let cx = number(frame, top, "cx").unwrap_or(w as f64 / 2.0);
    let cy = number(frame, top, "cy").unwrap_or(h as f64 / 2.0);
    let distortion = match model {
        "PINHOLE" | "SIMPLE_PINHOLE" => Distortion::default(),
        "OPENCV" => Distortion {
            k1: number(frame, top, "k1").unwrap_or(0.0),
            k2: number(frame, top, "k2").unwrap_or(0.0),
            k3: number(frame, top, "k3").unwrap_or(0.0),
            k4: number(frame, top, "k4").unwrap_or(0.0),
            p1: number(frame, top, "p1").unwrap_or(0.0),
            p2: number(frame, top, "p2").unwrap_or(0.0),
        },
        other => {
            return Err(format!("camera model `{other}` is not supported: use PINHOLE, SIMPLE_PINHOLE or OPENCV"));
        }
    };
    for (name, v) in [("fl_x", fx), ("fl_y", fy), ("cx", cx), ("cy", cy)] {
        if !v.is_finite() || (name.starts_with("fl") && v <= 0.0) {
            return Err(format!("`{name}` = {v} is not a valid intrinsic"));
        }
    }
    Ok(Intrinsics { fx, fy, cx, cy, width: w, height: h, distortion })
}

/// Decodes an image whose pixels are stored the way up they are meant to be seen. An EXIF
/// orientation other than 1 (a phone's portrait shot) is refused: n2p reads pixels as stored,
/// and the capture's intrinsics and poses may describe the rotated picture instead.
fn decode_upright(bytes: &[u8], rel: &str) -> Result<image::DynamicImage, String> {
    let upright = |decoder: &mut dyn image::ImageDecoder| {
        let orientation = decoder.orientation().map_err(|e| format!("`{rel}` is not a readable image: {e}"))?;
        if orientation == image::metadata::Orientation::NoTransforms {
            return Ok(());
        }
        Err(format!(
            "`{rel}` has an EXIF orientation ({orientation:?}) that rotates or flips it: n2p reads pixels as stored, and the \
             intrinsics and poses may describe the turned picture; write the pixels upright and drop the tag (for example \
             `mogrify -auto-orient`), then check that the intrinsics match"
        ))
    };
    crate::decode::DecodeBudget::global().image_with(bytes, upright).map_err(|e| match e {
        crate::decode::DecodeError::Refused(why) => why,
        e => format!("`{rel}` is not a readable image: {e}"),
    })
}

struct LoadedView {
    meta: ViewMeta,
    image: Vec<u8>,
    mask: Option<Vec<u8>>,
    depth: Option<Vec<u8>>,
}

fn load_view(root: &Path, root_canonical: &Path, top: &Map<String, Json>, frame: &Map<String, Json>) -> Result<LoadedView, String> {
    let rel = frame.get("file_path").and_then(Json::as_str).ok_or("no `file_path`")?;
    let c2w = pose(frame)?;
    let image_path = inside(root_canonical, root, rel)?;
    let image = std::fs::read(&image_path).map_err(|e| format!("cannot read `{rel}`: {e}"))?;
    let decoded = decode_upright(&image, rel)?;
    let size = (decoded.width(), decoded.height());
    let k = intrinsics(frame, top, Some(size))?;
    if size != (k.width, k.height) {
        return Err(format!("`{rel}` is {}x{} but the intrinsics say {}x{}", size.0, size.1, k.width, k.height));
    }
    let (mask_source, mask_bytes, mask_area) = match frame.get("mask_path").and_then(Json::as_str) {
        Some(mrel) => {
            let mpath = inside(root_canonical, root, mrel)?;
            let bytes = std::fs::read(&mpath).map_err(|e| format!("cannot read mask `{mrel}`: {e}"))?;
            let m = crate::decode::image(&bytes).map_err(|e| format!("mask `{mrel}` is not a readable image: {e}"))?.to_luma8();
            if m.dimensions() != size {
                return Err(format!("mask `{mrel}` is {}x{} but its image is {}x{}", m.width(), m.height(), size.0, size.1));
            }
            let area = m.pixels().filter(|p| p.0[0] > 0).count() as u64;
            (MaskSource::File, Some(bytes), area)
        }
        None if decoded.color().has_alpha() => {
            let area = decoded.to_rgba8().pixels().filter(|p| p.0[3] > 0).count() as u64;
            (MaskSource::Alpha, None, area)
        }
        None => (MaskSource::None, None, size.0 as u64 * size.1 as u64),
    };
    drop(decoded);
    if mask_area == 0 {
        return Err(format!("the mask of `{rel}` is empty: no pixel belongs to the object"));
    }
    let (depth_enc, depth_bytes) = match frame.get("depth_file_path").and_then(Json::as_str) {
        Some(drel) => {
            let dpath = inside(root_canonical, root, drel)?;
            let enc = depth::encoding_for(&dpath)?;
            let bytes = std::fs::read(&dpath).map_err(|e| format!("cannot read depth `{drel}`: {e}"))?;
            depth::decode(enc, &bytes, size.0, size.1).map_err(|e| format!("depth `{drel}`: {e}"))?;
            (Some(enc), Some(bytes))
        }
        None => (None, None),
    };
    Ok(LoadedView {
        meta: ViewMeta {
            name: rel.to_string(),
            camera: Camera { intrinsics: k, camera_to_world: c2w },
            mask: mask_source,
            mask_area,
            depth: depth_enc,
        },
        image,
        mask: mask_bytes,
        depth: depth_bytes,
    })
}

/// Loads and validates a scene directory holding `transforms.json`.
pub fn load(dir: &Path, opts: &LoadOptions) -> Result<Scene, SceneError> {
    let tf_path = dir.join("transforms.json");
    let text = std::fs::read_to_string(&tf_path).map_err(|e| file_err(&tf_path, format!("cannot read: {e}")))?;
    let json: Json = serde_json::from_str(&text).map_err(|e| file_err(&tf_path, format!("not valid JSON: {e}")))?;
    let top = json.as_object().ok_or_else(|| file_err(&tf_path, "the top level must be an object"))?;
    let frames = top.get("frames").and_then(Json::as_array).ok_or_else(|| file_err(&tf_path, "no `frames` list"))?;
    if frames.is_empty() {
        return Err(file_err(&tf_path, "`frames` is empty"));
    }
    let root_canonical = dir.canonicalize().map_err(|e| file_err(dir, format!("cannot open the scene directory: {e}")))?;
    let loaded: Vec<Result<LoadedView, SceneError>> = frames
        .par_iter()
        .enumerate()
        .map(|(i, f)| {
            let name = f.get("file_path").and_then(Json::as_str).unwrap_or("?").to_string();
            let frame_err =
                |problem: String| SceneError::Frame { path: tf_path.display().to_string(), frame: i, name: name.clone(), problem };
            let frame = f.as_object().ok_or_else(|| frame_err("a frame must be an object".into()))?;
            load_view(dir, &root_canonical, top, frame).map_err(frame_err)
        })
        .collect();
    let mut views = Vec::with_capacity(loaded.len());
    for l in loaded {
        views.push(l?);
    }
    let scale = opts.scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(file_err(dir, format!("the scale {scale} must be a positive number of metres per pose unit")));
    }
    if scale != 1.0 {
        // Metric poses: only the camera centres move; rotations are unit-free.
        for v in &mut views {
            let c2w = &mut v.meta.camera.camera_to_world;
            c2w.w_axis = (c2w.w_axis.truncate() * scale).extend(c2w.w_axis.w);
        }
    }
    let poses: Vec<DMat4> = views.iter().map(|v| v.meta.camera.camera_to_world).collect();
    let depth_scale = top.get("depth_unit_scale_factor").and_then(Json::as_f64).unwrap_or(1e-3) * scale;
    let name = root_canonical.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (ground_truth, description) = ground_truth(dir, &name, opts)?;
    let header = SceneHeader {
        format: SceneHeader::FORMAT,
        name,
        transform: FieldTransform::from_poses(&poses),
        depth_scale,
        views: views.iter().map(|v| v.meta.clone()).collect(),
        ground_truth,
        description,
        crop_box: None,
    };
    let mut scene = Scene { header, images: Vec::new(), masks: Vec::new(), depths: Vec::new() };
    for v in views {
        scene.images.push(v.image);
        scene.masks.push(v.mask);
        scene.depths.push(v.depth);
    }
    Ok(scene)
}

/// The scene's own `crop_box` (transforms.json, top level: [xmin, ymin, zmin, xmax, ymax, zmax]
/// in pose units), scaled to metres like the poses; `None` when it has none.
pub fn crop_box(dir: &Path, opts: &LoadOptions) -> Result<Option<[f64; 6]>, SceneError> {
    let tf_path = dir.join("transforms.json");
    let text = std::fs::read_to_string(&tf_path).map_err(|e| file_err(&tf_path, format!("cannot read: {e}")))?;
    let json: Json = serde_json::from_str(&text).map_err(|e| file_err(&tf_path, format!("not valid JSON: {e}")))?;
    let Some(v) = json.get("crop_box") else { return Ok(None) };
    let s = opts.scale.unwrap_or(1.0);
    let n: Vec<f64> = v.as_array().map(|a| a.iter().filter_map(Json::as_f64).collect()).unwrap_or_default();
    match n.as_slice() {
        &[x0, y0, z0, x1, y1, z1] if x0 < x1 && y0 < y1 && z0 < z1 => Ok(Some([x0 * s, y0 * s, z0 * s, x1 * s, y1 * s, z1 * s])),
        _ => Err(file_err(&tf_path, "`crop_box` must be [xmin, ymin, zmin, xmax, ymax, zmax] with each min below its max")),
    }
}

/// The per-point truth of a synthetic scene's `ground_truth.json` (`points`: position, density,
/// friction, shore), positions scaled to metres like the poses; Shore values are `hardness`.
fn truth_points(v: &Json, scale: f64) -> Vec<crate::TruthPoint> {
    let Some(points) = v.get("points").and_then(Json::as_array) else {
        return Vec::new();
    };
    points
        .iter()
        .filter_map(|p| {
            let pos = p.get("position")?.as_array()?;
            let c = |i: usize| pos.get(i).and_then(Json::as_f64);
            let position = [c(0)? * scale, c(1)? * scale, c(2)? * scale];
            let values = [("density", "density"), ("friction", "friction"), ("shore", "hardness")]
                .into_iter()
                .filter_map(|(key, name)| p.get(key).and_then(Json::as_f64).map(|x| (name.to_string(), x)))
                .collect();
            Some(crate::TruthPoint { position, values })
        })
        .collect()
}

/// The geometry of a synthetic object's truth file (`enclosed_volume_m3`, `surface_area_m2`,
/// `volume_m3`, and each part's `mass_kg` and `shell`), scaled like the poses (`scale` metres
/// per unit); `None` for files written before these fields existed.
fn truth_geometry(v: &Json, scale: f64) -> Option<crate::TruthGeometry> {
    let f = |k: &str| v.get(k).and_then(Json::as_f64);
    let (enclosed, area, material) = (f("enclosed_volume_m3")?, f("surface_area_m2")?, f("volume_m3")?);
    let (mut shell, mut solid) = (0.0, 0.0);
    for p in v.get("parts").and_then(Json::as_array).into_iter().flatten() {
        let m = p.get("mass_kg").and_then(Json::as_f64).unwrap_or(0.0);
        if p.get("shell").and_then(Json::as_bool).unwrap_or(false) {
            shell += m;
        } else {
            solid += m;
        }
    }
    let s3 = scale.powi(3);
    Some(crate::TruthGeometry {
        enclosed_volume_m3: enclosed * s3,
        surface_area_m2: area * scale * scale,
        material_volume_m3: material * s3,
        shell_mass_kg: shell,
        solid_mass_kg: solid,
    })
}

/// `ground_truth.json` in the scene (synthetic scenes) or the ABO weights table.
fn ground_truth(dir: &Path, name: &str, opts: &LoadOptions) -> Result<(Option<GroundTruth>, Option<String>), SceneError> {
    let gt_path = dir.join("ground_truth.json");
    if gt_path.is_file() {
        let text = std::fs::read_to_string(&gt_path).map_err(|e| file_err(&gt_path, format!("cannot read: {e}")))?;
        let v: Json = serde_json::from_str(&text).map_err(|e| file_err(&gt_path, format!("not valid JSON: {e}")))?;
        let mass = v.get("mass_kg").and_then(Json::as_f64);
        let description = v.get("description").and_then(Json::as_str).map(String::from);
        let points = truth_points(&v, opts.scale.unwrap_or(1.0));
        let geometry = truth_geometry(&v, opts.scale.unwrap_or(1.0));
        return Ok((Some(GroundTruth { mass_kg: mass, source: "ground_truth.json".into(), points, geometry }), description));
    }
    // Product metadata (an ABO listing's name, a capture app's note): `metadata.json` with a
    // `description` or `name`.
    let meta_path = dir.join("metadata.json");
    let description = if meta_path.is_file() {
        let text = std::fs::read_to_string(&meta_path).map_err(|e| file_err(&meta_path, format!("cannot read: {e}")))?;
        let v: Json = serde_json::from_str(&text).map_err(|e| file_err(&meta_path, format!("not valid JSON: {e}")))?;
        v.get("description").or_else(|| v.get("name")).or_else(|| v.get("item_name")).and_then(Json::as_str).map(String::from)
    } else {
        None
    };
    let found;
    let weights = match &opts.weights {
        Some(w) => Some(w),
        None => {
            found = super::dataset::weights_for_scene(dir)?;
            found.as_ref()
        }
    };
    if let Some(m) = weights.and_then(|w| w.get(super::dataset::asin(name))) {
        // A generated dataset keeps each object's full truth beside it (`synth_truth.json`); the
        // mass still comes from the weights table, as for ABO.
        let synth_path = dir.join("synth_truth.json");
        let geometry = if synth_path.is_file() {
            let text = std::fs::read_to_string(&synth_path).map_err(|e| file_err(&synth_path, format!("cannot read: {e}")))?;
            let v: Json = serde_json::from_str(&text).map_err(|e| file_err(&synth_path, format!("not valid JSON: {e}")))?;
            truth_geometry(&v, opts.scale.unwrap_or(1.0))
        } else {
            None
        };
        return Ok((
            Some(GroundTruth { mass_kg: Some(*m), source: "filtered_product_weights.json".into(), points: Vec::new(), geometry }),
            description,
        ));
    }
    Ok((None, description))
}
