//! `caption` and `material_dict`: what the language kinds produce.

use serde::{Deserialize, Serialize};

use n2p_engine::Artifact;
use n2p_engine::NodeError;
use n2p_materials::Entry;

/// `caption` artifacts: the text, and which view it describes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Caption {
    pub format: u32,
    pub text: String,
    /// The canonical view's index and file name, when a view was chosen.
    pub view: Option<usize>,
    pub view_name: Option<String>,
    /// `metadata`, `fixed` or `vlm:<model>`.
    pub source: String,
}

/// `material_dict` artifacts: K materials with value ranges in the property's canonical unit,
/// and the raw replies they were parsed from (provenance).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialDict {
    pub format: u32,
    pub property: String,
    pub unit: String,
    /// Kernel-regression temperature for this property.
    pub temperature: f64,
    pub integrated: bool,
    pub entries: Vec<Entry>,
    pub provider: String,
    pub model: String,
    /// Every reply received, the accepted one last.
    pub replies: Vec<String>,
    /// The reply form the accepted reply was asked in (`json_schema`, `json_object+schema`,
    /// `json_object`, `text`), as the server took it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structured: Option<String>,
}

fn from_json<T: for<'de> Deserialize<'de>>(a: &Artifact, what: &str) -> Result<T, NodeError> {
    serde_json::from_slice(&a.bytes).map_err(|e| NodeError::failed(format!("{what} {} is unreadable: {e}", a.digest.short())))
}

fn to_json<T: Serialize>(v: &T) -> Result<Vec<u8>, NodeError> {
    serde_json::to_vec_pretty(v).map_err(|e| NodeError::failed(format!("serialising: {e}")))
}

impl Caption {
    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        from_json(a, "caption")
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, NodeError> {
        to_json(self)
    }
}

impl MaterialDict {
    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        from_json(a, "material dictionary")
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, NodeError> {
        to_json(self)
    }

    pub fn names(&self) -> Vec<String> {
        self.entries.iter().map(|e| e.name.clone()).collect()
    }
}
