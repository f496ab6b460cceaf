//! `regress`: per-point properties by zero-shot kernel regression over the material dictionary
//! (REFERENCE section 1), and the paper's retrieval and uniform ablations.

use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::MaterialDict;
use crate::artifacts::{Features, PropertyField, Space, point_cloud_from_artifact};
use n2p_scene::geometry::Knn;

/// `softmax(cos(z, text_k) / T)`; `z` and the text rows are L2-normalised.
pub fn material_probabilities(z: &[f32], texts: &Features, temperature: f32, out: &mut Vec<f32>) {
    out.clear();
    let t = temperature.max(1e-6);
    for k in 0..texts.count() {
        out.push(z.iter().zip(texts.row(k)).map(|(a, b)| a * b).sum::<f32>() / t);
    }
    let m = out.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for v in out.iter_mut() {
        *v = (*v - m).exp();
        sum += *v;
    }
    for v in out.iter_mut() {
        *v /= sum;
    }
}

/// Kernel regression at `query` points: each takes the probabilities of its nearest source point.
pub fn regress(
    source: &Features,
    texts: &Features,
    dict: &MaterialDict,
    query: &[[f32; 3]],
    temperature: f32,
) -> Result<PropertyField, String> {
    let names = texts.names.clone().ok_or("the text features carry no names")?;
    let dict_names = dict.names();
    if names.len() != dict_names.len() || names.iter().zip(&dict_names).any(|(a, b)| !a.eq_ignore_ascii_case(b)) {
        return Err(format!("the text features are of [{}] but the dictionary holds [{}]", names.join(", "), dict_names.join(", ")));
    }
    if source.model != texts.model || source.dim != texts.dim {
        return Err(format!(
            "point features come from `{}` ({}-d) but text features from `{}` ({}-d)",
            source.model, source.dim, texts.model, texts.dim
        ));
    }
    let (positions, space) = source.positions.as_ref().ok_or("the point features carry no positions")?;
    if positions.is_empty() {
        return Err("there are no source points".into());
    }
    let knn = Knn::new(positions);
    let k = names.len();
    let mut src_p = Vec::with_capacity(source.count() * k);
    let mut row = Vec::new();
    for i in 0..source.count() {
        material_probabilities(source.row(i), texts, temperature, &mut row);
        src_p.extend_from_slice(&row);
    }
    let mut field = PropertyField {
        property: dict.property.clone(),
        unit: dict.unit.clone(),
        materials: dict.entries.clone(),
        positions: query.to_vec(),
        space: *space,
        probabilities: Vec::with_capacity(query.len() * k),
        low: Vec::with_capacity(query.len()),
        high: Vec::with_capacity(query.len()),
        method: format!("clip kernel regression (T = {temperature}, {})", source.model),
    };
    for q in query {
        let (nearest, _) = knn.nearest_one(q).ok_or("no source points")?;
        let p = &src_p[nearest * k..(nearest + 1) * k];
        field.probabilities.extend_from_slice(p);
        field.low.push(p.iter().zip(&dict.entries).map(|(p, e)| p * e.low as f32).sum());
        field.high.push(p.iter().zip(&dict.entries).map(|(p, e)| p * e.high as f32).sum());
    }
    Ok(field)
}

/// The temperature standing in for T -> 0: softmax of cosines (at most 2 apart) is then one-hot
/// to within f32 precision.
pub const RETRIEVAL_T: f32 = 1e-4;

/// The `uniform` ablation: one global feature's material probabilities for every query point.
pub fn regress_uniform(
    global: &Features,
    texts: &Features,
    dict: &MaterialDict,
    query: &[[f32; 3]],
    temperature: f32,
) -> Result<PropertyField, String> {
    if global.count() != 1 {
        return Err(format!("the global feature has {} rows; one was expected", global.count()));
    }
    let one = Features { positions: Some((vec![[0.0; 3]], Space::World)), ..global.clone() };
    let mut f = regress(&one, texts, dict, &[[0.0; 3]], temperature)?;
    let n = query.len();
    f.probabilities = f.probabilities.repeat(n);
    f.low = f.low.repeat(n);
    f.high = f.high.repeat(n);
    f.positions = query.to_vec();
    f.method = format!("clip uniform: the canonical view's global feature for every point (T = {temperature}, {})", global.model);
    Ok(f)
}

/// Per point, the index of its most probable material (for material-segmentation pictures).
pub fn material_index(field: &PropertyField) -> Vec<usize> {
    (0..field.positions.len())
        .map(|i| field.probs(i).iter().enumerate().fold((0, f32::NEG_INFINITY), |b, (k, &p)| if p > b.1 { (k, p) } else { b }).0)
        .collect()
}

kind_params! {
    pub struct Params {
        /// T; 0 takes the property's (density 0.1, friction and hardness 0.01)
        temperature: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0))),
        /// kernel: the method; retrieval: argmax material per point (T -> 0); uniform: the canonical view's global feature for every point (the paper's ablations)
        mode: String = (ParamType::Choice { options: vec!["kernel".into(), "retrieval".into(), "uniform".into()] }, Some(Value::Str("kernel".into()))),
    }
}

pub struct Regress {
    schema: NodeSchema,
}

