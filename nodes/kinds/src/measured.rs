//! `measured`: a value the user measured (weighed the object, read a durometer), to evaluate
//! predictions against when the dataset carries no ground truth.

use crate::artifacts::types;
use n2p_engine::{NodeContext, Outputs};
use n2p_engine::{NodeError, NodeKind, NodeSchema, ParamType, Value};

use crate::artifacts::ScalarRange;

pub struct Measured {
    schema: NodeSchema,
}

impl Measured {
    pub fn new() -> Self {
        let schema = NodeSchema::new("measured", 1, "A measured value (with an optional tolerance) to evaluate predictions against.")
            .param("property", ParamType::Str, Some(Value::Str("mass".into())), "what was measured")
            .param("unit", ParamType::Str, Some(Value::Str("kg".into())), "its unit")
            .param("value", ParamType::float(), None, "the measured value")
            .param("tolerance", ParamType::Float { min: Some(0.0), max: None }, Some(Value::Float(0.0)), "± this much around the value")
            .param("object", ParamType::Str, Some(Value::Str(String::new())), "the object's name, if any")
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
        let value = ctx.f64_param("value")?;
        let tol = ctx.f64_param("tolerance")?;
        let object = ctx.str_param("object")?;
        let out = ScalarRange {
            format: ScalarRange::FORMAT,
            property: ctx.str_param("property")?.to_string(),
            unit: ctx.str_param("unit")?.to_string(),
            low: value - tol,
            high: value + tol,
            object: (!object.is_empty()).then(|| object.to_string()),
            method: Some("measured".into()),
            absent: None,
        };
        Ok(Outputs::from([("value".to_string(), out.to_bytes())]))
    }
}
