//! `evaluate`: the paper's metrics (REFERENCE section 5) over predicted and true values.
//! ADE = |m - m̂|, ALDE = |ln m - ln m̂|, APE = |m - m̂| / m, MnRE = min(m/m̂, m̂/m), averaged over
//! objects; predictions are the centres of their ranges, clamped (mass: [0.01, 100] kg).
//! Objects whose true value is absent (a scene without ground truth) are skipped and listed, so
//! one pipeline serves scenes with and without ground truth.

use serde::{Deserialize, Serialize};

use n2p_engine::registry::{NodeContext, Outputs};
use n2p_engine::{ArtifactType, NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::ScalarRange;

pub struct Evaluate {
    schema: NodeSchema,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectMetrics {
    pub object: Option<String>,
    pub truth: f64,
    pub predicted: f64,
    pub low: f64,
    pub high: f64,
    pub ade: f64,
    pub alde: f64,
    pub ape: f64,
    pub mnre: f64,
}

/// Means over `count` objects; with none evaluated they are NaN, written as JSON `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub format: u32,
    pub property: String,
    pub unit: String,
    pub count: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub ade: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub alde: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub ape: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub mnre: f64,
    pub objects: Vec<ObjectMetrics>,
    /// Objects without a true value, and why.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<SkippedObject>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedObject {
    pub object: Option<String>,
    pub reason: String,
}

fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Pairwise relationship accuracy: over all pairs of points whose measured values differ, the
/// fraction whose predicted order agrees (a predicted tie counts as disagreeing). `None` without
/// such pairs.
pub fn pra(predicted: &[f64], measured: &[f64]) -> Option<f64> {
    let (mut pairs, mut right) = (0u64, 0u64);
    for i in 0..measured.len().min(predicted.len()) {
        for j in i + 1..measured.len().min(predicted.len()) {
            let m = measured[i] - measured[j];
            if m == 0.0 {
                continue;
            }
            pairs += 1;
            let p = predicted[i] - predicted[j];
            right += u64::from(p != 0.0 && (p > 0.0) == (m > 0.0));
        }
    }
    (pairs > 0).then(|| right as f64 / pairs as f64)
}

/// Per-object rows, the objects not evaluated (with why, in `note`) and the means as CSV; an
/// undefined mean (no object evaluated) is an empty cell.
pub fn metrics_csv(m: &Metrics) -> String {
    let quote = |t: &str| format!("\"{}\"", t.replace('"', "'"));
    let num = |v: f64| if v.is_finite() { v.to_string() } else { String::new() };
    let mut s = format!("object,truth_{u},predicted_{u},low_{u},high_{u},ade_{u},alde,ape,mnre,note\n", u = m.unit.replace('/', "_per_"));
    for o in &m.objects {
        let name = quote(o.object.as_deref().unwrap_or_default());
        s.push_str(&format!("{name},{},{},{},{},{},{},{},{},\n", o.truth, o.predicted, o.low, o.high, o.ade, o.alde, o.ape, o.mnre));
    }
    for o in &m.skipped {
        s.push_str(&format!(
            "{},,,,,,,,,{}\n",
            quote(o.object.as_deref().unwrap_or_default()),
            quote(&format!("not evaluated: {}", o.reason))
        ));
    }
    s.push_str(&format!("\"mean ({} objects)\",,,,,{},{},{},{},\n", m.count, num(m.ade), num(m.alde), num(m.ape), num(m.mnre)));
    s
}

/// Metrics of predictions against truths, pairwise in order. Predictions are clamped to
/// `[clamp_low, clamp_high]`; truths must be positive (ALDE and MnRE need it).
pub fn metrics(pairs: &[(ScalarRange, ScalarRange)], clamp_low: f64, clamp_high: f64) -> Result<Metrics, String> {
    let mut objects = Vec::with_capacity(pairs.len());
    let mut skipped = Vec::new();
    for (pred, truth) in pairs {
        if let Some(reason) = &pred.absent {
            return Err(format!("the prediction for {} has no value: {reason}", pred.object.as_deref().unwrap_or("an object")));
        }
        if let Some(reason) = &truth.absent {
            skipped.push(SkippedObject { object: pred.object.clone().or_else(|| truth.object.clone()), reason: reason.clone() });
            continue;
        }
        let m = truth.point();
        if !(m > 0.0 && m.is_finite()) {
            return Err(format!("true value {m} of {} must be positive and finite", truth.object.as_deref().unwrap_or("an object")));
        }
        let raw = pred.point();
        if !raw.is_finite() {
            return Err(format!("prediction for {} is not finite", pred.object.as_deref().unwrap_or("an object")));
        }
        let p = raw.clamp(clamp_low, clamp_high);
        objects.push(ObjectMetrics {
            object: pred.object.clone().or_else(|| truth.object.clone()),
            truth: m,
            predicted: p,
            low: pred.low,
            high: pred.high,
            ade: (m - p).abs(),
            alde: (m.ln() - p.ln()).abs(),
            ape: (m - p).abs() / m,
            mnre: (m / p).min(p / m),
        });
    }
    let n = objects.len();
    let mean = |f: fn(&ObjectMetrics) -> f64| {
        if n == 0 { f64::NAN } else { objects.iter().map(f).sum::<f64>() / n as f64 }
    };
    let (property, unit) = pairs.first().map_or((String::new(), String::new()), |(p, _)| (p.property.clone(), p.unit.clone()));
    Ok(Metrics {
        format: 1,
        property,
        unit,
        count: n,
        ade: mean(|o| o.ade),
        alde: mean(|o| o.alde),
        ape: mean(|o| o.ape),
        mnre: mean(|o| o.mnre),
        objects,
        skipped,
    })
}

impl Evaluate {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "evaluate",
            2,
            "ADE, ALDE, APE and MnRE of predictions against true values (the paper's metrics); objects without a true value are skipped and listed.",
        )
            .param(
                "clamp_low",
                ParamType::Float { min: Some(f64::MIN_POSITIVE), max: None },
                Some(Value::Float(0.01)),
                "predictions below this are raised to it (mass: 0.01 kg)",
            )
            .param(
                "clamp_high",
                ParamType::Float { min: Some(f64::MIN_POSITIVE), max: None },
                Some(Value::Float(100.0)),
                "predictions above this are lowered to it (mass: 100 kg)",
            )
            .many_input("predictions", ArtifactType::SCALAR_RANGE, "predicted values, one per object")
            .many_input("truths", ArtifactType::SCALAR_RANGE, "true values, in the same order")
            .output("metrics", ArtifactType::METRICS, "per-object and mean metrics (JSON)")
            .output("table", ArtifactType::TEXT, "the same as CSV: one row per object and the means");
        Self { schema }
    }
}

