//! Phone captures with LiDAR depth: Record3D's EXR + JPG export and Polycam's raw data export.
//!
//! Both apps store ARKit's camera-to-world poses, whose camera axes are OpenGL's (+X right,
//! +Y up, looking along -Z), so the poses need no axis change; Polycam's world axes are
//! permuted as nerfstudio's `ns-process-data polycam` does (rows z, x, y), so a capture
//! converted by either tool has the same frame. Depth stays at the sensor's resolution
//! (256x192 against 1920x1440 colour); the loader resamples it.

use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DQuat, DVec3};
use serde_json::Value as Json;

use super::{CaptureError, CapturedView, DepthMap, ImportOptions, read_error};
use crate::{Camera, Distortion, Intrinsics};

fn read_json(path: &Path) -> Result<Json, CaptureError> {
    let text = std::fs::read_to_string(path).map_err(|e| read_error(path, format!("cannot read: {e}")))?;
    serde_json::from_str(&text).map_err(|e| read_error(path, format!("not valid JSON: {e}")))
}

fn number(v: &Json, key: &str, path: &Path) -> Result<f64, CaptureError> {
    v.get(key).and_then(Json::as_f64).filter(|x| x.is_finite()).ok_or_else(|| read_error(path, format!("no number `{key}`")))
}

fn numbers(v: &Json, path: &Path, what: &str, len: usize) -> Result<Vec<f64>, CaptureError> {
    let list = v.as_array().ok_or_else(|| read_error(path, format!("{what} is not a list")))?;
    let out: Vec<f64> = list.iter().filter_map(Json::as_f64).filter(|x| x.is_finite()).collect();
    if out.len() != len || list.len() != len {
        return Err(read_error(path, format!("{what} must be {len} numbers, it has {} entries", list.len())));
    }
    Ok(out)
}

fn size(v: f64, key: &str, path: &Path) -> Result<u32, CaptureError> {
    if v >= 1.0 && v <= u32::MAX as f64 && v.fract() == 0.0 {
        Ok(v as u32)
    } else {
        Err(read_error(path, format!("`{key}` = {v} is not an image size")))
    }
}

/// A single-channel float EXR (Record3D's depth, metres): the channel named Z, Y, R or depth,
/// else the only one.
pub fn read_exr_depth(path: &Path) -> Result<DepthMap, CaptureError> {
    let bad = |e: String| read_error(path, format!("not a readable EXR depth map: {e}"));
    let image = crate::decode::DecodeBudget::global().exr_file(path).map_err(|e| bad(e.to_string()))?;
    let layer = &image.layer_data;
    let channels = &layer.channel_data.list;
    let pick = ["Z", "Y", "R", "depth", "Depth"]
        .iter()
        .find_map(|want| channels.iter().find(|c| c.name.to_string() == *want))
        .or(if channels.len() == 1 { channels.first() } else { None })
        .ok_or_else(|| {
            let names: Vec<String> = channels.iter().map(|c| c.name.to_string()).collect();
            bad(format!("no depth channel among {names:?} (expected Z, Y, R or depth)"))
        })?;
    let (width, height) = (layer.size.width() as u32, layer.size.height() as u32);
    let metres: Vec<f32> = pick.sample_data.values_as_f32().map(|d| if d.is_finite() && d > 0.0 { d } else { 0.0 }).collect();
    if metres.len() != width as usize * height as usize {
        return Err(bad(format!("{} samples for {width}x{height}", metres.len())));
    }
    Ok(DepthMap { width, height, metres })
}

/// Frame `i` of a phone capture, named `images/frame_<i>` in the scene (the apps' own names are
/// indices or timestamps), without a mask.
fn frame(i: usize, image: PathBuf, camera: Camera, depth: Option<DepthMap>) -> CapturedView {
    let ext = image.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
    CapturedView { image, name: format!("images/frame_{i:05}.{ext}"), camera, mask: None, depth }
}

