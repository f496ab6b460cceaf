//! `render_depth`: depth maps (distance and opacity) rendered from a field at the training poses.

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use crate::nerf_device::BackendParams;
use crate::params::float;
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Resource, Value};
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_nerf::gpu::render_rays_gpu;
use n2p_nerf_gpu::GpuField;
use std::collections::BTreeMap;

use crate::artifacts::DepthMaps;
use crate::artifacts::radiance_field;
use n2p_nerf::train::{render_rays, view_images, view_rays};
use n2p_nerf::views::seen_by_share;
use n2p_scene::{Camera, Scene};

kind_params! {
    pub struct Params {
        /// the depth is the field's over the cells at least this share of the views see (their frames, in front of them; 0: every cell): the object is what the cameras look at, so a floater in front of one camera, out of the others' frames, no longer hides it from that view
        views_share: f64 = (ParamType::Float { min: Some(0.0), max: Some(1.0) }, float(0.5)),
    }
    include { device: BackendParams }
}

pub struct RenderDepth {
    schema: NodeSchema,
}

impl RenderDepth {
    pub fn new() -> Self {
        let schema = NodeSchema::new("render_depth", 3, "Per-view median depth (first sample where the cumulative weight reaches 0.5; Euclidean distance from the camera centre, world units) and accumulated opacity, over the part of the field enough of the views see.")
            .params::<Params>()
            .input("field", types::RADIANCE_FIELD, "a trained field")
            .input("scene", types::SCENE, "the views to render")
            .output("depths", types::DEPTH_MAPS, "distance (0 where opacity < 0.5) and opacity per view")
            // A GPU's sums differ from the CPU's in the last bits: the first result is kept.
            .determinism(Determinism::Recorded);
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

    fn resource(&self, params: &BTreeMap<String, Value>) -> Resource {
        crate::nerf_device::resource(params)
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let (mut field, _) = radiance_field::from_artifact(ctx.input("field")?)?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let p: Params = ctx.typed()?;
        if p.views_share > 0.0 {
            let cameras: Vec<Camera> = scene.header.views.iter().map(|v| v.camera).collect();
            let keep = seen_by_share(field.occupancy.res, &cameras, &field.transform, p.views_share);
            field.occupancy.restrict(&keep);
        }
        let device_params = p.device;
        let gpu = crate::nerf_device::choose(ctx, &device_params, "rendering")?;
        let mut device = None;
        if let Some(g) = &gpu {
            match GpuField::new(g, field.layout.gpu_desc(), &field.params) {
                Ok(d) => device = Some(d),
                Err(e) => crate::nerf_device::unsupported(ctx, &device_params, "rendering", g, e)?,
            }
        }
        let mut maps = DepthMaps { sizes: Vec::new(), distance: Vec::new(), opacity: Some(Vec::new()) };
        for (i, v) in scene.header.views.iter().enumerate() {
            ctx.check_cancelled()?;
            ctx.progress(i as u64, scene.len() as u64, "rendering depth");
            let rays = view_rays(&field, &v.camera);
            let results = match &device {
                Some(d) => {
                    render_rays_gpu(d, &field, &rays, [1.0; 3]).map_err(|e| NodeError::failed(format!("rendering on the GPU: {e}")))?
                }
                None => render_rays(&field, &rays, [1.0; 3]),
            };
            let (_, opacity, depth) = view_images(&field, &results);
            maps.sizes.push((v.camera.intrinsics.width, v.camera.intrinsics.height));
            maps.distance.push(depth);
            if let Some(o) = maps.opacity.as_mut() {
                o.push(opacity);
            }
        }
        Ok(Outputs::from([("depths".to_string(), maps.to_bytes()?)]))
    }
}