impl Default for Evaluate {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for Evaluate {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let preds = ctx.inputs_of("predictions");
        let truths = ctx.inputs_of("truths");
        if preds.len() != truths.len() {
            return Err(NodeError::failed_with_help(
                format!("{} predictions but {} true values", preds.len(), truths.len()),
                "wire one true value per prediction, in the same order",
            ));
        }
        if preds.is_empty() {
            return Err(NodeError::failed("nothing to evaluate: no predictions are wired"));
        }
        let mut pairs = Vec::with_capacity(preds.len());
        for (k, (p, t)) in preds.iter().zip(truths).enumerate() {
            let p = ScalarRange::from_artifact(p, &format!("prediction {k}"))?;
            let t = ScalarRange::from_artifact(t, &format!("true value {k}"))?;
            if p.unit != t.unit {
                return Err(NodeError::failed(format!("prediction {k} is in `{}` but its true value is in `{}`", p.unit, t.unit)));
            }
            pairs.push((p, t));
        }
        let lo = ctx.f64_param("clamp_low")?;
        let hi = ctx.f64_param("clamp_high")?;
        if lo > hi {
            return Err(NodeError::failed(format!("clamp_low {lo} is above clamp_high {hi}")));
        }
        let m = metrics(&pairs, lo, hi).map_err(NodeError::failed)?;
        for s in &m.skipped {
            ctx.note(format!("{}: not evaluated ({})", s.object.as_deref().unwrap_or("an object"), s.reason));
        }
        let bytes = serde_json::to_vec_pretty(&m).map_err(|e| NodeError::failed(format!("serialising metrics: {e}")))?;
        Ok(Outputs::from([("metrics".to_string(), bytes), ("table".to_string(), metrics_csv(&m).into_bytes())]))
    }
}

/// `ground_truth`: a scene's true mass (from its ground_truth.json, or the ABO dataset's weights
/// file) as a value to evaluate against.
pub struct GroundTruthKind {
    schema: NodeSchema,
}

