//! `fuse_clip`: CLIP patch features fused into the source point cloud, and the canonical view's
//! global embedding.

use crate::files::failed;

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::ModelManifest;
use crate::artifacts::{DepthMaps, Features, Space, point_cloud_from_artifact};
use crate::clip_model::{OrtParams, load, provider_param};
use crate::model_files::runtime_error;
use n2p_clip::fuse::{Accumulator, FuseParams, PatchEncoder, fuse_view, visible};
use n2p_clip::preprocess::preprocess;
use n2p_clip::runtime::ClipModel;
use n2p_scene::Scene;

/// The CLIP image tower as fusion's patch encoder.
pub struct ImageTower<'a>(pub &'a ClipModel);

impl PatchEncoder for ImageTower<'_> {
    fn dim(&self) -> usize {
        self.0.dim
    }
    fn encode(&self, pixels: &[f32], n: usize) -> Result<Vec<f32>, String> {
        self.0.encode_images(pixels, n).map_err(|e| e.to_string())
    }
}

kind_params! {
    pub struct Params {
        /// patch side P in pixels
        patch: i64 = (ParamType::Int { min: Some(2), max: Some(1024) }, Some(Value::Int(56))),
        /// occlusion tolerance in field units (divided by the scene scale; the reference code multiplies)
        occ_thr_ns: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.01))),
        /// patches per image-tower call
        batch: i64 = (ParamType::Int { min: Some(1), max: Some(4096) }, Some(Value::Int(32))),
        /// encode one patch per pixel and share it among the points projecting there
        dedup: bool = (ParamType::Bool, Some(Value::Bool(false))),
    }
    include { ort: OrtParams }
}

pub struct FuseClip {
    schema: NodeSchema,
}

impl FuseClip {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "fuse_clip",
            1,
            "A CLIP feature per source point: the mean embedding of the P x P patches around its projection in every view that sees it whole and unoccluded (dist <= depth + occ_thr), L2-normalised; points no view sees are dropped. Also embeds the canonical view whole (the `uniform` ablation's global feature).",
        )
        .params::<Params>()
        .input("model", types::CLIP_MODEL, "the CLIP model")
        .input("scene", types::SCENE, "the views")
        .input("points", types::POINT_CLOUD, "source points")
        .input("depths", types::DEPTH_MAPS, "per-view distance maps for the occlusion test")
        .output("features", types::FEATURES, "per seen point: its position (world) and feature")
        .output("global", types::FEATURES, "the canonical view's whole-image feature (one row)");
        Self { schema }
    }
}

impl Default for FuseClip {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for FuseClip {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let manifest = ModelManifest::from_artifact(ctx.input("model")?)?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let (cloud, space) = point_cloud_from_artifact(ctx.input("points")?)?;
        let depths = DepthMaps::from_artifact(ctx.input("depths")?)?;
        let tr = scene.header.transform;
        let points: Vec<[f32; 3]> = match space {
            Space::World => cloud.positions.clone(),
            Space::Field => tr.points_to_world(&cloud.positions),
        };
        if depths.distance.len() != scene.len() {
            return Err(NodeError::failed(format!("{} depth maps for {} views", depths.distance.len(), scene.len())));
        }
        let typed: Params = ctx.typed()?;
        let (p, t) = provider_param(&typed.ort);
        let model = load(&manifest, p, t)?;
        let params = FuseParams {
            patch: typed.patch as u32,
            occlusion: tr.length_to_world(typed.occ_thr_ns),
            batch: typed.batch.max(1) as usize,
            dedup: typed.dedup,
        };
        let cams = scene.cameras();
        let mut acc = Accumulator::new(points.len(), model.dim);
        let mut patches = 0usize;
        let cancelled = || ctx.check_cancelled().is_err();
        for (i, cam) in cams.iter().enumerate() {
            ctx.check_cancelled()?;
            let seen = visible(&points, cam, &depths.distance[i], depths.sizes[i], &params);
            if !seen.is_empty() {
                let img = image::DynamicImage::ImageRgba8(scene.image(i).map_err(failed)?).to_rgb8();
                patches += fuse_view(&img, &seen, &ImageTower(&model), &params, &mut acc, &cancelled).map_err(|e| {
                    if e == "cancelled" {
                        NodeError::Cancelled
                    } else {
                        NodeError::failed(format!("view {}: {e}", scene.header.views[i].name))
                    }
                })?;
            }
            ctx.progress(i as u64 + 1, cams.len() as u64, &format!("{patches} patches"));
        }
        let (keep, vectors) = acc.finish();
        if keep.is_empty() {
            return Err(NodeError::failed_with_help(
                format!("none of the {} source points is seen whole and unoccluded by any view", points.len()),
                "check that the points and depth maps belong to this scene, or lower `patch` / raise `occ_thr_ns`",
            ));
        }
        ctx.note(format!(
            "{patches} patches from {} views; {} of {} points seen by no view were dropped",
            cams.len(),
            points.len() - keep.len(),
            points.len()
        ));
        let features = Features {
            model: manifest.feature_model(),
            dim: model.dim,
            vectors,
            positions: Some((keep.iter().map(|&i| points[i]).collect(), Space::World)),
            names: None,
        };
        let view = scene.header.canonical_view().ok_or_else(|| NodeError::failed("the scene has no views"))?;
        let whole = image::DynamicImage::ImageRgba8(scene.image(view).map_err(failed)?).to_rgb8();
        let global = Features {
            model: manifest.feature_model(),
            dim: model.dim,
            vectors: model.encode_images(&preprocess(&whole), 1).map_err(runtime_error)?,
            positions: None,
            names: None,
        };
        Ok(Outputs::from([("features".to_string(), features.to_bytes()?), ("global".to_string(), global.to_bytes()?)]))
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::sync::atomic::AtomicBool;

