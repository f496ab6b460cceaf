//! `nerf_train`: a radiance field from a scene's views, on the GPU where one exists, else the CPU.

use crate::files::failed;
use rayon::prelude::*;

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Resource, Value, kind_params};

use crate::nerf_device::BackendParams;
use std::collections::BTreeMap;

use crate::artifacts::radiance_field;
use crate::params::{float, int};
use n2p_nerf::net::FieldConfig;
use n2p_nerf::train::{BackgroundMode, TrainConfig, View, train};
use n2p_scene::{MaskSource, Scene};

/// Training views from a scene: straight RGBA, alpha from the mask.
pub fn training_views(scene: &Scene) -> Result<Vec<View>, NodeError> {
    (0..scene.len())
        .into_par_iter()
        .map(|i| {
            let v = &scene.header.views[i];
            let img =
                n2p_scene::decode::image(&scene.images[i]).map_err(|e| NodeError::caused_by(format!("decoding {}", v.name), e))?.to_rgba8();
            let mask = scene.mask(i).map_err(failed)?;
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

/// `auto`: the learned background above the ground exactly when some view has no mask to train
/// transparency on.
fn background_mode(param: &str, scene: &Scene) -> BackgroundMode {
    match param {
        "learned" => BackgroundMode::Learned,
        "learned_above_ground" => BackgroundMode::LearnedAboveGround,
        "random" => BackgroundMode::Random,
        _ if scene.header.views.iter().any(|v| v.mask == MaskSource::None) => BackgroundMode::LearnedAboveGround,
        _ => BackgroundMode::Random,
    }
}

kind_params! {
    pub struct Params {
        /// training iterations (the reference: 20 000)
        steps: i64 = (ParamType::int_at_least(1), int(TrainConfig::default().steps as i64)),
        /// rays per iteration
        rays_per_step: i64 = (ParamType::int_at_least(1), int(TrainConfig::default().rays_per_step as i64)),
        /// Adam learning rate
        lr: f64 = (ParamType::Float { min: Some(0.0), max: None }, float(TrainConfig::default().lr as f64)),
        /// initialisation and ray sampling seed
        seed: i64 = (ParamType::int_at_least(0), int(0)),
        /// near plane, field units
        near: f64 = (ParamType::Float { min: Some(0.0), max: None }, float(TrainConfig::default().near as f64)),
        /// far plane, field units
        far: f64 = (ParamType::Float { min: Some(0.0), max: None }, float(TrainConfig::default().far as f64)),
        /// marching steps across the box diagonal
        samples_per_diagonal: i64 = (ParamType::int_at_least(8), int(TrainConfig::default().samples_per_diagonal as i64)),
        /// stop early when the training PSNR reaches this (0: never)
        target_psnr: f64 = (ParamType::Float { min: Some(0.0), max: None }, float(0.0)),
        /// hash-grid levels
        levels: i64 = (ParamType::int_at_least(1), int(FieldConfig::default().levels as i64)),
        /// features per level
        features: i64 = (ParamType::Int { min: Some(1), max: Some(8) }, int(FieldConfig::default().features as i64)),
        /// log2 of the hash-table size per level
        log2_table: i64 = (ParamType::Int { min: Some(8), max: Some(24) }, int(FieldConfig::default().log2_table as i64)),
        /// coarsest grid resolution
        base_res: i64 = (ParamType::int_at_least(2), int(FieldConfig::default().base_res as i64)),
        /// finest grid resolution
        max_res: i64 = (ParamType::int_at_least(2), int(FieldConfig::default().max_res as i64)),
        /// MLP width
        hidden: i64 = (ParamType::int_at_least(4), int(FieldConfig::default().hidden as i64)),
        /// occupancy grid resolution
        occupancy_res: i64 = (ParamType::int_at_least(8), int(TrainConfig::default().occupancy_res as i64)),
        /// what views without masks see beyond the field's box: `learned`, an environment map trained with the field (CPU backend) behind every ray; `learned_above_ground`, the map behind the rays that leave the box through its sides or top, random colours behind those that leave through its bottom (they crossed the floor, which must be geometry: with the map there, an object the floor's colour is left empty); `random`, random colours, so the field paints the surroundings inside its box; `auto`: `learned_above_ground` when some view has no mask
        background: String = (ParamType::Choice { options: vec!["auto".into(), "random".into(), "learned".into(), "learned_above_ground".into()] }, Some(Value::Str("auto".into()))),
    }
    include { device: BackendParams }
}

pub struct NerfTrain {
    schema: NodeSchema,
}

impl NerfTrain {
    pub fn new() -> Self {
        let schema = NodeSchema::new("nerf_train", 4, "Trains an Instant-NGP / nerfacto-style radiance field (hash grid, density and colour MLPs, occupancy grid, random backgrounds for masked views and a learned one for the others, Adam) on a scene's views.")
            .params::<Params>()
            .input("scene", types::SCENE, "posed views with masks")
            .output("field", types::RADIANCE_FIELD, "weights, encoding, occupancy grid, the world-to-field transform, training cameras")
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

    /// `gpu` for `backend: gpu`, and for `auto` where a hardware adapter is found; so
    /// `--gpu-slots` decides how many fields train at once on the GPU, and CPU training takes a
    /// CPU slot.
    fn resource(&self, params: &BTreeMap<String, Value>) -> Resource {
        crate::nerf_device::resource(params)
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let scene = Scene::from_artifact(ctx.input("scene")?)?;
        let views = training_views(&scene)?;
        let p: Params = ctx.typed()?;
        let n = |v: i64| v.max(0) as usize;
        let field_cfg = FieldConfig {
            levels: n(p.levels),
            features: n(p.features),
            log2_table: p.log2_table as u32,
            base_res: p.base_res as u32,
            max_res: p.max_res as u32,
            hidden: n(p.hidden),
            geo_features: FieldConfig::default().geo_features,
        };
        if field_cfg.max_res < field_cfg.base_res {
            return Err(NodeError::failed(format!("max_res {} is below base_res {}", field_cfg.max_res, field_cfg.base_res)));
        }
        let target = p.target_psnr as f32;
        let cfg = TrainConfig {
            steps: n(p.steps),
            rays_per_step: n(p.rays_per_step),
            lr: p.lr as f32,
            seed: p.seed.max(0) as u64,
            near: p.near as f32,
            far: p.far as f32,
            samples_per_diagonal: n(p.samples_per_diagonal),
            max_samples: n(p.samples_per_diagonal),
            occupancy_res: n(p.occupancy_res),
            target_psnr: (target > 0.0).then_some(target),
            background: background_mode(&p.background, &scene),
            ..TrainConfig::default()
        };
        let steps = cfg.steps as u64;
        let mut cancelled = false;
        let mut on_step = |s: &n2p_nerf::train::StepStats| {
            if ctx.check_cancelled().is_err() {
                cancelled = true;
                return false;
            }
            ctx.progress(s.step as u64 + 1, steps, &format!("loss {:.5} PSNR {:.2} dB", s.loss, s.psnr));
            true
        };
        let gpu = crate::nerf_device::choose(ctx, &p.device, "training")?;
        let mut on_gpu = None;
        if let Some(g) = &gpu {
            match n2p_nerf::gpu::train_gpu(g, &views, scene.header.transform, &field_cfg, &cfg, &mut on_step) {
                Ok((f, h)) => on_gpu = Some((f, h, format!("gpu ({})", g.info.name))),
                Err(e) => crate::nerf_device::unsupported(ctx, &p.device, "training", g, e)?,
            }
        }
        let (field, history, backend) = match on_gpu {
            Some(trained) => trained,
            None => {
                let (f, h) = train(&views, scene.header.transform, &field_cfg, &cfg, &mut on_step);
                (f, h, "cpu".to_string())
            }
        };
        if cancelled {
            return Err(NodeError::Cancelled);
        }
        let last = history.last().map_or(0.0, |s| s.psnr);
        ctx.note(format!("trained on the {backend} backend: {} steps, final training PSNR {last:.2} dB", history.len()));
        let bytes = radiance_field::to_bytes(&field, &backend, history.len(), last, scene.cameras())?;
        Ok(Outputs::from([("field".to_string(), bytes)]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The resource class follows the backend, so `--gpu-slots` gates GPU training.
    #[test]
    fn the_resource_class_follows_the_backend() {
        let kind = NerfTrain::new();
        let with = |b: &str| BTreeMap::from([("backend".to_string(), Value::Str(b.into()))]);
        assert_eq!(kind.resource(&with("gpu")), Resource::Gpu);
        assert_eq!(kind.resource(&with("cpu")), Resource::Cpu);
        let auto = kind.resource(&with("auto"));
        let want = if n2p_nerf_gpu::hardware_adapter().is_ok() { Resource::Gpu } else { Resource::Cpu };
        assert_eq!(auto, want);
    }
}