impl GroundTruthKind {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "ground_truth",
            2,
            "A scene's true mass, from its ground_truth.json or the ABO dataset's filtered_product_weights.json; for a scene without one, an absent value that `evaluate` skips (or an error).",
        )
        .param(
            "when_missing",
            ParamType::Choice { options: vec!["skip".into(), "error".into()] },
            Some(Value::Str("skip".into())),
            "skip: a scene without ground truth gives an absent value, which `evaluate` skips and lists; error: it fails the node",
        )
        .input("scene", ArtifactType::SCENE, "a scene")
        .output("mass", ArtifactType::SCALAR_RANGE, "the true mass in kg (absent when the scene has none)");
        Self { schema }
    }
}

impl Default for GroundTruthKind {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for GroundTruthKind {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let scene = crate::scene::Scene::from_artifact(ctx.input("scene")?)?;
        let gt = scene.header.ground_truth.as_ref().and_then(|g| g.mass_kg.map(|m| (m, g.source.clone())));
        let Some((mass, source)) = gt else {
            let problem = format!("scene `{}` has no ground-truth mass", scene.header.name);
            if ctx.str_param("when_missing")? == "error" {
                return Err(NodeError::failed_with_help(
                    problem,
                    "add a ground_truth.json with mass_kg beside transforms.json, or set when_missing to skip",
                ));
            }
            ctx.note(format!("{problem}: the evaluation skips it"));
            let out = ScalarRange::absent("mass", "kg", Some(scene.header.name.clone()), problem);
            return Ok(Outputs::from([("mass".to_string(), out.to_bytes())]));
        };
        let out = ScalarRange {
            format: ScalarRange::FORMAT,
            property: "mass".into(),
            unit: "kg".into(),
            low: mass,
            high: mass,
            object: Some(scene.header.name.clone()),
            method: Some(format!("ground truth ({source})")),
            absent: None,
        };
        Ok(Outputs::from([("mass".to_string(), out.to_bytes())]))
    }
}

/// `point_metrics` artifacts: how a per-point property field agrees with a scene's per-point
/// truth (synthetic scenes): PRA, the paper's metric for friction and hardness, and the mean
/// absolute error of the range centres.
pub const POINT_METRICS: ArtifactType = ArtifactType::known("point_metrics");

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointMetrics {
    pub format: u32,
    pub property: String,
    pub unit: String,
    pub object: Option<String>,
    /// True points matched to a field point within the distance.
    pub count: usize,
    /// True points with no field point near enough.
    pub unmatched: usize,
    pub pra: Option<f64>,
    pub mean_abs_error: Option<f64>,
    /// Why nothing was evaluated (no per-point truth for this property).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absent: Option<String>,
}

/// Each true point takes the prediction (range centre) of its nearest field point, if within
/// `max_distance`; PRA and the mean absolute error are over the matched points.
pub fn point_metrics(
    truth: &[([f64; 3], f64)],
    field_positions: &[[f32; 3]],
    predicted: &[f64],
    max_distance: f64,
) -> (usize, usize, Option<f64>, Option<f64>) {
    let knn = crate::geometry::pointcloud::Knn::new(field_positions);
    let (mut p, mut m) = (Vec::new(), Vec::new());
    for (pos, value) in truth {
        let q = [pos[0] as f32, pos[1] as f32, pos[2] as f32];
        if let Some((i, d)) = knn.nearest_one(&q)
            && f64::from(d) <= max_distance
        {
            p.push(predicted[i]);
            m.push(*value);
        }
    }
    let mae = (!p.is_empty()).then(|| p.iter().zip(&m).map(|(a, b)| (a - b).abs()).sum::<f64>() / p.len() as f64);
    (p.len(), truth.len() - p.len(), pra(&p, &m), mae)
}

pub struct EvaluatePoints {
    schema: NodeSchema,
}

impl EvaluatePoints {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "evaluate_points",
            1,
            "PRA (pairwise relationship accuracy) and mean absolute error of a per-point property field against a scene's per-point truth (synthetic scenes); absent where the scene has none.",
        )
        .param(
            "max_distance",
            ParamType::Float { min: Some(0.0), max: None },
            Some(Value::Float(0.02)),
            "a true point is matched to its nearest field point within this distance (world units, metres)",
        )
        .input("field", ArtifactType::PROPERTY_FIELD, "a per-point property field in world space (friction, hardness, density)")
        .input("scene", ArtifactType::SCENE, "the scene, with per-point truth in its ground_truth.json")
        .output("metrics", POINT_METRICS, "count, PRA and mean absolute error (JSON)");
        Self { schema }
    }
}

