//! COLMAP sparse models: `cameras` and `images` in text or binary, as COLMAP writes them
//! (`read_write_model.py` is the format's own description), read into views and written back.
//!
//! COLMAP stores world-to-camera poses in the OpenCV convention (x right, y down, z forward):
//! `x_cam = R(q) x_world + t`. The camera centre is `-Rᵀt`, and nerfstudio's OpenGL
//! camera-to-world matrix is `[Rᵀ · diag(1, -1, -1) | -Rᵀt]`. The world frame is kept as COLMAP
//! has it (n2p normalises the field from the poses; no axis is assumed up). Both conventions put
//! pixel centres at +0.5, so principal points carry over unchanged.
//!
//! COLMAP 3.12 and later also write `rigs` and `frames` files; they are ignored (every image
//! still has its own pose in `images`), and the import says so.

use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DQuat, DVec3};

use super::{CaptureError, CapturedView, ImportOptions, read_error, write_error};
use crate::{Camera, Distortion, Intrinsics};

/// A COLMAP camera: its model name, size and parameters in the model's order.
#[derive(Debug, Clone, PartialEq)]
pub struct ColmapCamera {
    pub model: String,
    pub width: u64,
    pub height: u64,
    pub params: Vec<f64>,
}

/// A registered COLMAP image: world-to-camera rotation (w, x, y, z) and translation.
#[derive(Debug, Clone, PartialEq)]
pub struct ColmapImage {
    pub qvec: [f64; 4],
    pub tvec: [f64; 3],
    pub camera_id: u32,
    pub name: String,
}

/// A sparse model: cameras and images by id.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Model {
    pub cameras: std::collections::BTreeMap<u32, ColmapCamera>,
    pub images: std::collections::BTreeMap<u32, ColmapImage>,
}

/// COLMAP's camera models: (id in the binary format, name, number of parameters).
const MODELS: [(i32, &str, usize); 12] = [
    (0, "SIMPLE_PINHOLE", 3),
    (1, "PINHOLE", 4),
    (2, "SIMPLE_RADIAL", 4),
    (3, "RADIAL", 5),
    (4, "OPENCV", 8),
    (5, "OPENCV_FISHEYE", 8),
    (6, "FULL_OPENCV", 12),
    (7, "FOV", 5),
    (8, "SIMPLE_RADIAL_FISHEYE", 4),
    (9, "RADIAL_FISHEYE", 5),
    (10, "THIN_PRISM_FISHEYE", 12),
    (11, "RAD_TAN_THIN_PRISM_FISHEYE", 16),
];

fn params_of(model: &str) -> Option<usize> {
    MODELS.iter().find(|m| m.1 == model).map(|m| m.2)
}

/// n2p's intrinsics for a COLMAP camera, or why its model cannot be used.
pub fn intrinsics(cam: &ColmapCamera) -> Result<Intrinsics, String> {
    let p = &cam.params;
    let (width, height) =
        (u32::try_from(cam.width).map_err(|_| "width too large")?, u32::try_from(cam.height).map_err(|_| "height too large")?);
    let none = Distortion::default();
    let (fx, fy, cx, cy, distortion) = match (cam.model.as_str(), p.as_slice()) {
        ("SIMPLE_PINHOLE", &[f, cx, cy]) => (f, f, cx, cy, none),
        ("PINHOLE", &[fx, fy, cx, cy]) => (fx, fy, cx, cy, none),
        ("SIMPLE_RADIAL", &[f, cx, cy, k]) => (f, f, cx, cy, Distortion { k1: k, ..none }),
        ("RADIAL", &[f, cx, cy, k1, k2]) => (f, f, cx, cy, Distortion { k1, k2, ..none }),
        ("OPENCV", &[fx, fy, cx, cy, k1, k2, p1, p2]) => (fx, fy, cx, cy, Distortion { k1, k2, p1, p2, ..none }),
        // The rational model reduces to n2p's polynomial one when its denominator is 1.
        ("FULL_OPENCV", &[fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6]) if [k4, k5, k6] == [0.0; 3] => {
            (fx, fy, cx, cy, Distortion { k1, k2, k3, p1, p2, ..none })
        }
        ("FULL_OPENCV", _) => {
            return Err("FULL_OPENCV with a rational denominator (k4, k5 or k6 not 0) is not supported: undistort the images with \
                 `colmap image_undistorter` (it writes PINHOLE cameras) and import that model"
                .into());
        }
        (m, _) if m.contains("FISHEYE") || m == "FOV" => {
            return Err(format!(
                "camera model {m} is not supported: n2p's rays and projections use the pinhole model with OpenCV's radial and \
                 tangential distortion; undistort the images with `colmap image_undistorter` (it writes PINHOLE cameras) and import \
                 that model"
            ));
        }
        (m, ps) => return Err(format!("camera model {m} with {} parameters is not one COLMAP writes", ps.len())),
    };
    if !(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite() && cx.is_finite() && cy.is_finite()) {
        return Err(format!("focal lengths {fx}, {fy} and principal point {cx}, {cy} are not a valid camera"));
    }
    Ok(Intrinsics { fx, fy, cx, cy, width, height, distortion })
}

