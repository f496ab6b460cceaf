//! `evaluate_points`: a per-point property field against a synthetic scene's per-point truth.

use crate::artifacts::PointMetrics;

use crate::artifacts::SceneArtifact;
use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::metrics::pra;

/// Each true point takes the prediction (range centre) of its nearest field point, if within
/// `max_distance`; PRA and the mean absolute error are over the matched points.
pub fn point_metrics(
    truth: &[([f64; 3], f64)],
    field_positions: &[[f32; 3]],
    predicted: &[f64],
    max_distance: f64,
) -> (usize, usize, Option<f64>, Option<f64>) {
    let knn = n2p_scene::geometry::pointcloud::Knn::new(field_positions);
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

kind_params! {
    pub struct Params {
        /// a true point is matched to its nearest field point within this distance (world units, metres)
        max_distance: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.02))),
    }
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
        .params::<Params>()
        .input("field", types::PROPERTY_FIELD, "a per-point property field in world space (friction, hardness, density)")
        .input("scene", types::SCENE, "the scene, with per-point truth in its ground_truth.json")
        .output("metrics", types::POINT_METRICS, "count, PRA and mean absolute error (JSON)");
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
        let p: Params = ctx.typed()?;
        let field = crate::artifacts::PropertyField::from_artifact(ctx.input("field")?)?;
        let scene = n2p_scene::Scene::from_artifact(ctx.input("scene")?)?;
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
            let (count, unmatched, pra, mae) = point_metrics(&truth, &field.positions, &predicted, p.max_distance);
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

    use n2p_engine::{Artifact, Value};

    use crate::artifacts::{SceneArtifact, types};
    use crate::ground_truth::GroundTruthKind;
    use crate::test_support::{artifact, run};

    /// The node on the synthetic table (oak top, steel legs): a field holding the true friction at
    /// the true points scores PRA 1 and no error; the reciprocal scores PRA 0; a scene without
    /// per-point truth is absent.
    #[test]
    fn evaluate_points_scores_a_field_against_the_scenes_truth() {
        let d = tempfile::tempdir().expect("tmp");
        n2p_scene::testing::small_scene("table.ron", d.path(), 4, 48).expect("synthetic scene");
        let scene = n2p_scene::nerfstudio::load(d.path(), &Default::default()).expect("loads");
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
        let scene_art = artifact(types::SCENE, scene.to_bytes().expect("bytes"));
        let score = |f: &dyn Fn(f64) -> f64, scene: &Artifact| -> super::PointMetrics {
            let out = run(
                &super::EvaluatePoints::new(),
                &[],
                vec![("field", artifact(types::PROPERTY_FIELD, field(f))), ("scene", scene.clone())],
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
        let bare =
            artifact(types::SCENE, n2p_scene::nerfstudio::load(d.path(), &Default::default()).expect("loads").to_bytes().expect("bytes"));
        let none = score(&|v| v, &bare);
        assert!(none.absent.is_some_and(|a| a.contains("no per-point friction truth")) && none.count == 0);
        let skip = run(&GroundTruthKind::new(), &[], vec![("scene", bare.clone())]).expect("skips");
        let m = crate::artifacts::ScalarRange::from_artifact(&artifact(types::SCALAR_RANGE, skip["mass"].clone()), "truth").expect("range");
        assert!(m.absent.is_some_and(|a| a.contains("has no ground-truth mass")));
        let err = run(&GroundTruthKind::new(), &[("when_missing", Value::Str("error".into()))], vec![("scene", bare)]).expect_err("fails");
        assert!(err.to_string().contains("has no ground-truth mass"), "{err}");
    }
}
