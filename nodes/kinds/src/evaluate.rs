//! `evaluate`: the paper's metrics over predicted and true values (see [`crate::metrics`]).
//! Objects whose true value is absent (a scene without ground truth) are skipped and listed, so
//! one pipeline serves scenes with and without ground truth.

use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::{Geometry, ScalarRange};
use crate::metrics::{MetricOptions, metrics_csv, metrics_with};

kind_params! {
    pub struct Params {
        /// predictions below this are raised to it (mass: 0.01 kg)
        clamp_low: f64 = (ParamType::Float { min: Some(f64::MIN_POSITIVE), max: None }, Some(Value::Float(0.01))),
        /// predictions above this are lowered to it (mass: 100 kg)
        clamp_high: f64 = (ParamType::Float { min: Some(f64::MIN_POSITIVE), max: None }, Some(Value::Float(100.0))),
        /// the interval score scores each range as meant to hold the truth with probability 1 - alpha (0.2: 80%)
        interval_alpha: f64 = (ParamType::Float { min: Some(0.001), max: Some(0.999) }, Some(Value::Float(crate::metrics::INTERVAL_ALPHA))),
    }
}

pub struct Evaluate {
    schema: NodeSchema,
}

impl Evaluate {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "evaluate",
            3,
            "ADE, ALDE, APE and MnRE of predictions against true values (the paper's metrics), the ranges' coverage, mean log10 width and interval score, and, where geometries are wired, the geometry errors (surface area, enclosed and material volume, and the mass the measured geometry gives with the true materials); objects without a true value are skipped and listed.",
        )
            .params::<Params>()
            .many_input("predictions", types::SCALAR_RANGE, "predicted values, one per object")
            .many_input("truths", types::SCALAR_RANGE, "true values, in the same order")
            .many_input("geometry", types::GEOMETRY, "optional: the geometry each prediction measured (integrate's `geometry`), in the same order")
            .many_input("truth_geometry", types::GEOMETRY, "optional: the true geometry (ground_truth's `geometry`), in the same order")
            .output("metrics", types::METRICS, "per-object and mean metrics (JSON)")
            .output("table", types::TEXT, "the same as CSV: one row per object and the means");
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
        let p: Params = ctx.typed()?;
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
        let lo = p.clamp_low;
        let hi = p.clamp_high;
        if lo > hi {
            return Err(NodeError::failed(format!("clamp_low {lo} is above clamp_high {hi}")));
        }
        let measured = ctx.inputs_of("geometry");
        let true_geometry = ctx.inputs_of("truth_geometry");
        if measured.len() != true_geometry.len() || (!measured.is_empty() && measured.len() != pairs.len()) {
            return Err(NodeError::failed_with_help(
                format!("{} measured and {} true geometries for {} predictions", measured.len(), true_geometry.len(), pairs.len()),
                "wire both `geometry` and `truth_geometry`, one per prediction in the same order, or neither",
            ));
        }
        let mut geometry = Vec::with_capacity(measured.len());
        for (k, (g, t)) in measured.iter().zip(true_geometry.iter()).enumerate() {
            geometry
                .push((Geometry::from_artifact(g, &format!("geometry {k}"))?, Geometry::from_artifact(t, &format!("true geometry {k}"))?));
        }
        let options = MetricOptions { clamp_low: lo, clamp_high: hi, alpha: p.interval_alpha };
        let m = metrics_with(&pairs, &geometry, options).map_err(NodeError::failed)?;
        for s in &m.skipped {
            ctx.note(format!("{}: not evaluated ({})", s.object.as_deref().unwrap_or("an object"), s.reason));
        }
        let bytes = serde_json::to_vec_pretty(&m).map_err(|e| NodeError::failed(format!("serialising metrics: {e}")))?;
        Ok(Outputs::from([("metrics".to_string(), bytes), ("table".to_string(), metrics_csv(&m).into_bytes())]))
    }
}