impl Default for EvaluatePoints {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for EvaluatePoints {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let field = crate::artifacts::PropertyField::from_artifact(ctx.input("field")?)?;
        let scene = crate::scene::Scene::from_artifact(ctx.input("scene")?)?;
        if field.space != crate::artifacts::Space::World {
            return Err(NodeError::failed("`field` must be in world space (the output of `regress` or `caption_match`)"));
        }
        let truth: Vec<([f64; 3], f64)> = scene
            .header
            .ground_truth
            .iter()
            .flat_map(|g| &g.points)
            .filter_map(|p| p.values.get(&field.property).map(|v| (p.position, *v)))
            .collect();
        let mut out = PointMetrics {
            format: 1,
            property: field.property.clone(),
            unit: field.unit.clone(),
            object: Some(scene.header.name.clone()),
            count: 0,
            unmatched: 0,
            pra: None,
            mean_abs_error: None,
            absent: None,
        };
        if truth.is_empty() {
            let why = format!("scene `{}` has no per-point {} truth", scene.header.name, field.property);
            ctx.note(format!("{why}: nothing evaluated"));
            out.absent = Some(why);
        } else {
            let predicted: Vec<f64> = field.centres().into_iter().map(f64::from).collect();
            let (count, unmatched, pra, mae) = point_metrics(&truth, &field.positions, &predicted, ctx.f64_param("max_distance")?);
            if count == 0 {
                return Err(NodeError::failed_with_help(
                    format!("none of the {} true points has a field point within the distance", truth.len()),
                    "raise `max_distance`, or check that the field and the scene are the same object in the same units",
                ));
            }
            ctx.note(format!("{count} of {} true points matched", truth.len()));
            (out.count, out.unmatched, out.pra, out.mean_abs_error) = (count, unmatched, pra, mae);
        }
        let bytes = serde_json::to_vec_pretty(&out).map_err(|e| NodeError::failed(format!("serialising point metrics: {e}")))?;
        Ok(Outputs::from([("metrics".to_string(), bytes)]))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn point_metrics_match_nearest_points_and_rank_them() {
        // Four true points, a field point beside each; a fifth true point far from everything.
        let truth =
            [([0.0, 0.0, 0.0], 0.2), ([1.0, 0.0, 0.0], 0.4), ([2.0, 0.0, 0.0], 0.6), ([3.0, 0.0, 0.0], 0.6), ([9.0, 9.0, 9.0], 1.0)];
        // Field points in another order than the truth, so a match must go by position.
        let field = [[3.0f32, 0.0, 0.0], [1.0, 0.01, 0.0], [0.01, 0.0, 0.0], [2.0, 0.0, 0.01]];
        let (count, unmatched, pra, mae) = super::point_metrics(&truth, &field, &[0.9, 0.3, 0.1, 0.5], 0.05);
        assert_eq!((count, unmatched), (4, 1));
        // Pairs with differing truth: 5 of 6; all ordered alike.
        assert_eq!(pra, Some(1.0));
        assert!((mae.expect("mae") - (0.1 + 0.1 + 0.1 + 0.3) / 4.0).abs() < 1e-12);
        // Reversed predictions get every pair wrong.
        let (_, _, pra, _) = super::point_metrics(&truth, &field, &[0.1, 0.5, 0.9, 0.3], 0.05);
        assert_eq!(pra, Some(0.0));
    }

    use std::collections::BTreeMap;
    use std::sync::atomic::AtomicBool;

    use n2p_engine::registry::{Artifact, ProgressSink};
    use n2p_engine::{ArtifactType, Digest, NodeContext, NodeKind, Value};

    struct Quiet;
    impl ProgressSink for Quiet {
        fn progress(&self, _: &str, _: u64, _: u64, _: &str) {}
    }

    fn artifact(ty: ArtifactType, bytes: Vec<u8>) -> Artifact {
        Artifact { ty, digest: Digest::of(&bytes), bytes: bytes.into() }
    }

    fn run(
        kind: &dyn NodeKind,
        set: &[(&str, Value)],
        inputs: Vec<(&str, Artifact)>,
    ) -> Result<n2p_engine::registry::Outputs, n2p_engine::NodeError> {
        let mut params: BTreeMap<String, Value> =
            kind.schema().params.iter().filter_map(|p| p.default.clone().map(|d| (p.name.clone(), d))).collect();
        params.extend(set.iter().map(|(k, v)| (k.to_string(), v.clone())));
        let inputs = inputs.into_iter().map(|(k, a)| (k.to_string(), vec![a])).collect();
        let cancel = AtomicBool::new(false);
        kind.run(&NodeContext::new("t", &params, &inputs, &cancel, &Quiet))
    }

