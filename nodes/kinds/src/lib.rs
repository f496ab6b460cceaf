//! The built-in node kinds of n2p, one module per kind named after its kind string (the
//! `fuse_clip` kind is `fuse_clip.rs`), registered by [`register_builtins`]; every artifact
//! format and artifact type name lives in [`artifacts`]. The domain work is in the crates below
//! (`n2p-scene`, `n2p-nerf`, `n2p-clip`, `n2p-materials`); a kind reads its parameters and inputs,
//! calls them, and encodes its outputs.

pub mod artifacts;
pub mod files;
pub mod html;
pub mod language;
pub mod metrics;
pub mod model_files;
pub mod nerf_device;
mod params;
pub mod plugin_adapters;
pub mod ply_export;
pub mod provenance;
#[cfg(test)]
mod test_support;

// The kinds.
pub mod caption;
pub mod caption_match;
pub mod clip_model;
pub mod clip_text;
pub mod depth_extract;
pub mod depth_points;
pub mod evaluate;
pub mod evaluate_points;
pub mod fuse_clip;
pub mod ground_truth;
pub mod integrate;
#[cfg(test)]
mod integrate_tests;
pub mod load_scene;
pub mod measured;
pub mod nerf_train;
pub mod object_masks;
pub mod physics_export;
pub mod plugin;
pub mod propose_materials;
pub mod propose_thickness;
pub mod regress;
pub mod render_depth;
pub mod report;
pub mod summary_report;
pub mod text_model;
pub mod volumetric;

use std::sync::Arc;

use n2p_engine::Registry;
use n2p_engine::RegistryError;

/// Every built-in kind.
pub fn builtin_registry() -> Result<Registry, RegistryError> {
    let mut r = Registry::new();
    register_builtins(&mut r)?;
    Ok(r)
}

/// Adds the built-in kinds to an existing registry (plugins and tests add their own).
pub fn register_builtins(r: &mut Registry) -> Result<(), RegistryError> {
    register_builtins_with(r, language::builtin_properties())
}

/// The built-in kinds, the language kinds reading the built-in properties from `properties`.
pub fn register_builtins_with(r: &mut Registry, properties: language::PropertyTable) -> Result<(), RegistryError> {
    r.register(Arc::new(caption::CaptionKind::new()))?;
    r.register(Arc::new(caption_match::CaptionMatch::new()))?;
    r.register(Arc::new(text_model::TextModelNode::new()))?;
    r.register(Arc::new(clip_model::ClipModelNode::new()))?;
    r.register(Arc::new(clip_text::ClipText::new()))?;
    r.register(Arc::new(fuse_clip::FuseClip::new()))?;
    r.register(Arc::new(depth_extract::DepthExtract::new()))?;
    r.register(Arc::new(depth_points::DepthPoints::new()))?;
    r.register(Arc::new(evaluate::Evaluate::new()))?;
    r.register(Arc::new(ground_truth::GroundTruthKind::new()))?;
    r.register(Arc::new(evaluate_points::EvaluatePoints::new()))?;
    r.register(Arc::new(load_scene::LoadScene::new()))?;
    r.register(Arc::new(measured::Measured::new()))?;
    r.register(Arc::new(nerf_train::NerfTrain::new()))?;
    r.register(Arc::new(object_masks::ObjectMasks::new()))?;
    r.register(Arc::new(physics_export::PhysicsExport::new()))?;
    r.register(Arc::new(plugin::PluginNode::new()))?;
    r.register(Arc::new(propose_materials::ProposeMaterials::with_properties(properties.clone())))?;
    r.register(Arc::new(propose_thickness::ProposeThickness::with_properties(properties)))?;
    r.register(Arc::new(render_depth::RenderDepth::new()))?;
    r.register(Arc::new(report::Report::new()))?;
    r.register(Arc::new(summary_report::Summary::new()))?;
    r.register(Arc::new(regress::Regress::new()))?;
    r.register(Arc::new(integrate::Integrate::new()))?;
    Ok(())
}