/// Record3D's EXR + JPG export: `metadata.json` (w, h, dw, dh, K column-major, poses as
/// [qx, qy, qz, qw, tx, ty, tz], optional per-frame [fx, fy, cx, cy]), `rgb/<i>.jpg`,
/// `depth/<i>.exr` (metres). Record3D writes LiDAR confidence only into `.r3d` files, which are
/// not read; its EXR depth is used as it is.
pub fn read_record3d(src: &Path) -> Result<(Vec<CapturedView>, Vec<String>), CaptureError> {
    let meta_path = src.join("metadata.json");
    let meta = read_json(&meta_path)?;
    let (w, h) = (size(number(&meta, "w", &meta_path)?, "w", &meta_path)?, size(number(&meta, "h", &meta_path)?, "h", &meta_path)?);
    let k = numbers(meta.get("K").unwrap_or(&Json::Null), &meta_path, "`K`", 9)?;
    // Column-major 3x3: [fx, 0, 0, 0, fy, 0, cx, cy, 1].
    let base = [k[0], k[4], k[6], k[7]];
    let poses = meta.get("poses").and_then(Json::as_array).ok_or_else(|| read_error(&meta_path, "no `poses` list"))?;
    let per_frame = meta.get("perFrameIntrinsicCoeffs").and_then(Json::as_array);
    let mut notes = Vec::new();
    if per_frame.is_some_and(|p| p.len() != poses.len()) {
        return Err(read_error(&meta_path, "`perFrameIntrinsicCoeffs` and `poses` differ in length"));
    }
    let mut views = Vec::with_capacity(poses.len());
    let mut missing_depth = 0;
    for (i, pose) in poses.iter().enumerate() {
        let what = format!("`poses`[{i}]");
        let p = numbers(pose, &meta_path, &what, 7)?;
        let q = DQuat::from_xyzw(p[0], p[1], p[2], p[3]);
        if (q.length() - 1.0).abs() > 1e-3 {
            return Err(read_error(&meta_path, format!("{what} is not a unit quaternion and a position")));
        }
        let r = DMat3::from_quat(q.normalize());
        let c2w =
            DMat4::from_cols(r.x_axis.extend(0.0), r.y_axis.extend(0.0), r.z_axis.extend(0.0), DVec3::new(p[4], p[5], p[6]).extend(1.0));
        let [fx, fy, cx, cy] = match per_frame {
            Some(list) => {
                let c = numbers(&list[i], &meta_path, &format!("`perFrameIntrinsicCoeffs`[{i}]"), 4)?;
                [c[0], c[1], c[2], c[3]]
            }
            None => base,
        };
        let intrinsics = Intrinsics { fx, fy, cx, cy, width: w, height: h, distortion: Distortion::default() };
        let image = ["jpg", "jpeg", "png"]
            .iter()
            .map(|ext| src.join(format!("rgb/{i}.{ext}")))
            .find(|p| p.is_file())
            .ok_or_else(|| read_error(src, format!("frame {i}: no rgb/{i}.jpg")))?;
        let depth_path = src.join(format!("depth/{i}.exr"));
        let depth = if depth_path.is_file() {
            Some(read_exr_depth(&depth_path)?)
        } else {
            missing_depth += 1;
            None
        };
        views.push(frame(i, image, Camera { intrinsics, camera_to_world: c2w }, depth));
    }
    if missing_depth > 0 {
        notes.push(format!("{missing_depth} of {} frames have no depth/<i>.exr", views.len()));
    }
    Ok((views, notes))
}

/// A stem's sort key: numbers in numeric order (Polycam names keyframes by timestamp).
fn stem_order(p: &Path) -> (u64, String) {
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    (stem.parse().unwrap_or(u64::MAX), stem)
}

fn files_in(dir: &Path, exts: &[&str]) -> Result<Vec<PathBuf>, CaptureError> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| read_error(dir, format!("cannot list: {e}")))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| exts.iter().any(|x| e.eq_ignore_ascii_case(x))))
        .collect();
    out.sort_by_key(|p| stem_order(p));
    Ok(out)
}

/// ARKit's confidence level (0 low, 1 medium, 2 high) of an 8-bit confidence value: maps that
/// hold the levels themselves are read as they are, maps spread over 0-255 in thirds.
fn confidence_levels(values: &[u8]) -> Vec<u8> {
    if values.iter().all(|&v| v <= 2) { values.to_vec() } else { values.iter().map(|&v| (v as u16 * 3 / 256) as u8).collect() }
}