/// The COLMAP camera for n2p's intrinsics: PINHOLE, OPENCV or FULL_OPENCV, whichever holds it.
pub fn colmap_camera(k: &Intrinsics) -> Result<ColmapCamera, String> {
    let d = k.distortion;
    let (model, params) = if d.is_identity() {
        ("PINHOLE", vec![k.fx, k.fy, k.cx, k.cy])
    } else if d.k3 == 0.0 && d.k4 == 0.0 {
        ("OPENCV", vec![k.fx, k.fy, k.cx, k.cy, d.k1, d.k2, d.p1, d.p2])
    } else if d.k4 == 0.0 {
        ("FULL_OPENCV", vec![k.fx, k.fy, k.cx, k.cy, d.k1, d.k2, d.p1, d.p2, d.k3, 0.0, 0.0, 0.0])
    } else {
        return Err(format!("the r^8 distortion term k4 = {} has no COLMAP camera model", d.k4));
    };
    Ok(ColmapCamera { model: model.into(), width: k.width as u64, height: k.height as u64, params })
}

/// OpenCV camera axes to OpenGL ones (flip y and z).
const CV_TO_GL: DMat3 = DMat3::from_cols(DVec3::X, DVec3::NEG_Y, DVec3::NEG_Z);

/// nerfstudio's camera-to-world (OpenGL) from COLMAP's world-to-camera (OpenCV).
pub fn camera_to_world(image: &ColmapImage) -> Result<DMat4, String> {
    let [w, x, y, z] = image.qvec;
    let norm = (w * w + x * x + y * y + z * z).sqrt();
    if !(norm.is_finite() && (norm - 1.0).abs() < 1e-3) || image.tvec.iter().any(|v| !v.is_finite()) {
        return Err(format!("the pose (q {:?}, t {:?}) is not a unit quaternion and a finite translation", image.qvec, image.tvec));
    }
    let r = DMat3::from_quat(DQuat::from_xyzw(x / norm, y / norm, z / norm, w / norm));
    let t = DVec3::from_array(image.tvec);
    let rt = r.transpose();
    let rot = rt * CV_TO_GL;
    Ok(DMat4::from_cols(rot.x_axis.extend(0.0), rot.y_axis.extend(0.0), rot.z_axis.extend(0.0), (-(rt * t)).extend(1.0)))
}

/// COLMAP's world-to-camera (qvec w, x, y, z with w >= 0; tvec) from a camera-to-world matrix.
pub fn world_to_camera(c2w: &DMat4) -> ([f64; 4], [f64; 3]) {
    let rt = DMat3::from_mat4(*c2w) * CV_TO_GL;
    let r = rt.transpose();
    let q = quat_from_rotation(&r);
    let t = -(r * c2w.w_axis.truncate());
    (q, t.to_array())
}

