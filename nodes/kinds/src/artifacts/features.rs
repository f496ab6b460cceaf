//! `features`: L2-normalised embeddings of points or of texts.

use serde::{Deserialize, Serialize};

use n2p_engine::Artifact;
use n2p_engine::NodeError;

use super::Space;
use super::bundle::{Bundle, bytes_to_f32s, f32s_to_bytes};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct FeaturesHeader {
    format: u32,
    /// What produced the embeddings (a CLIP model name), so incompatible spaces are not mixed.
    model: String,
    dim: usize,
    count: usize,
    /// Text features name each row (material names); point features have positions.
    names: Option<Vec<String>>,
    space: Option<Space>,
}

/// `features` artifacts: L2-normalised embeddings, either of points (with positions) or of
/// texts (with their strings).
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    pub model: String,
    pub dim: usize,
    pub vectors: Vec<f32>,
    pub positions: Option<(Vec<[f32; 3]>, Space)>,
    pub names: Option<Vec<String>>,
}

impl Features {
    pub fn count(&self) -> usize {
        self.vectors.len() / self.dim.max(1)
    }

    pub fn row(&self, i: usize) -> &[f32] {
        &self.vectors[i * self.dim..(i + 1) * self.dim]
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, NodeError> {
        let h = FeaturesHeader {
            format: 1,
            model: self.model.clone(),
            dim: self.dim,
            count: self.count(),
            names: self.names.clone(),
            space: self.positions.as_ref().map(|p| p.1),
        };
        let mut b = Bundle::new(&h)?;
        b.push("vectors", f32s_to_bytes(&self.vectors));
        if let Some((p, _)) = &self.positions {
            b.push("positions", f32s_to_bytes(&p.iter().flatten().copied().collect::<Vec<f32>>()));
        }
        Ok(b.to_bytes())
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        let what = format!("features {}", a.digest.short());
        let b = Bundle::from_bytes(&a.bytes, &what)?;
        let h: FeaturesHeader = b.header(&what)?;
        let vectors = b.section("vectors").and_then(bytes_to_f32s).ok_or_else(|| NodeError::failed(format!("{what} has no vectors")))?;
        if vectors.len() != h.count * h.dim {
            return Err(NodeError::failed(format!("{what}: {} values for {} vectors of {}", vectors.len(), h.count, h.dim)));
        }
        let positions = match (b.section("positions").and_then(bytes_to_f32s), h.space) {
            (Some(p), Some(space)) if p.len() == h.count * 3 => Some((p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(), space)),
            (None, None) => None,
            _ => return Err(NodeError::failed(format!("{what}: positions do not match its vectors"))),
        };
        if let Some(n) = &h.names
            && n.len() != h.count
        {
            return Err(NodeError::failed(format!("{what}: {} names for {} vectors", n.len(), h.count)));
        }
        Ok(Self { model: h.model, dim: h.dim, vectors, positions, names: h.names })
    }
}
