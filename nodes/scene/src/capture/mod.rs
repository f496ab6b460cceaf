//! Captures from other tools, converted to the nerfstudio scene everything else reads
//! (`n2p scene import`), and a scene written back out for COLMAP-based tools (`n2p scene export
//! colmap`).
//!
//! Every import writes into a fresh folder beside the destination and renames it into place once
//! complete, so a failed import leaves nothing half-written. Poses come out as nerfstudio's
//! camera-to-world matrices in the OpenGL convention (+X right, +Y up, looking along -Z); depth
//! as float32 `.npy` in metres at the sensor's own resolution (the loader resamples it).

pub mod colmap;
pub mod phone;

use std::path::{Path, PathBuf};

use crate::Camera;

/// A capture that cannot be imported or exported, naming the file and the problem.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CaptureError {
    #[error("{path}: {problem}")]
    File { path: String, problem: String },
    #[error("{path}: {problem}")]
    Write { path: String, problem: String },
}

pub(crate) fn read_error(path: &Path, problem: impl Into<String>) -> CaptureError {
    CaptureError::File { path: path.display().to_string(), problem: problem.into() }
}

pub(crate) fn write_error(path: &Path, problem: impl std::fmt::Display) -> CaptureError {
    CaptureError::Write { path: path.display().to_string(), problem: problem.to_string() }
}

/// The capture formats `n2p scene import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureKind {
    Colmap,
    Record3d,
    Polycam,
}

/// How a capture is read.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// COLMAP: the image folder, when it is not `images/` beside the model.
    pub images: Option<PathBuf>,
    /// The lowest LiDAR confidence kept, on ARKit's scale (0 low, 1 medium, 2 high); depth
    /// pixels below it are dropped (written as 0, "not measured"). Only where a confidence map
    /// exists (Polycam).
    pub min_confidence: u8,
    /// Written to the scene's `metadata.json` as its `description` (the caption's fallback).
    pub description: Option<String>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self { images: None, min_confidence: 1, description: None }
    }
}

/// A depth map in metres (0 where nothing was measured), row-major, at its sensor's resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    pub metres: Vec<f32>,
}

/// One view of a capture, ready to be written as a nerfstudio frame.
#[derive(Debug, Clone)]
pub struct CapturedView {
    /// The image file as the capture has it.
    pub image: PathBuf,
    /// Its path inside the written scene (`images/...`).
    pub name: String,
    pub camera: Camera,
    pub mask: Option<PathBuf>,
    pub depth: Option<DepthMap>,
}

/// What an import wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSummary {
    pub views: usize,
    pub with_depth: usize,
    pub with_mask: usize,
    /// Things the user should know (frames skipped, files ignored).
    pub notes: Vec<String>,
}