    /// The node on the synthetic table (oak top, steel legs): a field holding the true friction at
    /// the true points scores PRA 1 and no error; the reciprocal scores PRA 0; a scene without
    /// per-point truth is absent.
    #[test]
    fn evaluate_points_scores_a_field_against_the_scenes_truth() {
        let d = tempfile::tempdir().expect("tmp");
        crate::scene::tests::small_scene("table.ron", d.path(), 4, 48);
        let scene = crate::scene::nerfstudio::load(d.path(), &Default::default()).expect("loads");
        let truth: Vec<_> = scene
            .header
            .ground_truth
            .as_ref()
            .expect("truth")
            .points
            .iter()
            .filter_map(|p| Some((p.position, *p.values.get("friction")?)))
            .collect();
        assert!(truth.len() > 50);
        let field = |f: &dyn Fn(f64) -> f64| {
            let values: Vec<f32> = truth.iter().rev().map(|(_, v)| f(*v) as f32).collect();
            let positions = truth.iter().rev().map(|(p, _)| [p[0] as f32, p[1] as f32, p[2] as f32]).collect();
            crate::artifacts::PropertyField::single_material("friction", "", "any", positions, values).to_bytes().expect("bytes")
        };
        let scene_art = artifact(ArtifactType::SCENE, scene.to_bytes().expect("bytes"));
        let score = |f: &dyn Fn(f64) -> f64, scene: &Artifact| -> super::PointMetrics {
            let out = run(
                &super::EvaluatePoints::new(),
                &[],
                vec![("field", artifact(ArtifactType::PROPERTY_FIELD, field(f))), ("scene", scene.clone())],
            )
            .expect("runs");
            serde_json::from_slice(&out["metrics"]).expect("json")
        };
        let same = score(&|v| v, &scene_art);
        assert_eq!((same.count, same.unmatched, same.pra), (truth.len(), 0, Some(1.0)));
        assert!(same.mean_abs_error.expect("mae") < 1e-6);
        assert_eq!(score(&|v| 1.0 / v, &scene_art).pra, Some(0.0));

        // No ground truth at all: absent, and ground_truth skips or fails as asked.
        std::fs::remove_file(d.path().join("ground_truth.json")).expect("rm");
        std::fs::write(d.path().join("metadata.json"), r#"{"description": "a table"}"#).expect("w");
        let bare = artifact(
            ArtifactType::SCENE,
            crate::scene::nerfstudio::load(d.path(), &Default::default()).expect("loads").to_bytes().expect("bytes"),
        );
        let none = score(&|v| v, &bare);
        assert!(none.absent.is_some_and(|a| a.contains("no per-point friction truth")) && none.count == 0);
        let skip = run(&super::GroundTruthKind::new(), &[], vec![("scene", bare.clone())]).expect("skips");
        let m = super::ScalarRange::from_artifact(&artifact(ArtifactType::SCALAR_RANGE, skip["mass"].clone()), "truth").expect("range");
        assert!(m.absent.is_some_and(|a| a.contains("has no ground-truth mass")));
        let err =
            run(&super::GroundTruthKind::new(), &[("when_missing", Value::Str("error".into()))], vec![("scene", bare)]).expect_err("fails");
        assert!(err.to_string().contains("has no ground-truth mass"), "{err}");
    }
}

#[cfg(test)]
mod metric_tests {
    /// The same formulas in NumPy (scripts/metrics_reference.py) on the same numbers.
    #[test]
    fn metrics_match_numpy() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/metrics_reference.json")).expect("fixture");
        let f: serde_json::Value = serde_json::from_str(&text).expect("json");
        let v = |k: &str| -> Vec<f64> { f[k].as_array().expect(k).iter().map(|x| x.as_f64().expect("number")).collect() };
        let r = |lo: f64, hi: f64| super::ScalarRange {
            format: 1,
            property: "mass".into(),
            unit: "kg".into(),
            low: lo,
            high: hi,
            object: None,
            method: None,
            absent: None,
        };
        let pairs: Vec<_> = v("truth").iter().zip(v("low")).zip(v("high")).map(|((t, lo), hi)| (r(lo, hi), r(*t, *t))).collect();
        let m = super::metrics(&pairs, 0.01, 100.0).expect("metrics");
        for (got, key) in [(m.ade, "ade"), (m.alde, "alde"), (m.ape, "ape"), (m.mnre, "mnre")] {
            let want = f[key].as_f64().expect(key);
            assert!((got - want).abs() < 1e-12 * want.abs().max(1.0), "{key}: {got} vs NumPy's {want}");
        }
        for (o, want) in m.objects.iter().zip(v("per_object_ade")) {
            assert!((o.ade - want).abs() < 1e-12);
        }
        let pra = super::pra(&v("predicted"), &v("measured")).expect("pairs");
        assert!((pra - f["pra"].as_f64().expect("pra")).abs() < 1e-12, "PRA {pra}");
    }

