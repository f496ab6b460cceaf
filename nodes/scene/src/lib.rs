//! Scenes and their geometry: posed views with intrinsics, masks and optional depth, loaded
//! from nerfstudio's `transforms.json` (and ABO-500 datasets of them); synthetic scenes with
//! exact ground truth; point clouds and space carving; PLY; colour maps for pictures.
//!
//! This crate knows nothing of the engine: the `scene` artifact's encoding lives with the other
//! artifact formats in `n2p-kinds`.

pub mod camera;
pub mod capture;
pub mod colour;
pub mod dataset;
pub mod decode;
pub mod depth;
pub mod geometry;
pub mod nerfstudio;
pub mod normalize;
pub mod ply;
pub mod synth;
pub mod testing;

use image::{GrayImage, RgbaImage};
use serde::{Deserialize, Serialize};

pub use camera::{Camera, Distortion, Intrinsics};
pub use normalize::FieldTransform;

/// A scene that does not load, naming the file (and frame) and the problem.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SceneError {
    #[error("{path}: {problem}")]
    File { path: String, problem: String },
    #[error("{path}, frame {frame} ({name}): {problem}")]
    Frame { path: String, frame: usize, name: String, problem: String },
}

pub(crate) fn file_error(path: &std::path::Path, problem: impl Into<String>) -> SceneError {
    SceneError::File { path: path.display().to_string(), problem: problem.into() }
}

/// A view whose stored bytes do not decode, naming the view's file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ViewError(String);

impl ViewError {
    pub fn new(message: impl Into<String>) -> Self {
        Self(message.into())
    }
}

/// Where a view's object mask comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskSource {
    /// The image's alpha channel (alpha > 0 is the object).
    Alpha,
    /// A separate mask image (value > 0 is the object).
    File,
    /// No mask: the whole image.
    None,
    /// A mask n2p made (held like a mask file): the pixels whose depth lies in the object's
    /// region, for a capture without masks.
    Region,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthEncoding {
    /// 16-bit PNG, multiplied by the scene's depth scale (nerfstudio: millimetres, 1e-3).
    Png16,
    /// NumPy `.npy` of little-endian f32, multiplied by the depth scale.
    NpyF32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewMeta {
    /// The frame's `file_path`, as written in transforms.json.
    pub name: String,
    pub camera: Camera,
    pub mask: MaskSource,
    /// Object pixels (the whole image without a mask).
    pub mask_area: u64,
    pub depth: Option<DepthEncoding>,
}

/// What is known to be true about the object, when anything is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    pub mass_kg: Option<f64>,
    /// Where it came from: `filtered_product_weights.json`, `ground_truth.json`.
    pub source: String,
    /// Surface points with their true property values (synthetic scenes), in world space.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<TruthPoint>,
    /// The object's true geometry, where known (synthetic scenes), for the geometry errors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<TruthGeometry>,
}

/// What a synthetic object's geometry truly is (docs/scenes.md, "Enclosed volume and surface
/// area"), in world units after the scene's scale.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthGeometry {
    /// The volume the outer surface encloses (a closed shell's cavity counts, an open bowl not).
    pub enclosed_volume_m3: f64,
    /// The area of that surface (both faces of an open thin wall; no face two parts share).
    pub surface_area_m2: f64,
    /// The volume of material.
    pub material_volume_m3: f64,
    /// The mass held in shells (follows the area) and in solid parts (follows the volume).
    pub shell_mass_kg: f64,
    pub solid_mass_kg: f64,
}

/// A surface point and its true values by property name (`density`, `friction`, `hardness`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthPoint {
    pub position: [f64; 3],
    pub values: std::collections::BTreeMap<String, f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneHeader {
    pub format: u32,
    pub name: String,
    /// World to field (ns) space; positions in this artifact are world space.
    pub transform: FieldTransform,
    /// Multiplies stored depth values to give world units.
    pub depth_scale: f64,
    pub views: Vec<ViewMeta>,
    pub ground_truth: Option<GroundTruth>,
    /// A description of the object, when the data has one (synthetic scenes do).
    pub description: Option<String>,
    /// The object's box in world units, [xmin, ymin, zmin, xmax, ymax, zmax], kept when it was
    /// given but some views had no depth to be masked by it (a field's depth masks them later).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crop_box: Option<[f64; 6]>,
}

/// A loaded scene: the header and the original encoded bytes of each view's files, decoded on
/// demand, so holding a scene costs its compressed size.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub header: SceneHeader,
    pub images: Vec<Vec<u8>>,
    pub masks: Vec<Option<Vec<u8>>>,
    pub depths: Vec<Option<Vec<u8>>>,
}