    use super::*;
    use crate::test_support::{Quiet, artifact, defaults, test_model};

    #[test]
    fn fuse_clip_features_every_seen_point_and_the_canonical_view() {
        let dir = tempfile::tempdir().expect("tmp");
        n2p_scene::testing::small_scene("table.ron", dir.path(), 4, 96).expect("synthetic scene");
        let scene = n2p_scene::nerfstudio::load(dir.path(), &Default::default()).expect("loads");
        let scene_art = artifact(types::SCENE, scene.to_bytes().expect("bytes"));
        let cancel = AtomicBool::new(false);
        let dp = crate::depth_points::DepthPoints::new();
        let inputs = BTreeMap::from([("scene".to_string(), vec![scene_art.clone()])]);
        let out = dp.run(&NodeContext::new("d", &defaults(&dp), &inputs, &cancel, &Quiet)).expect("depth points");
        let points = artifact(types::POINT_CLOUD, out["points"].clone());
        let depths = artifact(types::DEPTH_MAPS, out["depths"].clone());
        let (cloud, _) = point_cloud_from_artifact(&points).expect("cloud");
        let model = artifact(types::CLIP_MODEL, serde_json::to_vec(&test_model()).expect("json"));
        let node = FuseClip::new();
        let mut params = defaults(&node);
        params.insert("patch".into(), Value::Int(16));
        params.insert("batch".into(), Value::Int(7));
        let inputs = BTreeMap::from([
            ("model".to_string(), vec![model]),
            ("scene".to_string(), vec![scene_art]),
            ("points".to_string(), vec![points]),
            ("depths".to_string(), vec![depths]),
        ]);
        let ctx = NodeContext::new("f", &params, &inputs, &cancel, &Quiet);
        let out = node.run(&ctx).expect("fuses");
        let f = Features::from_artifact(&artifact(types::FEATURES, out["features"].clone())).expect("features");
        let (pos, space) = f.positions.as_ref().expect("positions");
        assert_eq!(*space, Space::World);
        assert!(f.count() > cloud.len() / 2 && f.count() <= cloud.len(), "{} of {}", f.count(), cloud.len());
        assert!(pos.iter().all(|p| cloud.positions.contains(p)));
        assert!((0..f.count()).all(|i| (f.row(i).iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-4));
        let g = Features::from_artifact(&artifact(types::FEATURES, out["global"].clone())).expect("global");
        assert_eq!((g.count(), g.dim), (1, 32));
        assert!(ctx.take_notes().iter().any(|n| n.contains("patches from 4 views")));
    }
}