impl Regress {
    pub fn new() -> Self {
        let schema = NodeSchema::new("regress", 1, "Per-point property ranges: softmax over the cosine similarity of each point's CLIP feature to each material name's text feature, at temperature T, weighting the dictionary's ranges; query points take their nearest source point's weights.")
            .params::<Params>()
            .input("features", types::FEATURES, "point features (source points)")
            .input("text", types::FEATURES, "text features of the dictionary's material names, in its order")
            .input("materials", types::MATERIAL_DICT, "the material dictionary")
            .optional_input("points", types::POINT_CLOUD, "query points (default: the source points)")
            .optional_input("global", types::FEATURES, "one global image feature, for mode `uniform`")
            .output("field", types::PROPERTY_FIELD, "per point: material probabilities and the property's range");
        Self { schema }
    }
}

impl Default for Regress {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for Regress {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let source = Features::from_artifact(ctx.input("features")?)?;
        let texts = Features::from_artifact(ctx.input("text")?)?;
        let dict = MaterialDict::from_artifact(ctx.input("materials")?)?;
        let query = match ctx.inputs_of("points").first() {
            Some(a) => {
                let (cloud, space) = point_cloud_from_artifact(a)?;
                if Some(space) != source.positions.as_ref().map(|p| p.1) {
                    return Err(NodeError::failed("query points and source points are in different spaces"));
                }
                cloud.positions
            }
            None => source.positions.as_ref().map(|p| p.0.clone()).unwrap_or_default(),
        };
        let t = p.temperature;
        let t = if t > 0.0 { t } else { dict.temperature } as f32;
        let field = match p.mode.as_str() {
            "kernel" => regress(&source, &texts, &dict, &query, t),
            // T -> 0: each point takes its most similar material outright.
            "retrieval" => regress(&source, &texts, &dict, &query, RETRIEVAL_T).map(|mut f| {
                f.method = format!("clip retrieval: the most similar material per point ({})", source.model);
                f
            }),
            _ => {
                let global = Features::from_artifact(ctx.input("global").map_err(|_| {
                    NodeError::failed_with_help("mode `uniform` needs the `global` input", "wire fuse_clip's `global` output to it")
                })?)?;
                regress_uniform(&global, &texts, &dict, &query, t)
            }
        }
        .map_err(NodeError::failed)?;
        Ok(Outputs::from([("field".to_string(), field.to_bytes()?)]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::dict;

    fn unit(v: [f32; 4]) -> [f32; 4] {
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        v.map(|x| x / n)
    }

    fn texts() -> Features {
        let rows = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
        Features {
            model: "m".into(),
            dim: 4,
            vectors: rows.iter().flatten().copied().collect(),
            positions: None,
            names: Some(vec!["oak".into(), "steel".into(), "glass".into()]),
        }
    }

    #[test]
    fn kernel_regression_weights_materials_by_similarity() {
        let t = texts();
        let mut p = Vec::new();
        material_probabilities(&[1.0, 0.0, 0.0, 0.0], &t, 0.1, &mut p);
        let want = 10f32.exp() / (10f32.exp() + 2.0);
        assert!((p[0] - want).abs() < 1e-6 && (p[1] - p[2]).abs() < 1e-9);
        // Retrieval as T -> 0; uniform as T grows.
        material_probabilities(&unit([0.6, 0.5, 0.0, 0.1]), &t, 1e-4, &mut p);
        assert!(p[0] > 0.999);
        material_probabilities(&unit([0.6, 0.5, 0.0, 0.1]), &t, 1e4, &mut p);
        assert!((p[0] - 1.0 / 3.0).abs() < 1e-3);

        // Oak points on the left, steel points on the right; query points take their neighbour's.
        let mut positions = Vec::new();
        let mut vectors = Vec::new();
        for i in 0..10 {
            positions.push([-1.0 - i as f32 * 0.1, 0.0, 0.0]);
            vectors.extend(unit([1.0, 0.005 * i as f32, 0.02, 0.0]));
            positions.push([1.0 + i as f32 * 0.1, 0.0, 0.0]);
            vectors.extend(unit([0.03, 1.0, 0.0, 0.05]));
        }
        let source = Features { model: "m".into(), dim: 4, vectors, positions: Some((positions, Space::World)), names: None };
        let d = dict("density", &[("oak", 600.0, 900.0), ("steel", 7800.0, 7900.0), ("glass", 2400.0, 2800.0)]);
        let f = regress(&source, &t, &d, &[[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]], 0.1).expect("regresses");
        assert!((f.low[0] - 600.0).abs() < 600.0 * 0.02 && (f.high[0] - 900.0).abs() < 900.0 * 0.02, "{:?}", (f.low[0], f.high[0]));
        assert!((f.low[1] - 7800.0).abs() < 7800.0 * 0.02);
        assert_eq!(material_index(&f), vec![0, 1]);
        // Retrieval takes the endpoints of the winning material exactly.
        let r = regress(&source, &t, &d, &[[-5.0, 0.0, 0.0]], RETRIEVAL_T).expect("regresses");
        assert_eq!((r.low[0], r.high[0]), (600.0, 900.0));
        // Uniform: every point gets the global feature's mixture.
        let global = Features { model: "m".into(), dim: 4, vectors: unit([0.0, 0.0, 1.0, 0.0]).to_vec(), positions: None, names: None };
        let u = regress_uniform(&global, &t, &d, &[[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]], 0.1).expect("regresses");
        assert_eq!(material_index(&u), vec![2, 2]);
        assert_eq!(u.low[0], u.low[1]);
        let wrong = dict("density", &[("oak", 1.0, 2.0), ("glass", 1.0, 2.0), ("steel", 1.0, 2.0)]);
        assert!(regress(&source, &t, &wrong, &[[0.0; 3]], 0.1).unwrap_err().contains("dictionary holds"));
    }
}
