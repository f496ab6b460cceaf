//! `clip_model` and `text_model`: which bytes make up a model (file digests), never where they
//! lie, so keys downstream follow the weights.

use serde::{Deserialize, Serialize};

use n2p_engine::{Artifact, NodeError};

/// A model file by content.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FileDigest {
    pub blake3: String,
    pub size: u64,
}

/// The `clip_model` artifact: which bytes make up a model, not where they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelManifest {
    pub format: u32,
    pub name: String,
    pub image: FileDigest,
    pub text: FileDigest,
    pub vocab: FileDigest,
    /// A test model written by scripts/make_clip_onnx.py: its embeddings mean nothing.
    pub random_weights: bool,
}

impl ModelManifest {
    /// Names features by model and weights, so point and text features can be checked to match.
    pub fn feature_model(&self) -> String {
        format!("{}@{}", self.name, &self.image.blake3[..12])
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        serde_json::from_slice(&a.bytes).map_err(|e| NodeError::failed(format!("clip model manifest {}: {e}", a.digest.short())))
    }
}

/// The `text_model` artifact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TextModelManifest {
    pub format: u32,
    pub name: String,
    pub model: FileDigest,
    pub vocab: FileDigest,
}
