//! Every artifact format built-in kinds exchange, and every artifact type name ([`types`]).
//! Formats are JSON
//! with a format version, or a [`Bundle`] (a JSON header plus named binary sections), so
//! artifacts stay readable by `n2p cache cat` and by users' own scripts. The engine sees
//! artifacts only as bytes with one of these names.

pub mod bundle;
pub mod depth_maps;
pub mod features;
pub mod geometry;
pub mod mass_body;
pub mod materials;
pub mod metrics;
pub mod models;
pub mod plugin;
pub mod point_cloud;
pub mod property_field;
pub mod radiance_field;
pub mod scalar_range;
pub mod scene;

use n2p_engine::ArtifactType;

pub use bundle::{Bundle, bytes_to_f32s, f32s_to_bytes};
pub use depth_maps::DepthMaps;
pub use features::Features;
pub use geometry::{Geometry, MaterialVolume};
pub use mass_body::MassBody;
pub use materials::{Caption, MaterialDict};
pub use metrics::{GeometryErrors, GeometrySummary, Metrics, ObjectMetrics, PointMetrics, SkippedObject};
pub use models::{FileDigest, ModelManifest, TextModelManifest};
pub use plugin::PluginHeader;
pub use point_cloud::{Space, point_cloud_from_artifact, point_cloud_to_bytes};
pub use property_field::PropertyField;
pub use scalar_range::ScalarRange;
pub use scene::SceneArtifact;

/// A JSON artifact whose `format` field versions it.
pub(crate) trait VersionedJson: serde::Serialize + serde::de::DeserializeOwned {
    /// The artifact type's name, for errors.
    const TYPE: &'static str;
    /// The format this n2p writes and reads.
    const FORMAT: u32;
    fn format(&self) -> u32;
}

/// `v` as pretty JSON; serialising plain numbers and strings cannot fail.
pub(crate) fn versioned_to_bytes<T: VersionedJson>(v: &T) -> Vec<u8> {
    serde_json::to_vec_pretty(v).unwrap_or_default()
}

/// Reads a [`VersionedJson`] artifact; the errors name `what`, the type and both formats.
pub(crate) fn versioned_from_artifact<T: VersionedJson>(a: &n2p_engine::Artifact, what: &str) -> Result<T, n2p_engine::NodeError> {
    use n2p_engine::NodeError;
    let v: T = serde_json::from_slice(&a.bytes)
        .map_err(|e| NodeError::failed(format!("{what} ({}) is not a {} artifact: {e}", a.digest.short(), T::TYPE)))?;
    if v.format() != T::FORMAT {
        return Err(NodeError::failed(format!("{what} has {} format {}, this n2p reads {}", T::TYPE, v.format(), T::FORMAT)));
    }
    Ok(v)
}

/// The artifact type names of the built-in kinds. Plugins and tests may add their own.
pub mod types {
    use super::ArtifactType;

    pub const SCENE: ArtifactType = ArtifactType::known("scene");
    pub const RADIANCE_FIELD: ArtifactType = ArtifactType::known("radiance_field");
    pub const POINT_CLOUD: ArtifactType = ArtifactType::known("point_cloud");
    pub const DEPTH_MAPS: ArtifactType = ArtifactType::known("depth_maps");
    pub const FEATURES: ArtifactType = ArtifactType::known("features");
    pub const CAPTION: ArtifactType = ArtifactType::known("caption");
    pub const MATERIAL_DICT: ArtifactType = ArtifactType::known("material_dict");
    pub const PROPERTY_FIELD: ArtifactType = ArtifactType::known("property_field");
    pub const SCALAR_RANGE: ArtifactType = ArtifactType::known("scalar_range");
    pub const MASS_BODY: ArtifactType = ArtifactType::known("mass_body");
    pub const GEOMETRY: ArtifactType = ArtifactType::known("geometry");
    pub const METRICS: ArtifactType = ArtifactType::known("metrics");
    pub const POINT_METRICS: ArtifactType = ArtifactType::known("point_metrics");
    pub const REPORT: ArtifactType = ArtifactType::known("report");
    pub const TEXT: ArtifactType = ArtifactType::known("text");
    pub const CLIP_MODEL: ArtifactType = ArtifactType::known("clip_model");
    pub const TEXT_MODEL: ArtifactType = ArtifactType::known("text_model");
    pub const PLUGIN: ArtifactType = ArtifactType::known("plugin");
}
