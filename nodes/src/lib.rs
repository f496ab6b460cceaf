//! The built-in node kinds of n2p. Each kind lives in its own module and registers in
//! [`builtin_registry`]; artifact formats shared between kinds live in [`artifacts`].

pub mod artifacts;
pub mod clip;
pub mod clip_nodes;
pub mod colour;
mod depth_points;
pub mod evaluate;
pub mod fallback;
pub mod geometry;
mod load_scene;
pub mod materials;
mod measured;
pub mod nerf;
mod nerf_nodes;
pub mod physics;
pub mod plugin_nodes;

/// Writes a file that readers never see half-written: a temporary beside it, then a rename.
pub(crate) fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), n2p_engine::NodeError> {
    let tmp = path.with_extension("n2p-tmp");
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| n2p_engine::NodeError::failed(format!("writing {}: {e}", path.display())))
}
pub mod ply;
mod propose;
pub mod regress;
pub mod report;
pub mod scene;
pub mod synth;
pub mod textenc;

use std::sync::Arc;

use n2p_engine::Registry;
use n2p_engine::registry::RegistryError;

pub use depth_points::DepthPoints;
pub use evaluate::{Evaluate, EvaluatePoints, GroundTruthKind, Metrics, ObjectMetrics, PointMetrics, metrics};
pub use load_scene::LoadScene;
pub use measured::Measured;
pub use nerf_nodes::{DepthExtract, NerfTrain, RenderDepth, look_at_point, training_views};
pub use propose::{CaptionKind, ProposeMaterials, ProposeThickness};

/// Every built-in kind.
pub fn builtin_registry() -> Result<Registry, RegistryError> {
    let mut r = Registry::new();
    register_builtins(&mut r)?;
    Ok(r)
}

/// Adds the built-in kinds to an existing registry (plugins and tests add their own).
pub fn register_builtins(r: &mut Registry) -> Result<(), RegistryError> {
    r.register(Arc::new(CaptionKind::new()))?;
    r.register(Arc::new(fallback::CaptionMatch::new()))?;
    r.register(Arc::new(fallback::TextModelNode::new()))?;
    r.register(Arc::new(clip_nodes::ClipModelNode::new()))?;
    r.register(Arc::new(clip_nodes::ClipText::new()))?;
    r.register(Arc::new(clip_nodes::FuseClip::new()))?;
    r.register(Arc::new(DepthExtract::new()))?;
    r.register(Arc::new(DepthPoints::new()))?;
    r.register(Arc::new(Evaluate::new()))?;
    r.register(Arc::new(GroundTruthKind::new()))?;
    r.register(Arc::new(EvaluatePoints::new()))?;
    r.register(Arc::new(LoadScene::new()))?;
    r.register(Arc::new(Measured::new()))?;
    r.register(Arc::new(NerfTrain::new()))?;
    r.register(Arc::new(physics::PhysicsExport::new()))?;
    r.register(Arc::new(plugin_nodes::PluginNode::new()))?;
    r.register(Arc::new(ProposeMaterials::new()))?;
    r.register(Arc::new(ProposeThickness::new()))?;
    r.register(Arc::new(RenderDepth::new()))?;
    r.register(Arc::new(report::Report::new()))?;
    r.register(Arc::new(report::Summary::new()))?;
    r.register(Arc::new(regress::Regress::new()))?;
    r.register(Arc::new(regress::Integrate::new()))?;
    Ok(())
}
