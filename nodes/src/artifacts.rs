//! Artifact formats shared by built-in kinds. Each is JSON with a format version, so artifacts
//! stay readable by `n2p cache cat` and by users' own scripts.

use serde::{Deserialize, Serialize};

use n2p_engine::NodeError;
use n2p_engine::registry::Artifact;

/// A scalar property with its range (`scalar_range`): a mass in kg, a friction coefficient.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScalarRange {
    pub format: u32,
    /// What is measured, e.g. `mass`.
    pub property: String,
    pub unit: String,
    pub low: f64,
    pub high: f64,
    /// Which object this is about (a scene name), when known.
    #[serde(default)]
    pub object: Option<String>,
}

impl ScalarRange {
    pub const FORMAT: u32 = 1;

    /// The point estimate: the centre of the range, as the paper evaluates it.
    pub fn point(&self) -> f64 {
        0.5 * (self.low + self.high)
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        // Serialising plain numbers and strings cannot fail.
        serde_json::to_vec_pretty(self).unwrap_or_default()
    }

    pub fn from_artifact(a: &Artifact, what: &str) -> Result<Self, NodeError> {
        let v: Self = serde_json::from_slice(&a.bytes).map_err(|e| {
            NodeError::failed(format!(
                "{what} ({}) is not a scalar_range artifact: {e}",
                a.digest.short()
            ))
        })?;
        if v.format != Self::FORMAT {
            return Err(NodeError::failed(format!(
                "{what} has scalar_range format {}, this n2p reads {}",
                v.format,
                Self::FORMAT
            )));
        }
        Ok(v)
    }
}