/// A rotation matrix's unit quaternion (w, x, y, z), w >= 0, by the largest-diagonal method
/// (stable for every rotation, exact to rounding).
fn quat_from_rotation(m: &DMat3) -> [f64; 4] {
    let a = |r: usize, c: usize| m.col(c)[r];
    let trace = a(0, 0) + a(1, 1) + a(2, 2);
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [0.25 * s, (a(2, 1) - a(1, 2)) / s, (a(0, 2) - a(2, 0)) / s, (a(1, 0) - a(0, 1)) / s]
    } else if a(0, 0) > a(1, 1) && a(0, 0) > a(2, 2) {
        let s = (1.0 + a(0, 0) - a(1, 1) - a(2, 2)).sqrt() * 2.0;
        [(a(2, 1) - a(1, 2)) / s, 0.25 * s, (a(0, 1) + a(1, 0)) / s, (a(0, 2) + a(2, 0)) / s]
    } else if a(1, 1) > a(2, 2) {
        let s = (1.0 + a(1, 1) - a(0, 0) - a(2, 2)).sqrt() * 2.0;
        [(a(0, 2) - a(2, 0)) / s, (a(0, 1) + a(1, 0)) / s, 0.25 * s, (a(1, 2) + a(2, 1)) / s]
    } else {
        let s = (1.0 + a(2, 2) - a(0, 0) - a(1, 1)).sqrt() * 2.0;
        [(a(1, 0) - a(0, 1)) / s, (a(0, 2) + a(2, 0)) / s, (a(1, 2) + a(2, 1)) / s, 0.25 * s]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    q.map(|v| sign * v / n)
}

/// Reads the model in `dir`: `cameras.bin` + `images.bin`, else `cameras.txt` + `images.txt`.
pub fn read_model(dir: &Path) -> Result<Model, CaptureError> {
    let (cams, imgs) = (dir.join("cameras.bin"), dir.join("images.bin"));
    if cams.is_file() && imgs.is_file() {
        return Ok(Model { cameras: read_cameras_bin(&cams)?, images: read_images_bin(&imgs)? });
    }
    let (cams, imgs) = (dir.join("cameras.txt"), dir.join("images.txt"));
    if cams.is_file() && imgs.is_file() {
        return Ok(Model { cameras: read_cameras_txt(&cams)?, images: read_images_txt(&imgs)? });
    }
    Err(read_error(dir, "no COLMAP model here: expected cameras.bin and images.bin, or cameras.txt and images.txt"))
}

/// The lines of a text model file, comments dropped, empty lines kept (an image's POINTS2D line
/// may be empty).
fn model_lines(path: &Path) -> Result<Vec<(usize, String)>, CaptureError> {
    let text = std::fs::read_to_string(path).map_err(|e| read_error(path, format!("cannot read: {e}")))?;
    Ok(text.lines().enumerate().filter(|(_, l)| !l.trim_start().starts_with('#')).map(|(i, l)| (i + 1, l.trim_end().to_string())).collect())
}

fn parse<T: std::str::FromStr>(path: &Path, line: usize, what: &str, s: Option<&str>) -> Result<T, CaptureError> {
    let s = s.ok_or_else(|| read_error(path, format!("line {line}: no {what}")))?;
    s.parse().map_err(|_| read_error(path, format!("line {line}: {what} `{s}` is not a number")))
}

pub fn read_cameras_txt(path: &Path) -> Result<std::collections::BTreeMap<u32, ColmapCamera>, CaptureError> {
    let mut out = std::collections::BTreeMap::new();
    for (n, line) in model_lines(path)? {
        let mut f = line.split_whitespace();
        let Some(id) = f.next() else { continue };
        let id: u32 = parse(path, n, "CAMERA_ID", Some(id))?;
        let model = f.next().ok_or_else(|| read_error(path, format!("line {n}: no MODEL")))?.to_string();
        let count = params_of(&model).ok_or_else(|| read_error(path, format!("line {n}: unknown camera model `{model}`")))?;
        let width = parse(path, n, "WIDTH", f.next())?;
        let height = parse(path, n, "HEIGHT", f.next())?;
        let params = f.map(|p| parse(path, n, "a parameter", Some(p))).collect::<Result<Vec<f64>, _>>()?;
        if params.len() != count {
            return Err(read_error(path, format!("line {n}: {model} has {count} parameters, this line {}", params.len())));
        }
        out.insert(id, ColmapCamera { model, width, height, params });
    }
    Ok(out)
}

