//! Materials from language: property definitions, the reply grammar, LLM providers, the
//! offline knowledge base, and the material dictionary artifact.

pub mod grammar;
pub mod kb;
pub mod property;
pub mod provider;

use serde::{Deserialize, Serialize};

use n2p_engine::NodeError;
use n2p_engine::registry::Artifact;

pub use grammar::Entry;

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

/// The canonical view: the view at the 75th percentile of mask area
/// (`argsort(areas)[int(0.75 n)]`, as the reference).
pub fn canonical_view(areas: &[u64]) -> Option<usize> {
    if areas.is_empty() {
        return None;
    }
    let mut order: Vec<usize> = (0..areas.len()).collect();
    // A stable sort, like numpy's default for ties in practice.
    order.sort_by_key(|&i| areas[i]);
    Some(order[(0.75 * areas.len() as f64) as usize])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_view_is_the_75th_percentile_of_mask_area() {
        assert_eq!(canonical_view(&[10, 40, 20, 30]), Some(1)); // sorted 10,20,30,40 -> index 3 -> view 1
        assert_eq!(canonical_view(&[5, 1, 3]), Some(0)); // sorted 1,3,5 -> int(2.25) = 2 -> view 0
        assert_eq!(canonical_view(&[7]), Some(0));
        assert_eq!(canonical_view(&[]), None);
    }
}