/// Polycam's raw data export: `keyframes/{corrected_,}images/<t>.jpg`, `keyframes/{corrected_,}
/// cameras/<t>.json` (fx, fy, cx, cy, width, height, t_00..t_23), `keyframes/depth/<t>.png`
/// (16-bit millimetres) and `keyframes/confidence/<t>.png`. The corrected (optimised) images and
/// cameras are used where the export has them, as nerfstudio does.
pub fn read_polycam(src: &Path, opts: &ImportOptions) -> Result<(Vec<CapturedView>, Vec<String>), CaptureError> {
    let keyframes = if src.join("keyframes").is_dir() { src.join("keyframes") } else { src.to_path_buf() };
    let pick = |corrected: &str, plain: &str| {
        let c = keyframes.join(corrected);
        if c.is_dir() && std::fs::read_dir(&c).is_ok_and(|mut d| d.next().is_some()) { c } else { keyframes.join(plain) }
    };
    let (images_dir, cameras_dir) = (pick("corrected_images", "images"), pick("corrected_cameras", "cameras"));
    if !images_dir.is_dir() || !cameras_dir.is_dir() {
        return Err(read_error(src, "not a Polycam raw data export: expected keyframes/images and keyframes/cameras"));
    }
    let mut notes = vec![format!("images from {}, cameras from {}", rel(&keyframes, &images_dir), rel(&keyframes, &cameras_dir))];
    let (mut dropped, mut measured) = (0u64, 0u64);
    let mut views = Vec::new();
    for (i, image) in files_in(&images_dir, &["jpg", "jpeg", "png"])?.into_iter().enumerate() {
        let stem = image.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let cam_path = cameras_dir.join(format!("{stem}.json"));
        let cam = read_json(&cam_path)?;
        let n = |key: &str| number(&cam, key, &cam_path);
        let intrinsics = Intrinsics {
            fx: n("fx")?,
            fy: n("fy")?,
            cx: n("cx")?,
            cy: n("cy")?,
            width: size(n("width")?, "width", &cam_path)?,
            height: size(n("height")?, "height", &cam_path)?,
            distortion: Distortion::default(),
        };
        let t = |r: usize, c: usize| n(&format!("t_{r}{c}"));
        let row = |r: usize| -> Result<[f64; 4], CaptureError> { Ok([t(r, 0)?, t(r, 1)?, t(r, 2)?, t(r, 3)?]) };
        let rows = [row(2)?, row(0)?, row(1)?];
        let c2w = DMat4::from_cols(
            DVec3::new(rows[0][0], rows[1][0], rows[2][0]).extend(0.0),
            DVec3::new(rows[0][1], rows[1][1], rows[2][1]).extend(0.0),
            DVec3::new(rows[0][2], rows[1][2], rows[2][2]).extend(0.0),
            DVec3::new(rows[0][3], rows[1][3], rows[2][3]).extend(1.0),
        );
        let depth_path = keyframes.join(format!("depth/{stem}.png"));
        let depth = if depth_path.is_file() {
            let bytes = std::fs::read(&depth_path).map_err(|e| read_error(&depth_path, format!("cannot read: {e}")))?;
            let img = crate::decode::image(&bytes).map_err(|e| read_error(&depth_path, format!("not a readable PNG: {e}")))?;
            let image::DynamicImage::ImageLuma16(mm) = img else {
                return Err(read_error(
                    &depth_path,
                    format!("a Polycam depth map is a 16-bit grey PNG (millimetres), this one is {:?}", img.color()),
                ));
            };
            let (dw, dh) = mm.dimensions();
            let mut metres: Vec<f32> = mm.pixels().map(|p| p.0[0] as f32 * 1e-3).collect();
            let conf_path = keyframes.join(format!("confidence/{stem}.png"));
            if conf_path.is_file() {
                let conf = crate::decode::DecodeBudget::global()
                    .image_file(&conf_path)
                    .map_err(|e| read_error(&conf_path, format!("not a readable image: {e}")))?
                    .to_luma8();
                if conf.dimensions() != (dw, dh) {
                    return Err(read_error(&conf_path, format!("is {}x{} but its depth map is {dw}x{dh}", conf.width(), conf.height())));
                }
                for (d, level) in metres.iter_mut().zip(confidence_levels(conf.as_raw())) {
                    if *d > 0.0 {
                        measured += 1;
                        if level < opts.min_confidence {
                            *d = 0.0;
                            dropped += 1;
                        }
                    }
                }
            }
            Some(DepthMap { width: dw, height: dh, metres })
        } else {
            None
        };
        views.push(frame(i, image, Camera { intrinsics, camera_to_world: c2w }, depth));
    }
    if measured > 0 {
        notes.push(format!(
            "dropped {dropped} of {measured} depth pixels below confidence {} (ARKit's scale: 0 low, 1 medium, 2 high)",
            opts.min_confidence
        ));
    }
    Ok((views, notes))
}

fn rel(root: &Path, p: &Path) -> String {
    p.strip_prefix(root).unwrap_or(p).display().to_string()
}
