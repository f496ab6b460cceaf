//! `object_masks`: masks for the views a capture left without one (neither masks nor depth),
//! from a field's rendered depth: the object's region is found in that depth as `load_scene`
//! finds it in a sensor's (around the point the cameras look at, above the floor), less the
//! points most other views see through (the field's haze), or is the crop box the scene was
//! given, and each view's mask is what of it lies in the region.
//! A scene whose every view has a mask passes through unchanged, byte for byte, so graphs carry
//! the node at no cost to masked scenes.

use glam::DVec3;

use crate::artifacts::{DepthMaps, SceneArtifact, types};
use n2p_engine::{NodeContext, NodeError, NodeKind, NodeSchema, Outputs, ParamType, Value, kind_params};
use n2p_scene::geometry::region::{Region, find_region_in_field_depth, mask_views_with, z_depth_from_distance};
use n2p_scene::{MaskSource, Scene, ViewError, ViewMeta};

kind_params! {
    pub struct Params {
        /// `auto` masks views without a mask by the object's region; `off` leaves them whole (the whole image is the object)
        crop: String = (ParamType::Choice { options: vec!["auto".into(), "off".into()] }, Some(Value::Str("auto".into()))),
    }
}

pub struct ObjectMasks {
    schema: NodeSchema,
}

impl ObjectMasks {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "object_masks",
            4,
            "Masks the views without one (a capture of photos alone) by the object's region in a field's depth: the scene's crop box \
             when it was given, else found around the point the cameras look at, above the floor, as load_scene does with sensor depth, \
             less the points most other views see through (a field's haze in front of one view). A scene whose views all have masks \
             passes through unchanged.",
        )
        .params::<Params>()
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
        let p: Params = ctx.typed()?;
        let input = ctx.input("scene")?;
        let mut scene = Scene::from_artifact(input)?;
        let unmasked = scene.header.views.iter().filter(|v| v.mask == MaskSource::None).count();
        if unmasked == 0 || p.crop.as_str() == "off" {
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
            Some(b) => (Region::from_box(DVec3::new(b[0], b[1], b[2]), DVec3::new(b[3], b[4], b[5])), "the crop box given"),
            None => {
                let r = find_region_in_field_depth(&cameras, &z).map_err(|e| {
                    NodeError::failed_with_help(
                        format!("the object was not found in the field's depth: {e}"),
                        "give `crop_box` (world metres), or masks (docs/scenes.md); check that the field trained (its PSNR)",
                    )
                })?;
                let how = if r.floor.is_some() {
                    "found in the field's depth, above the floor"
                } else {
                    "found in the field's depth (no floor found)"
                };
                (r, how)
            }
        };
        let done = mask_views_with(&mut scene, &region, |_, i| Ok::<_, ViewError>(Some(std::mem::take(&mut z[i]))))
            .map_err(|e| NodeError::failed(e.to_string()))?;
        let size = region.max - region.min;
        let found = format!(
            "{how}: {:.3} x {:.3} x {:.3} at [{:.3}, {:.3}, {:.3}]",
            size.x, size.y, size.z, region.min.x, region.min.y, region.min.z
        );
        ctx.note(format!("{} views masked by the object's region, {found}", done.masked));
        // A failure says which region missed the views: a failed node's notes are not shown.
        drop_views_seeing_nothing(
            ctx,
            &scene,
            "in the field's depth",
            &format!("the region was {found}; train the field longer, or give `crop_box`"),
        )?;
        Ok(Outputs::from([("scene".to_string(), scene.to_bytes()?)]))
    }
}

/// The fewest views that must see the object's region, as a share of all (and at least 3).
const MIN_SEEING_SHARE: f64 = 0.25;

/// Views whose mask from the object's region came out empty see only floor and background there
/// (an edge view, a field still blurred in it). They are dropped from the object: their empty
/// mask gives no point, and their depth only carves free space. The run says which, and fails
/// only when too few views see the object, saying how many. `where_` says whose depth (`in the
/// field's depth`); `help` what to try.
pub(crate) fn drop_views_seeing_nothing(ctx: &NodeContext<'_>, scene: &Scene, where_: &str, help: &str) -> Result<(), NodeError> {
    if let Some(note) = views_seeing_nothing(&scene.header.views, where_, help)? {
        ctx.note(note);
    }
    Ok(())
}

/// [`drop_views_seeing_nothing`]'s decision: the note to make, if any, or the failure.
fn views_seeing_nothing(views: &[ViewMeta], where_: &str, help: &str) -> Result<Option<String>, NodeError> {
    let blind: Vec<usize> = (0..views.len()).filter(|&i| views[i].mask == MaskSource::Region && views[i].mask_area == 0).collect();
    if blind.is_empty() {
        return Ok(None);
    }
    let seeing = views.len() - blind.len();
    let needed = ((views.len() as f64 * MIN_SEEING_SHARE).ceil() as usize).max(3).min(views.len());
    let first = format!("view {} ({})", blind[0], views[blind[0]].name);
    let (which, verb) = if blind.len() == 1 { (first, "sees") } else { (format!("{first} and {} others", blind.len() - 1), "see") };
    if seeing < needed {
        return Err(NodeError::failed_with_help(
            format!(
                "{which} {verb} nothing of the object's region {where_}: {seeing} of {} views see it, and at least {needed} must",
                views.len()
            ),
            format!("{help}, or remove the views that miss the object"),
        ));
    }
    Ok(Some(format!(
        "{which} {verb} nothing of the object's region {where_}: dropped from the object (no points; their depth only carves free space); {seeing} of {} views see it",
        views.len()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn views(areas: &[u64]) -> Vec<ViewMeta> {
        let k = n2p_scene::Intrinsics { fx: 30.0, fy: 30.0, cx: 16.0, cy: 16.0, width: 32, height: 32, distortion: Default::default() };
        let camera = n2p_scene::Camera::look_at(k, glam::DVec3::new(0.0, 0.0, 2.0), glam::DVec3::ZERO);
        areas
            .iter()
            .enumerate()
            .map(|(i, &a)| ViewMeta { name: format!("images/{i}.png"), camera, mask: MaskSource::Region, mask_area: a, depth: None })
            .collect()
    }

    #[test]
    fn a_view_that_misses_the_region_is_dropped_with_a_note_and_too_few_fail() {
        assert_eq!(views_seeing_nothing(&views(&[10, 20, 30, 40]), "here", "h").expect("fine"), None);
        let note = views_seeing_nothing(&views(&[0, 20, 30, 40, 50, 60, 70, 80]), "in the field's depth", "h").expect("one dropped");
        assert_eq!(
            note.as_deref(),
            Some(
                "view 0 (images/0.png) sees nothing of the object's region in the field's depth: dropped from the object (no points; their depth only carves free space); 7 of 8 views see it"
            )
        );
        let e = views_seeing_nothing(&views(&[0, 0, 0, 0, 0, 0, 40, 50]), "in the field's depth", "train longer").expect_err("too few");
        assert!(e.to_string().contains("view 0 (images/0.png) and 5 others see nothing"), "{e}");
        assert!(e.to_string().contains("2 of 8 views see it, and at least 3 must"), "{e}");
    }
}
