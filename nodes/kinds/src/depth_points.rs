//! `depth_points`: the source point cloud and per-view depth maps from a scene's own depth maps
//! (phone LiDAR, rendered data), so a pipeline can skip NeRF training. Produces the same artifact
//! types as the NeRF path.

use crate::files::failed;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::{DepthMaps, Space, point_cloud_to_bytes};
use n2p_scene::Scene;
use n2p_scene::geometry::{PointCloud, statistical_outlier_removal, voxel_downsample};

kind_params! {
    pub struct Params {
        /// object pixels sampled across all views (the reference samples 100 000 rays)
        samples: i64 = (ParamType::int_at_least(1), Some(Value::Int(100_000))),
        /// which pixels are sampled
        seed: i64 = (ParamType::int_at_least(0), Some(Value::Int(0))),
        /// keep points in [-c, c]^3 of field space; 0 keeps all (the NeRF path crops at 0.5)
        crop_ns: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0))),
        /// statistical outlier removal: neighbours
        outlier_neighbors: i64 = (ParamType::int_at_least(1), Some(Value::Int(20))),
        /// statistical outlier removal: std ratio
        outlier_std_ratio: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(10.0))),
        /// voxel down-sampling cell in field units (0: none)
        voxel_ns: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.01))),
    }
}

pub struct DepthPoints {
    schema: NodeSchema,
}

impl DepthPoints {
    pub fn new() -> Self {
        let schema =
            NodeSchema::new("depth_points", 1, "Source point cloud and per-view depth maps from the scene's depth maps (no NeRF).")
                .params::<Params>()
                .input("scene", types::SCENE, "a scene with depth maps")
                .output("points", types::POINT_CLOUD, "source points with colours (world space)")
                .output("depths", types::DEPTH_MAPS, "per-view distance from the camera centre (world units)");
        Self { schema }
    }
}

impl Default for DepthPoints {
    fn default() -> Self {
        Self::new()
    }
}

/// One view's distance map, size, and object pixels as (world point, colour).
type ViewSamples = (Vec<f32>, (u32, u32), Vec<([f32; 3], [u8; 3])>);

/// Deterministic pixel sampling: a 64-bit LCG.
fn lcg(state: &mut u64) -> u64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    *state >> 16
}

