//! `object_masks`: masks for the views a capture left without one (neither masks nor depth),
//! from a field's rendered depth: the object's region is found in that depth as `load_scene`
//! finds it in a sensor's (around the point the cameras look at, above the floor), or is the
//! crop box the scene was given, and each view's mask is what of it lies in the region.
//! A scene whose every view has a mask passes through unchanged, byte for byte, so graphs carry
//! the node at no cost to masked scenes.

use glam::DVec3;

use crate::artifacts::{DepthMaps, SceneArtifact, types};
use n2p_engine::{NodeContext, NodeError, NodeKind, NodeSchema, Outputs, ParamType, Value};
use n2p_scene::geometry::region::{Region, find_region_in, mask_views_with, z_depth_from_distance};
use n2p_scene::{MaskSource, Scene, ViewError};

pub struct ObjectMasks {
    schema: NodeSchema,
}

impl ObjectMasks {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "object_masks",
            1,
            "Masks the views without one (a capture of photos alone) by the object's region in a field's depth: the scene's crop box \
             when it was given, else found around the point the cameras look at, above the floor, as load_scene does with sensor depth. \
             A scene whose views all have masks passes through unchanged.",
        )
        .param(
            "crop",
            ParamType::Choice { options: vec!["auto".into(), "off".into()] },
            Some(Value::Str("auto".into())),
            "`auto` masks views without a mask by the object's region; `off` leaves them whole (the whole image is the object)",
        )
        .input("scene", types::SCENE, "the scene, as load_scene gives it")
        .input("depths", types::DEPTH_MAPS, "the field's depth at the scene's views (render_depth)")
        .output("scene", types::SCENE, "the same scene, every view masked");
        Self { schema }
    }
}

impl Default for ObjectMasks {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for ObjectMasks {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let input = ctx.input("scene")?;
        let mut scene = Scene::from_artifact(input)?;
        let unmasked = scene.header.views.iter().filter(|v| v.mask == MaskSource::None).count();
        if unmasked == 0 || ctx.str_param("crop")? == "off" {
            return Ok(Outputs::from([("scene".to_string(), input.bytes.to_vec())]));
        }
        let depths = DepthMaps::from_artifact(ctx.input("depths")?)?;
        let cameras = scene.cameras();
        if depths.distance.len() != cameras.len() {
            return Err(NodeError::failed(format!(
                "the depth maps are of {} views and the scene has {}: render them from this scene",
                depths.distance.len(),
                cameras.len()
            )));
        }
        for (i, (c, size)) in cameras.iter().zip(&depths.sizes).enumerate() {
            if (c.intrinsics.width, c.intrinsics.height) != *size {
                return Err(NodeError::failed(format!(
                    "the depth map of view {i} is {}x{}, its image {}x{}: render the depth from this scene",
                    size.0, size.1, c.intrinsics.width, c.intrinsics.height
                )));
            }
        }
        let mut z: Vec<Vec<f32>> = cameras.iter().zip(&depths.distance).map(|(c, d)| z_depth_from_distance(c, d)).collect();
        let (region, how) = match scene.header.crop_box {
            Some(b) => (
                Region { min: DVec3::new(b[0], b[1], b[2]), max: DVec3::new(b[3], b[4], b[5]), floor: None, floor_tolerance: 0.0 },
                "the crop box given",
            ),
            None => {
                let r = find_region_in(&cameras, |i| Ok(Some(z[i].clone()))).map_err(|e| {
                    NodeError::failed_with_help(
                        format!("the object was not found in the field's depth: {e}"),
                        "give `crop_box` (world metres), or masks (docs/scenes.md); check that the field trained (its PSNR)",
                    )
                })?;
                (
                    r,
                    if r.floor.is_some() {
                        "found in the field's depth, above the floor"
                    } else {
                        "found in the field's depth (no floor found)"
                    },
                )
            }
        };
        let done = mask_views_with(&mut scene, &region, |_, i| Ok::<_, ViewError>(Some(std::mem::take(&mut z[i]))))
            .map_err(|e| NodeError::failed(e.to_string()))?;
        let size = region.max - region.min;
        ctx.note(format!(
            "{} views masked by the object's region, {how}: {:.3} x {:.3} x {:.3} at [{:.3}, {:.3}, {:.3}]",
            done.masked, size.x, size.y, size.z, region.min.x, region.min.y, region.min.z
        ));
        if let Some(i) = scene.header.views.iter().position(|v| v.mask_area == 0) {
            return Err(NodeError::failed_with_help(
                format!("view {} ({}) sees nothing of the object's region in the field's depth", i, scene.header.views[i].name),
                "train the field longer, give `crop_box`, or remove the view",
            ));
        }
        Ok(Outputs::from([("scene".to_string(), scene.to_bytes()?)]))
    }
}
