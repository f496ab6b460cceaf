//! `measured`: a value the user measured (weighed the object, read a durometer), to evaluate
//! predictions against when the dataset carries no ground truth.

use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs, kind_params};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::ScalarRange;

kind_params! {
    pub struct Params {
        /// what was measured
        property: String = (ParamType::Str, Some(Value::Str("mass".into()))),
        /// its unit
        unit: String = (ParamType::Str, Some(Value::Str("kg".into()))),
        /// the measured value
        value: f64 = (ParamType::float(), None),
        /// ± this much around the value
        tolerance: f64 = (ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0))),
        /// the object's name, if any
        object: String = (ParamType::Str, Some(Value::Str(String::new()))),
    }
}

pub struct Measured {
    schema: NodeSchema,
}

impl Measured {
    pub fn new() -> Self {
        let schema = NodeSchema::new("measured", 1, "A measured value (with an optional tolerance) to evaluate predictions against.")
            .params::<Params>()
            .output("value", types::SCALAR_RANGE, "the value as a range [value - tolerance, value + tolerance]");
        Self { schema }
    }
}

impl Default for Measured {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for Measured {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let value = p.value;
        let tol = p.tolerance;
        let object = p.object.as_str();
        let out = ScalarRange {
            format: ScalarRange::FORMAT,
            property: p.property.clone(),
            unit: p.unit.clone(),
            low: value - tol,
            high: value + tol,
            object: (!object.is_empty()).then(|| object.to_string()),
            method: Some("measured".into()),
            absent: None,
        };
        Ok(Outputs::from([("value".to_string(), out.to_bytes())]))
    }
}
