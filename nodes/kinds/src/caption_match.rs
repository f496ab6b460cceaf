//! `caption_match`, the offline semantic fallback: where no CLIP weights exist, match the
//! caption's text against the material names with a text encoder that ships offline
//! (all-MiniLM-L6-v2), giving one material mixture for the whole object (the paper's "uniform"
//! idea, with caption text instead of a global image embedding). It is its own node kind and its
//! field says so; nothing substitutes it for CLIP silently.

use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::TextModelManifest;
use crate::artifacts::{Caption, MaterialDict};
use crate::artifacts::{Features, PropertyField, point_cloud_from_artifact};
use crate::regress::material_probabilities;
use crate::text_model::load;

/// `softmax(cos(caption, name_k) / T)` (regression's own softmax), one mixture for every point.
#[allow(clippy::too_many_arguments)]
pub fn caption_field(
    caption: &[f32],
    names: &[f32],
    dim: usize,
    dict: &MaterialDict,
    points: &[[f32; 3]],
    t: f32,
    space: crate::artifacts::Space,
    method: String,
) -> PropertyField {
    let texts = Features { model: String::new(), dim, vectors: names.to_vec(), positions: None, names: None };
    let mut w = Vec::new();
    material_probabilities(caption, &texts, t, &mut w);
    let low: f32 = w.iter().zip(&dict.entries).map(|(p, e)| p * e.low as f32).sum();
    let high: f32 = w.iter().zip(&dict.entries).map(|(p, e)| p * e.high as f32).sum();
    let n = points.len();
    PropertyField {
        property: dict.property.clone(),
        unit: dict.unit.clone(),
        materials: dict.entries.clone(),
        positions: points.to_vec(),
        space,
        probabilities: w.repeat(n),
        low: vec![low; n],
        high: vec![high; n],
        method,
    }
}

/// The fallback's temperature when the graph gives none: chosen on the mass benchmark's train and
/// val splits (0.05, 0.03 and 0.02 against the density's 0.1), for its text encoder's similarities.
/// Density is the one property the benchmark measures; any other property takes the same.
const OFFLINE_TEMPERATURE: f64 = 0.03;

kind_params! {
    pub struct Params {
        /// T; 0 takes the fallback's own, 0.03 (the property's T is CLIP's, and a caption's text similarities are not CLIP's: 0.03 against the property's 0.1 took the mass benchmark's ALDE from 0.308 to 0.273 on train and 0.279 to 0.259 on val from exact depth; docs/pipelines.md, "The offline caption match's temperature")
        temperature: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0))),
    }
}

pub struct CaptionMatch {
    schema: NodeSchema,
}

impl CaptionMatch {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "caption_match",
            2,
            "OFFLINE FALLBACK, not the method: where no CLIP weights exist, one material mixture for the whole object from the text similarity of the caption to each material name (all-MiniLM-L6-v2), softmax at temperature T, at every query point. The field records that this mode ran.",
        )
        .params::<Params>()
        .input("model", types::TEXT_MODEL, "the text encoder")
        .input("caption", types::CAPTION, "the object's caption")
        .input("materials", types::MATERIAL_DICT, "the material dictionary")
        .input("points", types::POINT_CLOUD, "the points to give the mixture")
        .output("field", types::PROPERTY_FIELD, "per point: the object's material mixture and the property's range");
        Self { schema }
    }
}

impl Default for CaptionMatch {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for CaptionMatch {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let m: TextModelManifest =
            serde_json::from_slice(&ctx.input("model")?.bytes).map_err(|e| NodeError::failed(format!("text model manifest: {e}")))?;
        let caption = Caption::from_artifact(ctx.input("caption")?)?;
        let dict = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let (cloud, space) = point_cloud_from_artifact(ctx.input("points")?)?;
        if cloud.is_empty() {
            return Err(NodeError::failed_with_help(
                "there are no points to give the mixture to: the point cloud it was given is empty",
                "the surface extraction found nothing inside the object's masks; for photos alone, look at the masks n2p found \
                 (the export's masks/), give `crop_box`, or train the field longer",
            ));
        }
        let enc = load(&m)?;
        let mut texts = vec![caption.text.clone()];
        texts.extend(dict.names());
        let (e, dim) = enc.encode(&texts).map_err(|e| NodeError::failed(e.to_string()))?;
        let t = p.temperature;
        let t = if t > 0.0 { t } else { OFFLINE_TEMPERATURE } as f32;
        let method = format!("caption text match (offline fallback, {}; no image features: one mixture for the whole object)", m.name);
        let field = caption_field(&e[..dim], &e[dim..], dim, &dict, &cloud.positions, t, space, method);
        let best = crate::regress::material_index(&field).first().map(|&k| dict.entries[k].name.clone()).unwrap_or_default();
        ctx.note(format!(
            "offline fallback: the caption matched `{best}` most ({:.0}%); no image features were used",
            field.probs(0).iter().copied().fold(0.0, f32::max) * 100.0
        ));
        Ok(Outputs::from([("field".to_string(), field.to_bytes()?)]))
    }
}
