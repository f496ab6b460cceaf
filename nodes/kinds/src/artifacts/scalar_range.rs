//! `scalar_range`: one value with its range, or its absence with the reason.

use serde::{Deserialize, Serialize};

use n2p_engine::Artifact;
use n2p_engine::NodeError;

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
    /// How the value was found (for a mass, the method of the density field it integrates).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<String>,
    /// Set when there is no value, with the reason (a scene without ground truth); `low` and
    /// `high` are then meaningless. Consumers that need a value refuse it, `evaluate` skips it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absent: Option<String>,
}

impl ScalarRange {
    pub const FORMAT: u32 = 1;

    /// The point estimate: the centre of the range, as the paper evaluates it.
    pub fn point(&self) -> f64 {
        0.5 * (self.low + self.high)
    }

    /// No value, and why.
    pub fn absent(property: &str, unit: &str, object: Option<String>, reason: String) -> Self {
        Self {
            format: Self::FORMAT,
            property: property.into(),
            unit: unit.into(),
            low: 0.0,
            high: 0.0,
            object,
            method: None,
            absent: Some(reason),
        }
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        super::versioned_to_bytes(self)
    }

    pub fn from_artifact(a: &Artifact, what: &str) -> Result<Self, NodeError> {
        super::versioned_from_artifact(a, what)
    }
}

impl super::VersionedJson for ScalarRange {
    const TYPE: &'static str = "scalar_range";
    const FORMAT: u32 = ScalarRange::FORMAT;
    fn format(&self) -> u32 {
        self.format
    }
}
