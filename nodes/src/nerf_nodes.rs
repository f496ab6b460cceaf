//! `nerf_train`, `render_depth` and `depth_extract`: the NeRF path from a scene to depth maps
//! and the source point cloud.

use glam::{DMat3, DVec2, DVec3};
use rayon::prelude::*;

use n2p_engine::registry::{NodeContext, Outputs};
use n2p_engine::{ArtifactType, NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::{DepthMaps, Space, point_cloud_to_bytes};
use crate::geometry::{PointCloud, statistical_outlier_removal, voxel_downsample};
use crate::nerf::artifact;
use crate::nerf::net::{FieldConfig, Rng, SampleCache};
use crate::nerf::train::{Field, TrainConfig, View, field_ray, render_view, train};
use crate::scene::{Camera, MaskSource, Scene};

fn int(v: i64) -> Option<Value> {
    Some(Value::Int(v))
}

fn float(v: f64) -> Option<Value> {
    Some(Value::Float(v))
}

/// Training views from a scene: straight RGBA, alpha from the mask.
pub fn training_views(scene: &Scene) -> Result<Vec<View>, NodeError> {
    (0..scene.len())
        .into_par_iter()
        .map(|i| {
            let v = &scene.header.views[i];
            let img =
                image::load_from_memory(&scene.images[i]).map_err(|e| NodeError::failed(format!("decoding {}: {e}", v.name)))?.to_rgba8();
            let mask = scene.mask(i)?;
            let rgba = img
                .pixels()
                .zip(mask.pixels())
                .map(|(p, m)| {
                    let a = if m.0[0] == 0 {
                        0.0
                    } else if v.mask == MaskSource::Alpha {
                        p.0[3] as f32 / 255.0
                    } else {
                        1.0
                    };
                    [p.0[0] as f32 / 255.0, p.0[1] as f32 / 255.0, p.0[2] as f32 / 255.0, a]
                })
                .collect();
            Ok(View { camera: v.camera, rgba })
        })
        .collect()
}

pub struct NerfTrain {
    schema: NodeSchema,
}

impl NerfTrain {
    pub fn new() -> Self {
        let d = FieldConfig::default();
        let t = TrainConfig::default();
        let schema = NodeSchema::new("nerf_train", 1, "Trains an Instant-NGP / nerfacto-style radiance field (hash grid, density and colour MLPs, occupancy grid, random backgrounds, Adam) on a scene's views.")
            .param("backend", ParamType::Choice { options: vec!["auto".into(), "cpu".into(), "gpu".into()] }, Some(Value::Str("auto".into())), "`auto`: wgpu on a hardware GPU adapter if there is one, else the CPU backend; `gpu`: wgpu on any adapter, software ones (lavapipe) included; `cpu`: the CPU backend")
            .param("steps", ParamType::int_at_least(1), int(t.steps as i64), "training iterations (the reference: 20 000)")
            .param("rays_per_step", ParamType::int_at_least(1), int(t.rays_per_step as i64), "rays per iteration")
            .param("lr", ParamType::Float { min: Some(0.0), max: None }, float(t.lr as f64), "Adam learning rate")
            .param("seed", ParamType::int_at_least(0), int(0), "initialisation and ray sampling seed")
            .param("near", ParamType::Float { min: Some(0.0), max: None }, float(t.near as f64), "near plane, field units")
            .param("far", ParamType::Float { min: Some(0.0), max: None }, float(t.far as f64), "far plane, field units")
            .param("samples_per_diagonal", ParamType::int_at_least(8), int(t.samples_per_diagonal as i64), "marching steps across the box diagonal")
            .param("target_psnr", ParamType::Float { min: Some(0.0), max: None }, float(0.0), "stop early when the training PSNR reaches this (0: never)")
            .param("levels", ParamType::int_at_least(1), int(d.levels as i64), "hash-grid levels")
            .param("features", ParamType::Int { min: Some(1), max: Some(8) }, int(d.features as i64), "features per level")
            .param("log2_table", ParamType::Int { min: Some(8), max: Some(24) }, int(d.log2_table as i64), "log2 of the hash-table size per level")
            .param("base_res", ParamType::int_at_least(2), int(d.base_res as i64), "coarsest grid resolution")
            .param("max_res", ParamType::int_at_least(2), int(d.max_res as i64), "finest grid resolution")
            .param("hidden", ParamType::int_at_least(4), int(d.hidden as i64), "MLP width")
            .param("occupancy_res", ParamType::int_at_least(8), int(t.occupancy_res as i64), "occupancy grid resolution")
            .input("scene", ArtifactType::SCENE, "posed views with masks")
            .output("field", ArtifactType::RADIANCE_FIELD, "weights, encoding, occupancy grid, the world-to-field transform, training cameras")
            // GPU gradient sums use atomics, so a GPU-trained field is not bit-reproducible; the
            // first result is kept. (The CPU backend is deterministic for a seed.)
            .determinism(n2p_engine::Determinism::Recorded);
        Self { schema }
    }
}

impl Default for NerfTrain {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for NerfTrain {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let views = training_views(&scene)?;
        let p = |n: &str| ctx.i64_param(n).map(|v| v as usize);
        let field_cfg = FieldConfig {
            levels: p("levels")?,
            features: p("features")?,
            log2_table: ctx.i64_param("log2_table")? as u32,
            base_res: ctx.i64_param("base_res")? as u32,
            max_res: ctx.i64_param("max_res")? as u32,
            hidden: p("hidden")?,
            geo_features: FieldConfig::default().geo_features,
        };
        if field_cfg.max_res < field_cfg.base_res {
            return Err(NodeError::failed(format!("max_res {} is below base_res {}", field_cfg.max_res, field_cfg.base_res)));
        }
        let target = ctx.f64_param("target_psnr")? as f32;
        let cfg = TrainConfig {
            steps: p("steps")?,
            rays_per_step: p("rays_per_step")?,
            lr: ctx.f64_param("lr")? as f32,
            seed: ctx.i64_param("seed")? as u64,
            near: ctx.f64_param("near")? as f32,
            far: ctx.f64_param("far")? as f32,
            samples_per_diagonal: p("samples_per_diagonal")?,
            max_samples: p("samples_per_diagonal")?,
            occupancy_res: p("occupancy_res")?,
            target_psnr: (target > 0.0).then_some(target),
            ..TrainConfig::default()
        };
        let steps = cfg.steps as u64;
        let mut cancelled = false;
        let on_step = |s: &crate::nerf::train::StepStats| {
            if ctx.check_cancelled().is_err() {
                cancelled = true;
                return false;
            }
            ctx.progress(s.step as u64 + 1, steps, &format!("loss {:.5} PSNR {:.2} dB", s.loss, s.psnr));
            true
        };
        let choice = ctx.str_param("backend")?;
        let gpu = match choice {
            "cpu" => None,
            "gpu" => Some(n2p_gpu::Gpu::new(true).map_err(|e| NodeError::failed_with_help(e.to_string(), "use backend `cpu` or `auto`"))?),
            _ => n2p_gpu::Gpu::new(false).ok(),
        };
        let (field, history, backend) = match &gpu {
            Some(g) => {
                let (f, h) = crate::nerf::gpu::train_gpu(g, &views, scene.header.transform, &field_cfg, &cfg, on_step)
                    .map_err(|e| NodeError::failed(format!("GPU training on `{}`: {e}", g.info.name)))?;
                (f, h, format!("gpu ({})", g.info.name))
            }
            None => {
                let (f, h) = train(&views, scene.header.transform, &field_cfg, &cfg, on_step);
                (f, h, "cpu".to_string())
            }
        };
        if cancelled {
            return Err(NodeError::Cancelled);
        }
        let last = history.last().map_or(0.0, |s| s.psnr);
        ctx.note(format!("trained on the {backend} backend: {} steps, final training PSNR {last:.2} dB", history.len()));
        let bytes = artifact::to_bytes(&field, &backend, history.len(), last, scene.cameras())?;
        Ok(Outputs::from([("field".to_string(), bytes)]))
    }
}

pub struct RenderDepth {
    schema: NodeSchema,
}

impl RenderDepth {
    pub fn new() -> Self {
        let schema = NodeSchema::new("render_depth", 1, "Per-view median depth (first sample where the cumulative weight reaches 0.5; Euclidean distance from the camera centre, world units) and accumulated opacity.")
            .input("field", ArtifactType::RADIANCE_FIELD, "a trained field")
            .input("scene", ArtifactType::SCENE, "the views to render")
            .output("depths", ArtifactType::DEPTH_MAPS, "distance (0 where opacity < 0.5) and opacity per view");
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
        let (field, _) = artifact::from_artifact(ctx.input("field")?)?;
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

pub struct DepthExtract {
    schema: NodeSchema,
}

impl DepthExtract {
    pub fn new() -> Self {
        let schema = NodeSchema::new("depth_extract", 1, "The source point cloud: N rays from the training views, kept where opacity > 0.5, at their median depth; cropped, outliers removed, voxel down-sampled.")
            .param("rays", ParamType::int_at_least(1), int(100_000), "rays sampled from the training views (the reference: 100 000)")
            .param("seed", ParamType::int_at_least(0), int(0), "which rays")
            .param("opacity", ParamType::Float { min: Some(0.0), max: Some(1.0) }, float(0.5), "keep rays whose accumulated opacity exceeds this")
            .param("crop_ns", ParamType::Float { min: Some(0.0), max: None }, float(0.5), "keep points within this of the crop centre in field units (0: no crop; the reference: 0.5)")
            .param("crop_center", ParamType::Choice { options: vec!["look_at".into(), "origin".into()] }, Some(Value::Str("look_at".into())), "`origin`: the reference's [-c, c]^3; `look_at`: centred where the cameras' optical axes meet (right for hemisphere captures too)")
            .param("outlier_neighbors", ParamType::int_at_least(1), int(20), "statistical outlier removal: neighbours")
            .param("outlier_std_ratio", ParamType::Float { min: Some(0.0), max: None }, float(10.0), "statistical outlier removal: std ratio")
            .param("voxel_ns", ParamType::Float { min: Some(0.0), max: None }, float(0.01), "voxel down-sampling cell, field units")
            .input("field", ArtifactType::RADIANCE_FIELD, "a trained field")
            .input("scene", ArtifactType::SCENE, "the training views")
            .output("points", ArtifactType::POINT_CLOUD, "source points with rendered colours (world space)");
        Self { schema }
    }
}

impl Default for DepthExtract {
    fn default() -> Self {
        Self::new()
    }
}

/// The field-space point closest (least squares) to every camera's optical axis.
pub fn look_at_point(field: &Field, cameras: &[Camera]) -> DVec3 {
    let mut a = DMat3::ZERO;
    let mut b = DVec3::ZERO;
    for c in cameras {
        let (o, d) = field_ray(&field.transform, c, DVec2::new(c.intrinsics.cx, c.intrinsics.cy));
        let (o, d) = (DVec3::new(o[0] as f64, o[1] as f64, o[2] as f64), DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64));
        let m = DMat3::IDENTITY - DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        a += m;
        b += m * o;
    }
    if a.determinant().abs() < 1e-9 { DVec3::ZERO } else { a.inverse() * b }
}

impl NodeKind for DepthExtract {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let (field, _) = artifact::from_artifact(ctx.input("field")?)?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let cams = scene.cameras();
        let n = ctx.i64_param("rays")? as usize;
        let mut rng = Rng::new(ctx.i64_param("seed")? as u64);
        let sizes: Vec<usize> = cams.iter().map(|c| (c.intrinsics.width * c.intrinsics.height) as usize).collect();
        let total: usize = sizes.iter().sum();
        let picks: Vec<(usize, usize)> = (0..n)
            .map(|_| {
                let mut k = (rng.u64() % total as u64) as usize;
                let mut v = 0;
                while k >= sizes[v] {
                    k -= sizes[v];
                    v += 1;
                }
                (v, k)
            })
            .collect();
        let threshold = ctx.f64_param("opacity")? as f32;
        ctx.progress(0, 3, "rendering rays");
        let hits: Vec<Option<([f32; 3], [u8; 3])>> = picks
            .par_iter()
            .map_init(
                || (SampleCache::new(&field.layout), Vec::new()),
                |(cache, samples), &(v, k)| {
                    let c = &cams[v];
                    let w = c.intrinsics.width as usize;
                    let (o, d) = field_ray(&field.transform, c, DVec2::new((k % w) as f64 + 0.5, (k / w) as f64 + 0.5));
                    let r = field.render_ray(o, d, [1.0; 3], cache, samples);
                    let t = r.median.filter(|_| r.opacity > threshold)?;
                    let col = [r.color[0], r.color[1], r.color[2]].map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8);
                    Some(([o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t], col))
                },
            )
            .collect();
        ctx.check_cancelled()?;
        let crop = ctx.f64_param("crop_ns")?;
        let centre = if ctx.str_param("crop_center")? == "look_at" { look_at_point(&field, &cams) } else { DVec3::ZERO };
        let mut cloud = PointCloud { positions: Vec::new(), colors: Some(Vec::new()) };
        for (p, c) in hits.into_iter().flatten() {
            let pf = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            if crop > 0.0 && (pf - centre).abs().max_element() > crop {
                continue;
            }
            let w = field.transform.field_to_world(pf);
            cloud.positions.push([w.x as f32, w.y as f32, w.z as f32]);
            if let Some(cs) = cloud.colors.as_mut() {
                cs.push(c);
            }
        }
        if cloud.is_empty() {
            return Err(NodeError::failed_with_help(
                format!("no ray of {n} reached opacity {threshold} inside the crop"),
                "train longer, or check crop_ns / crop_center (the object must lie inside the crop box)",
            ));
        }
        ctx.progress(1, 3, "removing outliers");
        let kept = statistical_outlier_removal(&cloud, ctx.i64_param("outlier_neighbors")? as usize, ctx.f64_param("outlier_std_ratio")?);
        cloud = cloud.select(&kept);
        let voxel = field.transform.length_to_world(ctx.f64_param("voxel_ns")?) as f32;
        if voxel > 0.0 {
            cloud = voxel_downsample(&cloud, voxel);
        }
        ctx.progress(3, 3, "done");
        Ok(Outputs::from([("points".to_string(), point_cloud_to_bytes(&cloud, Space::World)?)]))
    }
}
