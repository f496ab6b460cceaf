//! `clip_text`: CLIP text embeddings of the material names.

use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs};
use n2p_engine::{NodeError, NodeKind, NodeSchema};

use crate::artifacts::Features;
use crate::artifacts::MaterialDict;
use crate::artifacts::ModelManifest;
use crate::clip_model::{OrtParams, load, provider_param};
use crate::model_files::runtime_error;

pub struct ClipText {
    schema: NodeSchema,
}

impl ClipText {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "clip_text",
            1,
            "CLIP text embeddings of the material dictionary's raw names (no prompt template, as the reference), L2-normalised, in the dictionary's order.",
        )
        .params::<OrtParams>()
        .input("model", types::CLIP_MODEL, "the CLIP model")
        .input("materials", types::MATERIAL_DICT, "the dictionary whose names are embedded")
        .output("text", types::FEATURES, "one feature per material name");
        Self { schema }
    }
}

impl Default for ClipText {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for ClipText {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let manifest = ModelManifest::from_artifact(ctx.input("model")?)?;
        let dict = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let (p, t) = provider_param(&ctx.typed()?);
        let model = load(&manifest, p, t)?;
        let names = dict.names();
        let vectors = model.encode_texts(&names).map_err(runtime_error)?;
        let f = Features { model: manifest.feature_model(), dim: model.dim, vectors, positions: None, names: Some(names) };
        Ok(Outputs::from([("text".to_string(), f.to_bytes()?)]))
    }
}
