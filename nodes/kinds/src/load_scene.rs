//! `load_scene`: a nerfstudio-format scene directory into a scene artifact.

use std::path::Path;

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value, kind_params};
use n2p_engine::{NodeContext, Outputs};

use n2p_scene::nerfstudio::{LoadOptions, load};

kind_params! {
    pub struct Params {
        /// the scene directory (holding transforms.json)
        path: String = (ParamType::Path, None),
        /// metres per unit of the poses: 1 for metric poses (ABO, phone AR captures); for a COLMAP capture, a known length in metres over the same length in pose units
        scale: f64 = (ParamType::Float { min: Some(f64::MIN_POSITIVE), max: None }, Some(Value::Float(1.0))),
        /// for views without a mask: `auto` masks each one with depth by the object's region (a crop box, given or found); `off` takes the whole image as the object
        crop: String = (ParamType::Choice { options: vec!["auto".into(), "off".into()] }, Some(Value::Str("auto".into()))),
        /// the object's box in world metres, [xmin, ymin, zmin, xmax, ymax, zmax]; empty: the scene's `crop_box` in transforms.json, else found from depth
        crop_box: Vec<f64> = (ParamType::List { item: Box::new(ParamType::Float { min: None, max: None }) }, Some(Value::List(Vec::new()))),
    }
}

pub struct LoadScene {
    schema: NodeSchema,
}

impl LoadScene {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "load_scene",
            6,
            "Loads a nerfstudio scene (transforms.json + images, masks from alpha or mask_path, optional depth) and checks it. \
             Views without a mask get one from their depth: the object is what lies in the crop box (`crop_box`, else the scene's \
             own `crop_box`, else found around the point the cameras look at, above the floor). \
             Ground truth comes from the scene's ground_truth.json or, for <dataset>/scenes/<name>, the dataset's filtered_product_weights.json \
             (a generated dataset's geometry truth from the scene's synth_truth.json).",
        )
        .params::<Params>()
        .output("scene", types::SCENE, "posed views with intrinsics, masks, depth and the world-to-field transform (world space)")
        .determinism(Determinism::Volatile);
        Self { schema }
    }
}

impl Default for LoadScene {
    fn default() -> Self {
        Self::new()
    }
}

fn track_tree(ctx: &NodeContext<'_>, dir: &Path) {
    ctx.track_file(dir);
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        match e.file_type() {
            Ok(t) if t.is_dir() => track_tree(ctx, &p),
            _ => ctx.track_file(&p),
        }
    }
}

impl NodeKind for LoadScene {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let path = p.path.as_str();
        ctx.check_cancelled()?;
        let opts = LoadOptions { scale: Some(p.scale), ..Default::default() };
        let mut scene = load(Path::new(path), &opts).map_err(|e| {
            NodeError::failed_with_help(e.to_string(), "fix the file named above; nerfstudio's data format is described in docs/scenes.md")
        })?;
        if p.crop == "auto" && scene.header.views.iter().any(|v| v.mask == n2p_scene::MaskSource::None) {
            let given = if p.crop_box.is_empty() {
                n2p_scene::nerfstudio::crop_box(Path::new(path), &opts).map_err(|e| NodeError::failed(e.to_string()))?
            } else {
                Some(crop_box(&p.crop_box)?)
            };
            mask_by_region(ctx, &mut scene, given)?;
        }
        ctx.progress(scene.len() as u64, scene.len() as u64, "views loaded");
        // The loader reads inside the folder (it refuses paths that escape) and, in an ABO-500
        // layout, the dataset's weights file: fingerprint every file and folder there, so the
        // next run skips the load while none changed, and an added or removed file (its
        // folder's time changes) loads again.
        track_tree(ctx, Path::new(path));
        if let Some(weights) = n2p_scene::dataset::weights_path_for_scene(Path::new(path)) {
            if let Some(root) = weights.parent() {
                ctx.track_file(root);
            }
            if weights.is_file() {
                ctx.track_file(&weights);
            }
        }
        Ok(Outputs::from([("scene".to_string(), scene.to_bytes()?)]))
    }
}

/// Six numbers as a box, or why not.
fn crop_box(values: &[f64]) -> Result<[f64; 6], NodeError> {
    match values {
        &[x0, y0, z0, x1, y1, z1] if x0 < x1 && y0 < y1 && z0 < z1 => Ok([x0, y0, z0, x1, y1, z1]),
        _ => Err(NodeError::failed_with_help(
            format!("`crop_box` must be six numbers [xmin, ymin, zmin, xmax, ymax, zmax] with each min below its max, not {values:?}"),
            "give the object's box in world metres (after `scale`), or leave it empty to find it from depth",
        )),
    }
}

/// Masks every view without one by the object's region (given, or found from depth), with a
/// note saying what was found.
fn mask_by_region(ctx: &NodeContext<'_>, scene: &mut n2p_scene::Scene, given: Option<[f64; 6]>) -> Result<(), NodeError> {
    use glam::DVec3;
    use n2p_scene::geometry::region::{Region, find_scene_region, mask_views};
    let with_depth = scene.header.views.iter().filter(|v| v.mask == n2p_scene::MaskSource::None && v.depth.is_some()).count();
    if with_depth == 0 && given.is_none() {
        ctx.note("views without masks and without depth: the object is found later, in the field's depth (`object_masks`), where the graph has that node; elsewhere the whole image is the object");
        return Ok(());
    }
    let (region, how) = match given {
        Some(b) => (Region::from_box(DVec3::new(b[0], b[1], b[2]), DVec3::new(b[3], b[4], b[5])), "the crop box given"),
        None => {
            let r = find_scene_region(scene).map_err(|e| {
                NodeError::failed_with_help(
                    format!("the scene has no masks and its object was not found: {e}"),
                    "give `crop_box`, or masks (docs/scenes.md)",
                )
            })?;
            let how = if r.floor.is_some() { "found from depth, above the floor" } else { "found from depth (no floor found)" };
            (r, how)
        }
    };
    let done = mask_views(scene, &region).map_err(|e| NodeError::failed(e.to_string()))?;
    if done.without_depth > 0
        && let Some(b) = given
    {
        // Kept for `object_masks`, which masks those views with a field's depth.
        scene.header.crop_box = Some(b);
    }
    let size = region.max - region.min;
    ctx.note(format!(
        "no masks: {} views masked by the object's box, {how}: {:.3} x {:.3} x {:.3} m at [{:.3}, {:.3}, {:.3}]{}",
        done.masked,
        size.x,
        size.y,
        size.z,
        region.min.x,
        region.min.y,
        region.min.z,
        if done.without_depth > 0 {
            format!("; {} views without depth are masked later, by the field's depth", done.without_depth)
        } else {
            String::new()
        }
    ));
    crate::object_masks::drop_views_seeing_nothing(ctx, scene, "in its depth", "check `crop_box` (world metres, after `scale`)")
}
