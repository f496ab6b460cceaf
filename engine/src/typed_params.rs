//! A kind's parameters declared once, as a struct ([`kind_params!`]): the schema's parameter
//! list, the values a run uses and those `derived_key_inputs` sees all come from it, so a kind
//! never reads a parameter by a string name and renaming a field renames the parameter
//! everywhere at once (a graph naming the old one fails `graph check`).

use std::collections::BTreeMap;

use crate::kind::NodeError;
use crate::schema::ParamSpec;
use crate::value::Value;

/// Parameters declared by [`kind_params!`].
pub trait KindParams: Sized {
    /// The parameters as the schema lists them, in declaration order.
    fn specs() -> Vec<ParamSpec>;

    /// The typed values from a node's parameter map (which resolution has already checked
    /// against [`KindParams::specs`] and filled with defaults).
    fn from_values(values: &BTreeMap<String, Value>) -> Result<Self, NodeError>;
}

/// A Rust type a parameter's [`Value`] converts to.
pub trait ParamValue: Sized {
    fn from_value(v: &Value) -> Option<Self>;
}

impl ParamValue for i64 {
    fn from_value(v: &Value) -> Option<Self> {
        v.as_i64()
    }
}

impl ParamValue for f64 {
    fn from_value(v: &Value) -> Option<Self> {
        v.as_f64()
    }
}

impl ParamValue for bool {
    fn from_value(v: &Value) -> Option<Self> {
        v.as_bool()
    }
}

impl ParamValue for String {
    fn from_value(v: &Value) -> Option<Self> {
        v.as_str().map(str::to_string)
    }
}

impl<T: ParamValue> ParamValue for Vec<T> {
    fn from_value(v: &Value) -> Option<Self> {
        match v {
            Value::List(items) => items.iter().map(T::from_value).collect(),
            _ => None,
        }
    }
}

/// One field's value, or a failure naming the parameter (a kind run outside a resolved graph).
pub fn field<T: ParamValue>(values: &BTreeMap<String, Value>, name: &str) -> Result<T, NodeError> {
    let v = values.get(name).ok_or_else(|| NodeError::failed(format!("parameter `{name}` is missing")))?;
    T::from_value(v).ok_or_else(|| NodeError::failed(format!("parameter `{name}` has the wrong type ({})", v.kind())))
}

/// The text of a field's doc comment lines, joined.
pub fn doc_text(lines: &[&str]) -> String {
    lines.iter().map(|l| l.trim()).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}

/// Declares a kind's parameters as a struct implementing [`KindParams`]. Each field's doc
/// comment is the parameter's doc; its name is the parameter's name; after `=` come its
/// [`ParamType`](crate::ParamType) and its default (`Option<Value>`, `None`: required). Groups
/// of parameters several kinds share are included with `include { field: Type }`.
///
/// ```ignore
/// kind_params! {
///     pub struct Params {
///         /// how many materials
///         k: i64 = (ParamType::int_at_least(0), Some(Value::Int(0))),
///     }
///     include { provider: ProviderParams }
/// }
/// ```
#[macro_export]
macro_rules! kind_params {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $( $(#[doc = $doc:literal])* $field:ident : $ty:ty = ($pty:expr, $default:expr) ),* $(,)?
        }
        $( include { $( $ifield:ident : $ity:ty ),* $(,)? } )?
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        $vis struct $name {
            $( pub $field: $ty, )*
            $( $( pub $ifield: $ity, )* )?
        }

        impl $crate::typed_params::KindParams for $name {
            fn specs() -> Vec<$crate::ParamSpec> {
                #[allow(unused_mut)]
                let mut specs = vec![
                    $( $crate::ParamSpec {
                        name: stringify!($field).to_string(),
                        ty: $pty,
                        default: $default,
                        doc: $crate::typed_params::doc_text(&[$($doc),*]),
                    }, )*
                ];
                $( $( specs.extend(<$ity as $crate::typed_params::KindParams>::specs()); )* )?
                specs
            }

            fn from_values(values: &std::collections::BTreeMap<String, $crate::Value>) -> Result<Self, $crate::NodeError> {
                Ok(Self {
                    $( $field: $crate::typed_params::field(values, stringify!($field))?, )*
                    $( $( $ifield: <$ity as $crate::typed_params::KindParams>::from_values(values)?, )* )?
                })
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ParamType;

    kind_params! {
        struct Inner {
            /// a flag
            on: bool = (ParamType::Bool, Some(Value::Bool(true))),
        }
    }

    kind_params! {
        struct Outer {
            /// how many,
            /// at least one
            count: i64 = (ParamType::int_at_least(1), Some(Value::Int(3))),
            /// a required name
            name: String = (ParamType::Str, None),
            /// the box
            corners: Vec<f64> = (ParamType::List { item: Box::new(ParamType::float()) }, Some(Value::List(Vec::new()))),
        }
        include { inner: Inner }
    }

    #[test]
    fn the_struct_gives_the_schema_its_parameters_in_order_with_their_docs() {
        let specs = Outer::specs();
        let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["count", "name", "corners", "on"]);
        assert_eq!(specs[0].doc, "how many, at least one");
        assert_eq!(specs[0].default, Some(Value::Int(3)));
        assert_eq!(specs[1].default, None);
        assert_eq!(specs[3].ty, ParamType::Bool);
    }

    #[test]
    fn values_are_read_back_typed_and_a_missing_or_mistyped_one_names_itself() {
        let mut values = BTreeMap::from([
            ("count".to_string(), Value::Int(5)),
            ("name".to_string(), Value::Str("x".into())),
            ("corners".to_string(), Value::List(vec![Value::Float(1.0), Value::Int(2)])),
            ("on".to_string(), Value::Bool(false)),
        ]);
        let p = Outer::from_values(&values).expect("typed");
        assert_eq!((p.count, p.name.as_str(), p.corners.clone(), p.inner.on), (5, "x", vec![1.0, 2.0], false));
        values.insert("count".into(), Value::Str("five".into()));
        assert!(Outer::from_values(&values).is_err_and(|e| e.to_string().contains("`count`")));
        values.insert("count".into(), Value::Int(5));
        values.remove("name");
        assert!(Outer::from_values(&values).is_err_and(|e| e.to_string().contains("`name` is missing")));
    }
}
