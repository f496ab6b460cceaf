//! `load_scene`: a nerfstudio-format scene directory into a scene artifact.

use std::path::Path;

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value};
use n2p_engine::{NodeContext, Outputs};

use n2p_scene::nerfstudio::{LoadOptions, load};

pub struct LoadScene {
    schema: NodeSchema,
}

impl LoadScene {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "load_scene",
            2,
            "Loads a nerfstudio scene (transforms.json + images, masks from alpha or mask_path, optional depth) and checks it. \
             Ground truth comes from the scene's ground_truth.json or, for <dataset>/scenes/<name>, the dataset's filtered_product_weights.json.",
        )
        .param("path", ParamType::Path, None, "the scene directory (holding transforms.json)")
        .param(
            "scale",
            ParamType::Float { min: Some(f64::MIN_POSITIVE), max: None },
            Some(Value::Float(1.0)),
            "metres per unit of the poses: 1 for metric poses (ABO, phone AR captures); for a COLMAP capture, a known length in metres over the same length in pose units",
        )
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
        let path = ctx.str_param("path")?;
        ctx.check_cancelled()?;
        let opts = LoadOptions { scale: Some(ctx.f64_param("scale")?), ..Default::default() };
        let scene = load(Path::new(path), &opts).map_err(|e| {
            NodeError::failed_with_help(e.to_string(), "fix the file named above; nerfstudio's data format is described in docs/scenes.md")
        })?;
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