    #[test]
    fn pra_counts_agreeing_pairs() {
        // Pairs (0,1) agree, (0,2) agree, (1,2) disagree; (2,3) has equal measurements and is skipped
        // (but (0,3) and (1,3) count: agree and tie-disagree).
        let measured = [1.0, 2.0, 3.0, 3.0];
        let predicted = [0.1, 0.5, 0.4, 0.5];
        // (0,1) +, (0,2) +, (0,3) +, (1,2) -, (1,3) tie -, (2,3) skipped: 3 of 5.
        assert_eq!(super::pra(&predicted, &measured), Some(0.6));
        assert_eq!(super::pra(&[1.0, 2.0], &[5.0, 5.0]), None);
    }

    use super::*;

    fn r(v: f64) -> ScalarRange {
        ScalarRange { format: 1, property: "mass".into(), unit: "kg".into(), low: v, high: v, object: None, method: None, absent: None }
    }

    #[test]
    fn metrics_match_hand_computed_values() {
        // truth 2 kg, prediction range [1, 3] -> centre 2: perfect.
        let mut p = r(0.0);
        p.low = 1.0;
        p.high = 3.0;
        let m = metrics(&[(p, r(2.0)), (r(4.0), r(1.0))], 0.01, 100.0).expect("metrics");
        assert_eq!(m.count, 2);
        assert!((m.ade - 1.5).abs() < 1e-12); // (0 + 3) / 2
        assert!((m.alde - 0.5 * 4f64.ln()).abs() < 1e-12);
        assert!((m.ape - 1.5).abs() < 1e-12); // (0 + 3) / 2
        assert!((m.mnre - 0.625).abs() < 1e-12); // (1 + 0.25) / 2
    }

    #[test]
    fn predictions_are_clamped() {
        let m = metrics(&[(r(1000.0), r(50.0)), (r(0.0), r(0.02))], 0.01, 100.0).expect("metrics");
        assert_eq!(m.objects[0].predicted, 100.0);
        assert_eq!(m.objects[1].predicted, 0.01);
        assert!((m.objects[1].mnre - 0.5).abs() < 1e-12);
    }

    #[test]
    fn absent_truths_are_skipped_and_listed() {
        let absent = ScalarRange::absent("mass", "kg", Some("x".into()), "scene `x` has no ground-truth mass".into());
        let m = metrics(&[(r(2.0), r(1.0)), (r(3.0), absent.clone())], 0.01, 100.0).expect("metrics");
        assert_eq!(m.count, 1);
        assert_eq!(m.skipped, vec![SkippedObject { object: Some("x".into()), reason: "scene `x` has no ground-truth mass".into() }]);
        assert!((m.mnre - 0.5).abs() < 1e-12);
        // Nothing to evaluate: NaN means, written as null and read back.
        let none = metrics(&[(r(2.0), absent)], 0.01, 100.0).expect("metrics");
        assert_eq!(none.count, 0);
        let text = serde_json::to_string(&none).expect("json");
        assert!(text.contains("\"ade\":null"), "{text}");
        let back: Metrics = serde_json::from_str(&text).expect("reads back");
        assert!(back.ade.is_nan() && back.skipped.len() == 1);
        // An absent prediction is an error, not a skip.
        let pred = ScalarRange::absent("mass", "kg", None, "no value".into());
        assert!(metrics(&[(pred, r(1.0))], 0.01, 100.0).is_err());
    }

    #[test]
    fn non_positive_truth_is_an_error() {
        assert!(metrics(&[(r(1.0), r(0.0))], 0.01, 100.0).is_err());
    }
}