pub fn read_images_txt(path: &Path) -> Result<std::collections::BTreeMap<u32, ColmapImage>, CaptureError> {
    let lines = model_lines(path)?;
    let mut out = std::collections::BTreeMap::new();
    // Line pairs: the image line, then its POINTS2D line (possibly empty). Trailing empty lines
    // after the last pair are not images.
    let mut i = 0;
    while i < lines.len() {
        let (n, line) = &lines[i];
        if line.trim().is_empty() {
            i += 1;
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 10 {
            return Err(read_error(path, format!("line {n}: an image line has IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME")));
        }
        let num = |k: usize, what: &str| parse::<f64>(path, *n, what, Some(f[k]));
        let id: u32 = parse(path, *n, "IMAGE_ID", Some(f[0]))?;
        let qvec = [num(1, "QW")?, num(2, "QX")?, num(3, "QY")?, num(4, "QZ")?];
        let tvec = [num(5, "TX")?, num(6, "TY")?, num(7, "TZ")?];
        let camera_id = parse(path, *n, "CAMERA_ID", Some(f[8]))?;
        // A name may hold spaces: it is the rest of the line.
        let name = line.split_whitespace().skip(9).collect::<Vec<_>>().join(" ");
        out.insert(id, ColmapImage { qvec, tvec, camera_id, name });
        i += 2;
    }
    Ok(out)
}

/// A little-endian reader over a binary model file, naming the file when it ends early.
struct Bin<'a> {
    path: &'a Path,
    bytes: Vec<u8>,
    at: usize,
}

