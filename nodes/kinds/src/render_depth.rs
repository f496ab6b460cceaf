//! `render_depth`: depth maps (distance and opacity) rendered from a field at the training poses.

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs};
use n2p_engine::{NodeError, NodeKind, NodeSchema};

use crate::artifacts::DepthMaps;
use crate::artifacts::radiance_field;
use n2p_nerf::train::render_view;
use n2p_scene::Scene;

pub struct RenderDepth {
    schema: NodeSchema,
}

impl RenderDepth {
    pub fn new() -> Self {
        let schema = NodeSchema::new("render_depth", 1, "Per-view median depth (first sample where the cumulative weight reaches 0.5; Euclidean distance from the camera centre, world units) and accumulated opacity.")
            .input("field", types::RADIANCE_FIELD, "a trained field")
            .input("scene", types::SCENE, "the views to render")
            .output("depths", types::DEPTH_MAPS, "distance (0 where opacity < 0.5) and opacity per view");
        Self { schema }
    }
}

impl Default for RenderDepth {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for RenderDepth {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let (field, _) = radiance_field::from_artifact(ctx.input("field")?)?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let mut maps = DepthMaps { sizes: Vec::new(), distance: Vec::new(), opacity: Some(Vec::new()) };
        for (i, v) in scene.header.views.iter().enumerate() {
            ctx.check_cancelled()?;
            ctx.progress(i as u64, scene.len() as u64, "rendering depth");
            let (_, opacity, depth) = render_view(&field, &v.camera, [1.0; 3]);
            maps.sizes.push((v.camera.intrinsics.width, v.camera.intrinsics.height));
            maps.distance.push(depth);
            if let Some(o) = maps.opacity.as_mut() {
                o.push(opacity);
            }
        }
        Ok(Outputs::from([("depths".to_string(), maps.to_bytes()?)]))
    }
}