/// Reads a capture of `kind` at `src` and writes it as a nerfstudio scene at `out`, which must
/// not exist or be empty.
pub fn import(kind: CaptureKind, src: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportSummary, CaptureError> {
    let (views, notes) = match kind {
        CaptureKind::Colmap => colmap::read_capture(src, opts)?,
        CaptureKind::Record3d => phone::read_record3d(src)?,
        CaptureKind::Polycam => phone::read_polycam(src, opts)?,
    };
    if views.is_empty() {
        return Err(read_error(src, "the capture has no views"));
    }
    write_nerfstudio(&views, out, opts.description.as_deref())?;
    Ok(ImportSummary {
        views: views.len(),
        with_depth: views.iter().filter(|v| v.depth.is_some()).count(),
        with_mask: views.iter().filter(|v| v.mask.is_some()).count(),
        notes,
    })
}

/// A scene-relative path that stays inside the scene: no absolute paths, no `..`.
pub(crate) fn safe_relative(name: &str) -> Option<String> {
    let p = Path::new(name);
    let ok = !name.is_empty() && p.components().all(|c| matches!(c, std::path::Component::Normal(_)));
    ok.then(|| p.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/"))
}

/// A fresh staging folder beside `out`, renamed into place by [`finish`].
pub(crate) fn staging(out: &Path) -> Result<PathBuf, CaptureError> {
    if out.exists() && std::fs::read_dir(out).map_err(|e| write_error(out, e))?.next().is_some() {
        return Err(write_error(out, "exists and is not empty: give a new folder (nothing was written)"));
    }
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| write_error(parent, e))?;
    let leaf = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    let tmp = parent.join(format!(".{leaf}.partial-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| write_error(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| write_error(&tmp, e))?;
    Ok(tmp)
}

pub(crate) fn finish(tmp: &Path, out: &Path) -> Result<(), CaptureError> {
    if out.exists() {
        std::fs::remove_dir(out).map_err(|e| write_error(out, e))?;
    }
    std::fs::rename(tmp, out).map_err(|e| write_error(out, e))
}

pub(crate) fn copy_into(from: &Path, root: &Path, rel: &str) -> Result<(), CaptureError> {
    let to = root.join(rel);
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
    }
    std::fs::copy(from, &to).map_err(|e| read_error(from, format!("cannot copy it into the scene: {e}")))?;
    Ok(())
}

/// The 4x4 rows of a camera-to-world matrix, as transforms.json writes them.
pub(crate) fn matrix_rows(m: &glam::DMat4) -> Vec<[f64; 4]> {
    (0..4).map(|r| [m.col(0)[r], m.col(1)[r], m.col(2)[r], m.col(3)[r]]).collect()
}

fn write_nerfstudio(views: &[CapturedView], out: &Path, description: Option<&str>) -> Result<(), CaptureError> {
    let tmp = staging(out)?;
    // The same checks as `scene check`, before the scene is moved into place.
    let written = write_frames(views, &tmp, description).and_then(|()| {
        crate::nerfstudio::load(&tmp, &Default::default()).map(drop).map_err(|e| {
            let problem = e.to_string().replace(&tmp.display().to_string(), &out.display().to_string());
            CaptureError::File { path: out.display().to_string(), problem: format!("the imported scene does not load: {problem}") }
        })
    });
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    finish(&tmp, out)
}

fn write_frames(views: &[CapturedView], root: &Path, description: Option<&str>) -> Result<(), CaptureError> {
    let mut frames = Vec::with_capacity(views.len());
    for v in views {
        copy_into(&v.image, root, &v.name)?;
        let k = v.camera.intrinsics;
        let d = k.distortion;
        let mut frame = serde_json::json!({
            "file_path": v.name,
            "transform_matrix": matrix_rows(&v.camera.camera_to_world),
            "camera_model": if d.is_identity() { "PINHOLE" } else { "OPENCV" },
            "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx, "cy": k.cy, "w": k.width, "h": k.height,
        });
        if !d.is_identity() {
            for (key, value) in [("k1", d.k1), ("k2", d.k2), ("k3", d.k3), ("k4", d.k4), ("p1", d.p1), ("p2", d.p2)] {
                frame[key] = value.into();
            }
        }
        let stem = Path::new(&v.name).with_extension("");
        if let Some(mask) = &v.mask {
            let rel = format!("masks/{}.png", stem.strip_prefix("images").unwrap_or(&stem).display());
            copy_into(mask, root, &rel)?;
            frame["mask_path"] = rel.into();
        }
        if let Some(depth) = &v.depth {
            let rel = format!("depth/{}.npy", stem.strip_prefix("images").unwrap_or(&stem).display());
            let path = root.join(&rel);
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
            }
            std::fs::write(&path, crate::depth::write_npy_f32(&depth.metres, depth.width, depth.height))
                .map_err(|e| write_error(&path, e))?;
            frame["depth_file_path"] = rel.into();
        }
        frames.push(frame);
    }
    let transforms = serde_json::json!({ "depth_unit_scale_factor": 1.0, "frames": frames });
    let tf = root.join("transforms.json");
    let text = serde_json::to_vec_pretty(&transforms).map_err(|e| write_error(&tf, e))?;
    std::fs::write(&tf, text).map_err(|e| write_error(&tf, e))?;
    if let Some(d) = description {
        let meta = root.join("metadata.json");
        let text = serde_json::to_vec_pretty(&serde_json::json!({ "description": d })).map_err(|e| write_error(&meta, e))?;
        std::fs::write(&meta, text).map_err(|e| write_error(&meta, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