impl NodeKind for DepthPoints {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        if scene.header.views.iter().all(|v| v.depth.is_none()) {
            return Err(NodeError::failed_with_help(
                format!("scene `{}` has no depth maps", scene.header.name),
                "add depth_file_path to its frames, or build the point cloud with the NeRF path",
            ));
        }
        let n = scene.len();
        // Per view: distance map, and candidate object pixels with their world points and colours.
        let per_view: Vec<Result<ViewSamples, NodeError>> = (0..n)
            .into_par_iter()
            .map(|i| {
                ctx.check_cancelled()?;
                let cam = scene.header.views[i].camera;
                let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
                let Some(z) = scene.depth(i).map_err(failed)? else {
                    return Ok((vec![0.0; (w * h) as usize], (w, h), Vec::new()));
                };
                let mask = scene.mask(i).map_err(failed)?;
                let image = scene.image(i).map_err(failed)?;
                let mut dist = vec![0.0f32; (w * h) as usize];
                let mut pts = Vec::new();
                for y in 0..h {
                    for x in 0..w {
                        let k = (y * w + x) as usize;
                        if z[k] <= 0.0 {
                            continue;
                        }
                        let dir_cv = cam.intrinsics.unproject_cv(DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                        dist[k] = (z[k] as f64 * dir_cv.length()) as f32;
                        if mask.get_pixel(x, y).0[0] > 0 {
                            let (o, d) = cam.ray(DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                            let p: DVec3 = o + d * dist[k] as f64;
                            let c = image.get_pixel(x, y).0;
                            pts.push(([p.x as f32, p.y as f32, p.z as f32], [c[0], c[1], c[2]]));
                        }
                    }
                }
                Ok((dist, (w, h), pts))
            })
            .collect();
        let mut distance = Vec::with_capacity(n);
        let mut sizes = Vec::with_capacity(n);
        let mut candidates = Vec::new();
        for r in per_view {
            let (d, s, p) = r?;
            distance.push(d);
            sizes.push(s);
            candidates.extend(p);
        }
        if candidates.is_empty() {
            return Err(NodeError::failed("no object pixel has a depth value: the masks and depth maps do not overlap"));
        }
        ctx.progress(1, 3, "sampling");
        let samples = p.samples as usize;
        let mut state = p.seed as u64 ^ 0x5DEE_CE66;
        let chosen: Vec<([f32; 3], [u8; 3])> = if candidates.len() <= samples {
            candidates
        } else {
            // Partial Fisher-Yates: `samples` distinct pixels.
            for k in 0..samples {
                let j = k + (lcg(&mut state) as usize) % (candidates.len() - k);
                candidates.swap(k, j);
            }
            candidates.truncate(samples);
            candidates
        };
        let mut cloud = PointCloud { positions: chosen.iter().map(|c| c.0).collect(), colors: Some(chosen.iter().map(|c| c.1).collect()) };
        let t = scene.header.transform;
        let crop_ns = p.crop_ns;
        if crop_ns > 0.0 {
            let inside: Vec<usize> = (0..cloud.len())
                .filter(|&i| {
                    let p = cloud.positions[i];
                    let f = t.world_to_field(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                    f.abs().max_element() <= crop_ns
                })
                .collect();
            cloud = cloud.select(&inside);
        }
        ctx.check_cancelled()?;
        ctx.progress(2, 3, "removing outliers");
        let kept = statistical_outlier_removal(&cloud, p.outlier_neighbors as usize, p.outlier_std_ratio);
        cloud = cloud.select(&kept);
        let voxel = t.length_to_world(p.voxel_ns) as f32;
        if voxel > 0.0 {
            cloud = voxel_downsample(&cloud, voxel);
        }
        if cloud.is_empty() {
            return Err(NodeError::failed("no points are left after cropping and outlier removal"));
        }
        ctx.progress(3, 3, "done");
        let depths = DepthMaps { sizes, distance, opacity: None };
        Ok(Outputs::from([("points".to_string(), point_cloud_to_bytes(&cloud, Space::World)?), ("depths".to_string(), depths.to_bytes()?)]))
    }
}

#[cfg(test)]
mod tests {
    use n2p_engine::Value;

    use super::*;
    use crate::artifacts::point_cloud_from_artifact;
    use crate::test_support::{artifact, run};
    use n2p_scene::geometry::Knn;

    #[test]
    fn points_from_depth_lie_on_the_true_surface() {
        let d = tempfile::tempdir().expect("tmp");
        let gt = n2p_scene::testing::scene_with_points("mug.ron", d.path(), 12, 128, 50_000).expect("synthetic scene");
        let scene = n2p_scene::nerfstudio::load(d.path(), &Default::default()).expect("loads");
        let bytes = scene.to_bytes().expect("bytes");
        let out = run(&DepthPoints::new(), &[("samples", Value::Int(20_000))], vec![("scene", artifact(types::SCENE, bytes.clone()))])
            .expect("runs");
        let pts_art = artifact(types::POINT_CLOUD, out["points"].clone());
        let (cloud, space) = point_cloud_from_artifact(&pts_art).expect("decodes");
        assert_eq!(space, Space::World);
        assert!(cloud.len() > 500, "{} points", cloud.len());
        let truth: Vec<[f32; 3]> = gt.points.iter().map(|p| p.position.map(|c| c as f32)).collect();
        let knn = Knn::new(&truth);
        let mut dists: Vec<f32> = cloud.positions.iter().map(|p| knn.nearest_one(p).expect("nn").1).collect();
        dists.sort_by(f32::total_cmp);
        let median = dists[dists.len() / 2];
        assert!(median < 0.002, "median distance to the true surface {median} m");
        let depths = DepthMaps::from_artifact(&artifact(types::DEPTH_MAPS, out["depths"].clone())).expect("depths");
        assert_eq!(depths.distance.len(), 12);
        // Same input, same output: the node is pure.
        let again =
            run(&DepthPoints::new(), &[("samples", Value::Int(20_000))], vec![("scene", artifact(types::SCENE, bytes))]).expect("runs");
        assert_eq!(again, out);
    }
}