impl<'a> Bin<'a> {
    fn open(path: &'a Path) -> Result<Self, CaptureError> {
        Ok(Self { path, bytes: std::fs::read(path).map_err(|e| read_error(path, format!("cannot read: {e}")))?, at: 0 })
    }
    fn take<const N: usize>(&mut self) -> Result<[u8; N], CaptureError> {
        let s = self.bytes.get(self.at..self.at + N).ok_or_else(|| read_error(self.path, format!("ends early at byte {}", self.at)))?;
        self.at += N;
        let mut out = [0u8; N];
        out.copy_from_slice(s);
        Ok(out)
    }
    fn u64(&mut self) -> Result<u64, CaptureError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn i32(&mut self) -> Result<i32, CaptureError> {
        Ok(i32::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64, CaptureError> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    /// A count that the rest of the file could hold (`each` bytes per item), so a damaged count
    /// is an error, not a huge allocation.
    fn count(&mut self, each: usize) -> Result<usize, CaptureError> {
        let n = self.u64()?;
        let left = (self.bytes.len() - self.at) as u64;
        if n.saturating_mul(each as u64) > left {
            return Err(read_error(self.path, format!("says it holds {n} entries but only {left} bytes follow")));
        }
        Ok(n as usize)
    }
    fn id(&mut self) -> Result<u32, CaptureError> {
        let v = self.i32()?;
        u32::try_from(v).map_err(|_| read_error(self.path, format!("negative id {v} at byte {}", self.at - 4)))
    }
}

pub fn read_cameras_bin(path: &Path) -> Result<std::collections::BTreeMap<u32, ColmapCamera>, CaptureError> {
    let mut b = Bin::open(path)?;
    let n = b.count(24)?;
    let mut out = std::collections::BTreeMap::new();
    for _ in 0..n {
        let id = b.id()?;
        let model_id = b.i32()?;
        let &(_, model, count) =
            MODELS.iter().find(|m| m.0 == model_id).ok_or_else(|| read_error(path, format!("camera {id}: unknown model id {model_id}")))?;
        let (width, height) = (b.u64()?, b.u64()?);
        let params = (0..count).map(|_| b.f64()).collect::<Result<Vec<_>, _>>()?;
        out.insert(id, ColmapCamera { model: model.into(), width, height, params });
    }
    Ok(out)
}

pub fn read_images_bin(path: &Path) -> Result<std::collections::BTreeMap<u32, ColmapImage>, CaptureError> {
    let mut b = Bin::open(path)?;
    let n = b.count(64)?;
    let mut out = std::collections::BTreeMap::new();
    for _ in 0..n {
        let id = b.id()?;
        let qvec = [b.f64()?, b.f64()?, b.f64()?, b.f64()?];
        let tvec = [b.f64()?, b.f64()?, b.f64()?];
        let camera_id = b.id()?;
        let mut name = Vec::new();
        loop {
            let [c] = b.take::<1>()?;
            if c == 0 {
                break;
            }
            name.push(c);
        }
        let name = String::from_utf8(name).map_err(|_| read_error(path, format!("image {id}: its name is not UTF-8")))?;
        let points = b.count(24)?;
        b.at += points * 24;
        out.insert(id, ColmapImage { qvec, tvec, camera_id, name });
    }
    Ok(out)
}

/// Where the model is inside a COLMAP project: the folder itself, `sparse/0`, `sparse`, or
/// `colmap/sparse/0` (what nerfstudio's `ns-process-data` writes).
fn find_model(src: &Path) -> Result<PathBuf, CaptureError> {
    let has = |d: &Path| ["cameras.bin", "cameras.txt"].iter().any(|f| d.join(f).is_file());
    for d in [src.to_path_buf(), src.join("sparse/0"), src.join("sparse"), src.join("colmap/sparse/0")] {
        if has(&d) {
            return Ok(d);
        }
    }
    Err(read_error(
        src,
        "no COLMAP model found: looked for cameras.{bin,txt} here and in sparse/0, sparse and colmap/sparse/0 (give the folder holding \
         cameras and images)",
    ))
}

/// The images folder: `--images`, else `images/` in the project (found from the model's folder
/// upwards).
fn find_images(src: &Path, model: &Path, opts: &ImportOptions) -> Result<PathBuf, CaptureError> {
    if let Some(d) = &opts.images {
        return if d.is_dir() { Ok(d.clone()) } else { Err(read_error(d, "the image folder does not exist")) };
    }
    for d in model.ancestors().take(4).chain([src]) {
        if d.join("images").is_dir() {
            return Ok(d.join("images"));
        }
    }
    Err(read_error(src, "no `images/` folder beside the model: give it with --images DIR"))
}

/// Reads a COLMAP project into views, in image-id order.
pub fn read_capture(src: &Path, opts: &ImportOptions) -> Result<(Vec<CapturedView>, Vec<String>), CaptureError> {
    let dir = find_model(src)?;
    let model = read_model(&dir)?;
    let images = find_images(src, &dir, opts)?;
    let mut notes = Vec::new();
    let rig_files: Vec<&str> = ["rigs.bin", "rigs.txt", "frames.bin", "frames.txt"].into_iter().filter(|f| dir.join(f).is_file()).collect();
    if !rig_files.is_empty() {
        notes.push(format!("ignored {} (COLMAP 3.12 rigs and frames): every image's own pose in `images` is used", rig_files.join(", ")));
    }
    let masks = images.parent().map(|p| p.join("masks")).filter(|p| p.is_dir());
    let mut views = Vec::with_capacity(model.images.len());
    for (id, img) in &model.images {
        let image_err = |problem: String| read_error(&dir, format!("image {id} ({}): {problem}", img.name));
        let cam = model.cameras.get(&img.camera_id).ok_or_else(|| image_err(format!("its camera {} is not in cameras", img.camera_id)))?;
        let intrinsics = intrinsics(cam).map_err(|e| image_err(format!("camera {}: {e}", img.camera_id)))?;
        let camera_to_world = camera_to_world(img).map_err(image_err)?;
        let rel = super::safe_relative(&img.name).ok_or_else(|| image_err("the name leaves the image folder".into()))?;
        let file = images.join(&rel);
        if !file.is_file() {
            return Err(image_err(format!("{} does not exist", file.display())));
        }
        // COLMAP's mask convention: masks/<image name>.png.
        let mask = masks.as_ref().map(|m| m.join(format!("{rel}.png"))).filter(|m| m.is_file());
        views.push(CapturedView {
            image: file,
            name: format!("images/{rel}"),
            camera: Camera { intrinsics, camera_to_world },
            mask,
            depth: None,
        });
    }
    Ok((views, notes))
}

/// Writes `scene_dir`'s cameras as a COLMAP text model (`sparse/0/{cameras,images,points3D}.txt`)
/// with its images (and mask files, as `masks/<name>.png`) beside it, at `out`.
pub fn export(scene_dir: &Path, out: &Path) -> Result<usize, CaptureError> {
    let scene = crate::nerfstudio::load(scene_dir, &Default::default()).map_err(|e| read_error(scene_dir, e.to_string()))?;
    let tmp = super::staging(out)?;
    let written = write_export(&scene, scene_dir, &tmp);
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    super::finish(&tmp, out)?;
    Ok(scene.len())
}

fn write_export(scene: &crate::Scene, scene_dir: &Path, root: &Path) -> Result<(), CaptureError> {
    use std::fmt::Write as _;
    let sparse = root.join("sparse/0");
    std::fs::create_dir_all(&sparse).map_err(|e| write_error(&sparse, e))?;
    let mut cameras: Vec<ColmapCamera> = Vec::new();
    let mut images = String::from(
        "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    for (i, v) in scene.header.views.iter().enumerate() {
        let cam = colmap_camera(&v.camera.intrinsics).map_err(|e| read_error(scene_dir, format!("view {}: {e}", v.name)))?;
        let camera_id = match cameras.iter().position(|c| *c == cam) {
            Some(p) => p + 1,
            None => {
                cameras.push(cam);
                cameras.len()
            }
        };
        let name = v.name.strip_prefix("images/").unwrap_or(&v.name).to_string();
        let rel = super::safe_relative(&name).ok_or_else(|| read_error(scene_dir, format!("view {}: not a relative path", v.name)))?;
        super::copy_into(&scene_dir.join(&v.name), root, &format!("images/{rel}"))?;
        if v.mask == crate::MaskSource::File {
            // COLMAP's convention, whatever the scene's mask files were: masks/<name>.png.
            let mask = scene.mask(i).map_err(|e| read_error(scene_dir, e.to_string()))?;
            let path = root.join(format!("masks/{rel}.png"));
            if let Some(d) = path.parent() {
                std::fs::create_dir_all(d).map_err(|e| write_error(d, e))?;
            }
            mask.save(&path).map_err(|e| write_error(&path, e))?;
        }
        let (q, t) = world_to_camera(&v.camera.camera_to_world);
        // `{:?}` prints the shortest decimal that reads back as the same f64: the round trip is exact.
        let _ =
            writeln!(images, "{} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {camera_id} {rel}\n", i + 1, q[0], q[1], q[2], q[3], t[0], t[1], t[2]);
    }
    let mut text = String::from("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    for (i, c) in cameras.iter().enumerate() {
        let params: Vec<String> = c.params.iter().map(|p| format!("{p:?}")).collect();
        let _ = writeln!(text, "{} {} {} {} {}", i + 1, c.model, c.width, c.height, params.join(" "));
    }
    for (file, body) in
        [("cameras.txt", text), ("images.txt", images), ("points3D.txt", "# 3D point list (none: n2p exports cameras only)\n".into())]
    {
        let path = sparse.join(file);
        std::fs::write(&path, body).map_err(|e| write_error(&path, e))?;
    }
    Ok(())
}
