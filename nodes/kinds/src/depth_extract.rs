//! `depth_extract`: the NeRF path's source point cloud, from rendered depth at the training poses.

use glam::{DMat3, DVec2, DVec3};
use rayon::prelude::*;

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use crate::files::failed;
use n2p_engine::{NodeContext, Outputs, kind_params};

use crate::nerf_device::BackendParams;
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::radiance_field;
use crate::artifacts::{Space, point_cloud_to_bytes};
use crate::params::{float, int};
use n2p_nerf::gpu::render_rays_gpu;
use n2p_nerf::net::Rng;
use n2p_nerf::train::{Field, field_ray, render_rays};
use n2p_nerf_gpu::GpuField;
use n2p_scene::geometry::{PointCloud, statistical_outlier_removal, voxel_downsample};
use n2p_scene::{Camera, MaskSource, Scene};

kind_params! {
    pub struct Params {
        /// rays sampled from the training views (the reference: 100 000)
        rays: i64 = (ParamType::int_at_least(1), int(100_000)),
        /// which rays
        seed: i64 = (ParamType::int_at_least(0), int(0)),
        /// `views`: any pixel (a field trained on masks is empty outside them); `masks`: only pixels inside each view's mask (a field trained on whole photos holds the floor and the room too); `auto`: `masks` for the views whose mask n2p found from the object's region, `views` for the others
        rays_from: String = (ParamType::Choice { options: vec!["auto".into(), "views".into(), "masks".into()] }, Some(Value::Str("auto".into()))),
        /// keep rays whose accumulated opacity exceeds this
        opacity: f64 = (ParamType::Float { min: Some(0.0), max: Some(1.0) }, float(0.5)),
        /// keep points within this of the crop centre in field units (0: no crop; the reference: 0.5)
        crop_ns: f64 = (ParamType::Float { min: Some(0.0), max: None }, float(0.5)),
        /// `origin`: the reference's [-c, c]^3; `look_at`: centred where the cameras' optical axes meet (right for hemisphere captures too)
        crop_center: String = (ParamType::Choice { options: vec!["look_at".into(), "origin".into()] }, Some(Value::Str("look_at".into()))),
        /// statistical outlier removal: neighbours
        outlier_neighbors: i64 = (ParamType::int_at_least(1), int(20)),
        /// statistical outlier removal: std ratio
        outlier_std_ratio: f64 = (ParamType::Float { min: Some(0.0), max: None }, float(10.0)),
        /// voxel down-sampling cell, field units
        voxel_ns: f64 = (ParamType::Float { min: Some(0.0), max: None }, float(0.01)),
    }
    include { device: BackendParams }
}

pub struct DepthExtract {
    schema: NodeSchema,
}