impl SceneHeader {
    /// The header's layout version, which the `scene` artifact carries.
    pub const FORMAT: u32 = 1;

    /// The canonical view (75th percentile of mask area), `None` without views.
    pub fn canonical_view(&self) -> Option<usize> {
        let areas: Vec<u64> = self.views.iter().map(|v| v.mask_area).collect();
        canonical_view(&areas)
    }
}

impl Scene {
    pub fn len(&self) -> usize {
        self.header.views.len()
    }

    pub fn is_empty(&self) -> bool {
        self.header.views.is_empty()
    }

    /// View `i`'s RGBA pixels, with background pixels (outside the mask) set to opaque white as
    /// the reference does.
    pub fn image(&self, i: usize) -> Result<RgbaImage, ViewError> {
        let name = &self.header.views[i].name;
        let mut img = decode::image(&self.images[i]).map_err(|e| ViewError(format!("decoding {name}: {e}")))?.to_rgba8();
        let mask = self.mask(i)?;
        for (p, m) in img.pixels_mut().zip(mask.pixels()) {
            if m.0[0] == 0 {
                *p = image::Rgba([255, 255, 255, 255]);
            } else {
                p.0[3] = 255;
            }
        }
        Ok(img)
    }

    /// View `i`'s object mask: 255 for the object, 0 elsewhere.
    pub fn mask(&self, i: usize) -> Result<GrayImage, ViewError> {
        let v = &self.header.views[i];
        let (w, h) = (v.camera.intrinsics.width, v.camera.intrinsics.height);
        match v.mask {
            MaskSource::None => Ok(GrayImage::from_pixel(w, h, image::Luma([255]))),
            MaskSource::Alpha => {
                let img = decode::image(&self.images[i]).map_err(|e| ViewError(format!("decoding {}: {e}", v.name)))?.to_rgba8();
                Ok(GrayImage::from_fn(w, h, |x, y| image::Luma([if img.get_pixel(x, y).0[3] > 0 { 255 } else { 0 }])))
            }
            MaskSource::File | MaskSource::Region => {
                let bytes = self.masks[i].as_ref().ok_or_else(|| ViewError(format!("the mask of {} is missing from the scene", v.name)))?;
                let m = decode::image(bytes).map_err(|e| ViewError(format!("decoding the mask of {}: {e}", v.name)))?.to_luma8();
                Ok(GrayImage::from_fn(w, h, |x, y| image::Luma([if m.get_pixel(x, y).0[0] > 0 { 255 } else { 0 }])))
            }
        }
    }

    /// View `i`'s depth map in world units along the camera's optical axis (z-depth), row-major;
    /// 0 where no depth was measured.
    pub fn depth(&self, i: usize) -> Result<Option<Vec<f32>>, ViewError> {
        let v = &self.header.views[i];
        let (Some(enc), Some(bytes)) = (v.depth, &self.depths[i]) else {
            return Ok(None);
        };
        let (w, h) = (v.camera.intrinsics.width, v.camera.intrinsics.height);
        let raw = depth::decode(enc, bytes, w, h).map_err(|e| ViewError(format!("depth of {}: {e}", v.name)))?;
        let s = self.header.depth_scale as f32;
        Ok(Some(raw.into_iter().map(|d| if d.is_finite() && d > 0.0 { d * s } else { 0.0 }).collect()))
    }

    pub fn cameras(&self) -> Vec<Camera> {
        self.header.views.iter().map(|v| v.camera).collect()
    }
}

/// The canonical view: the view at the 75th percentile of mask area
/// (`argsort(areas)[int(0.75 n)]`, as the reference).
pub fn canonical_view(areas: &[u64]) -> Option<usize> {
    if areas.is_empty() {
        return None;
    }
    let mut order: Vec<usize> = (0..areas.len()).collect();
    // A stable sort, like numpy's default for ties in practice.
    order.sort_by_key(|&i| areas[i]);
    Some(order[(0.75 * areas.len() as f64) as usize])
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod canonical_view_tests {
    use super::*;

    #[test]
    fn canonical_view_is_the_75th_percentile_of_mask_area() {
        assert_eq!(canonical_view(&[10, 40, 20, 30]), Some(1)); // sorted 10,20,30,40 -> index 3 -> view 1
        assert_eq!(canonical_view(&[5, 1, 3]), Some(0)); // sorted 1,3,5 -> int(2.25) = 2 -> view 0
        assert_eq!(canonical_view(&[7]), Some(0));
        assert_eq!(canonical_view(&[]), None);
    }
}
