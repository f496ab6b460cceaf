//! Shorthands for parameter defaults in schemas.

use n2p_engine::Value;

pub(crate) fn int(v: i64) -> Option<Value> {
    Some(Value::Int(v))
}

pub(crate) fn float(v: f64) -> Option<Value> {
    Some(Value::Float(v))
}

pub(crate) fn string(v: &str) -> Option<Value> {
    Some(Value::Str(v.into()))
}