impl DepthExtract {
    pub fn new() -> Self {
        let schema = NodeSchema::new("depth_extract", 3, "The source point cloud: N rays from the training views (or from their masks, each through a random point of its pixel), kept where opacity > 0.5, at their median depth; cropped, outliers removed, voxel down-sampled.")
            .params::<Params>()
            .input("field", types::RADIANCE_FIELD, "a trained field")
            .input("scene", types::SCENE, "the training views")
            .output("points", types::POINT_CLOUD, "source points with rendered colours (world space)")
            // A GPU's sums differ from the CPU's in the last bits: the first result is kept.
            .determinism(n2p_engine::Determinism::Recorded);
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

    fn resource(&self, params: &std::collections::BTreeMap<String, Value>) -> n2p_engine::Resource {
        crate::nerf_device::resource(params)
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let (field, _) = radiance_field::from_artifact(ctx.input("field")?)?;
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let cams = scene.cameras();
        let p: Params = ctx.typed()?;
        let n = p.rays.max(1) as usize;
        let mut rng = Rng::new(p.seed.max(0) as u64);
        // Each view's pixels rays may start from: all of them, or those in its mask.
        let from = p.rays_from.as_str();
        let from_mask = |i: usize| match from {
            "masks" => true,
            "auto" => scene.header.views[i].mask == MaskSource::Region,
            _ => false,
        };
        let pools: Option<Vec<Vec<u32>>> = if (0..scene.len()).any(from_mask) {
            let pool = |i: usize| -> Result<Vec<u32>, NodeError> {
                if !from_mask(i) {
                    return Ok((0..cams[i].intrinsics.width * cams[i].intrinsics.height).collect());
                }
                let m = scene.mask(i).map_err(failed)?;
                Ok(m.pixels().enumerate().filter(|(_, p)| p.0[0] > 0).map(|(k, _)| k as u32).collect())
            };
            Some((0..scene.len()).map(pool).collect::<Result<_, _>>()?)
        } else {
            None
        };
        let sizes: Vec<usize> = match &pools {
            Some(p) => p.iter().map(Vec::len).collect(),
            None => cams.iter().map(|c| (c.intrinsics.width * c.intrinsics.height) as usize).collect(),
        };
        let total: usize = sizes.iter().sum();
        if total == 0 {
            return Err(NodeError::failed_with_help(
                "no view's mask holds a pixel to cast rays from",
                "check the scene's masks, or use rays_from: views",
            ));
        }
        // Rays cast from masks go through a random point of their pixel: a mask holds few
        // pixels (an object n2p found in a 64 px photo, a few hundred), so many rays share one,
        // and at its centre each would add the same point, which the outlier filter then drops
        // (a point whose neighbours all coincide with it). The whole views keep the reference's
        // pixel centres.
        let jitter = pools.is_some();
        let picks: Vec<(usize, usize, DVec2)> = (0..n)
            .map(|_| {
                let mut k = (rng.u64() % total as u64) as usize;
                let mut v = 0;
                while k >= sizes[v] {
                    k -= sizes[v];
                    v += 1;
                }
                let offset = if jitter { DVec2::new(rng.f32() as f64, rng.f32() as f64) } else { DVec2::splat(0.5) };
                (v, pools.as_ref().map_or(k, |p| p[v][k] as usize), offset)
            })
            .collect();
        let threshold = p.opacity as f32;
        ctx.progress(0, 3, "rendering rays");
        let rays: Vec<([f32; 3], [f32; 3])> = picks
            .par_iter()
            .map(|&(v, k, offset)| {
                let c = &cams[v];
                let w = c.intrinsics.width as usize;
                field_ray(&field.transform, c, DVec2::new((k % w) as f64, (k / w) as f64) + offset)
            })
            .collect();
        let gpu = crate::nerf_device::choose(ctx, &p.device, "rendering")?;
        let mut rendered = None;
        if let Some(g) = &gpu {
            match GpuField::new(g, field.layout.gpu_desc(), &field.params) {
                Ok(d) => {
                    rendered = Some(
                        render_rays_gpu(&d, &field, &rays, [1.0; 3])
                            .map_err(|e| NodeError::failed(format!("rendering on the GPU: {e}")))?,
                    )
                }
                Err(e) => crate::nerf_device::unsupported(ctx, &p.device, "rendering", g, e)?,
            }
        }
        let results = match rendered {
            Some(r) => r,
            None => render_rays(&field, &rays, [1.0; 3]),
        };
        let hits: Vec<Option<([f32; 3], [u8; 3])>> = results
            .iter()
            .zip(&rays)
            .map(|(r, (o, d))| {
                let t = r.median.filter(|_| r.opacity > threshold)?;
                let col = [r.color[0], r.color[1], r.color[2]].map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8);
                Some(([o[0] + d[0] * t, o[1] + d[1] * t, o[2] + d[2] * t], col))
            })
            .collect();
        ctx.check_cancelled()?;
        let crop = p.crop_ns;
        let centre = if p.crop_center == "look_at" { look_at_point(&field, &cams) } else { DVec3::ZERO };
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
        let kept = statistical_outlier_removal(&cloud, p.outlier_neighbors.max(1) as usize, p.outlier_std_ratio);
        cloud = cloud.select(&kept);
        let voxel = field.transform.length_to_world(p.voxel_ns) as f32;
        if voxel > 0.0 {
            cloud = voxel_downsample(&cloud, voxel);
        }
        ctx.progress(3, 3, "done");
        Ok(Outputs::from([("points".to_string(), point_cloud_to_bytes(&cloud, Space::World)?)]))
    }
}
