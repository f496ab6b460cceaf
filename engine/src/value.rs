//! Parameter values and types, and their canonical encoding for cache keys.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// A parameter value after validation against its declared type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Value {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    List(Vec<Value>),
}

impl Value {
    /// The value's shape in words, for type errors.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::Bool(_) => "a boolean",
            Value::Int(_) => "an integer",
            Value::Float(_) => "a float",
            Value::Str(_) => "a string",
            Value::List(_) => "a list",
        }
    }

    /// Bytes that identify the value in a cache key: typed, length-prefixed, and independent of
    /// how the value was written (`1.0`, `1.`, `1e0` and, for a float parameter, `1` agree; `-0.0`
    /// equals `0.0`).
    pub fn canonical_bytes(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => {
                out.push(b'b');
                out.push(u8::from(*b));
            }
            Value::Int(i) => {
                out.push(b'i');
                out.extend_from_slice(&i.to_le_bytes());
            }
            Value::Float(f) => {
                out.push(b'f');
                let f = if *f == 0.0 { 0.0 } else { *f };
                out.extend_from_slice(&f.to_bits().to_le_bytes());
            }
            Value::Str(s) => {
                out.push(b's');
                out.extend_from_slice(&(s.len() as u64).to_le_bytes());
                out.extend_from_slice(s.as_bytes());
            }
            Value::List(items) => {
                out.push(b'l');
                out.extend_from_slice(&(items.len() as u64).to_le_bytes());
                for item in items {
                    item.canonical_bytes(out);
                }
            }
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            _ => None,
        }
    }

    pub fn as_bool(&self) -> Option<bool> {
        match self {
            Value::Bool(b) => Some(*b),
            _ => None,
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Bool(b) => write!(f, "{b}"),
            Value::Int(i) => write!(f, "{i}"),
            Value::Float(x) => write!(f, "{x:?}"),
            Value::Str(s) => write!(f, "{s:?}"),
            Value::List(items) => {
                write!(f, "[")?;
                for (i, item) in items.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{item}")?;
                }
                write!(f, "]")
            }
        }
    }
}

/// The declared type of a parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum ParamType {
    Bool,
    Int {
        min: Option<i64>,
        max: Option<i64>,
    },
    Float {
        min: Option<f64>,
        max: Option<f64>,
    },
    Str,
    /// One of a fixed set of strings.
    Choice {
        options: Vec<String>,
    },
    /// A file-system path, resolved against the graph file's folder. Paths never enter cache
    /// keys, so only `volatile` kinds (which read and hash what the path names) may take one.
    Path,
    List {
        item: Box<ParamType>,
    },
}

impl ParamType {
    /// Checks a value's shape against this type, converting where the meaning is unambiguous
    /// (an integer for a float parameter), then its range.
    pub fn coerce(&self, v: &Value) -> Result<Value, String> {
        let out = match (self, v) {
            (ParamType::Bool, Value::Bool(_)) => v.clone(),
            (ParamType::Int { .. }, Value::Int(_)) => v.clone(),
            (ParamType::Float { .. }, Value::Float(_)) => v.clone(),
            (ParamType::Float { .. }, Value::Int(i)) => Value::Float(*i as f64),
            (ParamType::Str | ParamType::Path | ParamType::Choice { .. }, Value::Str(_)) => v.clone(),
            (ParamType::List { item }, Value::List(items)) => Value::List(items.iter().map(|i| item.coerce(i)).collect::<Result<_, _>>()?),
            _ => return Err(format!("expected {}, found {}", self.name(), v.kind())),
        };
        self.check_range(&out)?;
        Ok(out)
    }

    pub fn int() -> Self {
        ParamType::Int { min: None, max: None }
    }

    pub fn float() -> Self {
        ParamType::Float { min: None, max: None }
    }

    pub fn float_in(min: f64, max: f64) -> Self {
        ParamType::Float { min: Some(min), max: Some(max) }
    }

    pub fn int_at_least(min: i64) -> Self {
        ParamType::Int { min: Some(min), max: None }
    }

    /// The name users see in schemas and errors.
    pub fn name(&self) -> String {
        match self {
            ParamType::Bool => "bool".into(),
            ParamType::Int { .. } => "int".into(),
            ParamType::Float { .. } => "float".into(),
            ParamType::Str => "string".into(),
            ParamType::Choice { options } => format!("one of {}", options.join(" | ")),
            ParamType::Path => "path".into(),
            ParamType::List { item } => format!("list of {}", item.name()),
        }
    }

    /// The declared range, for schema listings: `[1, ..]`, `[0.0, 1.0]`.
    pub fn range(&self) -> Option<String> {
        fn show<T: fmt::Debug>(v: &Option<T>) -> String {
            v.as_ref().map_or("..".into(), |v| format!("{v:?}"))
        }
        match self {
            ParamType::Int { min, max } if min.is_some() || max.is_some() => Some(format!("[{}, {}]", show(min), show(max))),
            ParamType::Float { min, max } if min.is_some() || max.is_some() => Some(format!("[{}, {}]", show(min), show(max))),
            _ => None,
        }
    }

    /// Checks a value's range or options (its shape has already been checked).
    pub fn check_range(&self, value: &Value) -> Result<(), String> {
        match (self, value) {
            (ParamType::Int { min, max }, Value::Int(v)) if (min.is_some_and(|m| *v < m) || max.is_some_and(|m| *v > m)) => {
                return Err(format!("{v} is outside the allowed range {}", self.range().unwrap_or_default()));
            }
            (ParamType::Float { min, max }, Value::Float(v)) if (min.is_some_and(|m| *v < m) || max.is_some_and(|m| *v > m)) => {
                return Err(format!("{v:?} is outside the allowed range {}", self.range().unwrap_or_default()));
            }
            (ParamType::Choice { options }, Value::Str(s)) if !options.contains(s) => {
                return Err(format!("`{s}` is not one of {}", options.join(", ")));
            }
            (ParamType::List { item }, Value::List(items)) => {
                for v in items {
                    item.check_range(v)?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// Canonical bytes of a parameter map: sorted by name, so key order in the file cannot matter.
pub fn canonical_params(params: &BTreeMap<String, Value>) -> Vec<u8> {
    let mut out = Vec::new();
    for (name, value) in params {
        out.extend_from_slice(&(name.len() as u64).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        value.canonical_bytes(&mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_spelling_and_sign_of_zero_do_not_change_bytes() {
        let mut a = Vec::new();
        let mut b = Vec::new();
        Value::Float(1.0).canonical_bytes(&mut a);
        Value::Float("1e0".parse().expect("f64")).canonical_bytes(&mut b);
        assert_eq!(a, b);
        let (mut z, mut nz) = (Vec::new(), Vec::new());
        Value::Float(0.0).canonical_bytes(&mut z);
        Value::Float(-0.0).canonical_bytes(&mut nz);
        assert_eq!(z, nz);
    }

    #[test]
    fn types_are_distinguished() {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        Value::Int(1).canonical_bytes(&mut a);
        Value::Float(1.0).canonical_bytes(&mut b);
        assert_ne!(a, b);
        let (mut s1, mut s2) = (Vec::new(), Vec::new());
        Value::List(vec![Value::Str("ab".into()), Value::Str("c".into())]).canonical_bytes(&mut s1);
        Value::List(vec![Value::Str("a".into()), Value::Str("bc".into())]).canonical_bytes(&mut s2);
        assert_ne!(s1, s2);
    }

    #[test]
    fn ranges_are_checked() {
        assert!(ParamType::float_in(0.0, 1.0).check_range(&Value::Float(1.5)).is_err());
        assert!(ParamType::int_at_least(1).check_range(&Value::Int(0)).is_err());
        assert!(ParamType::int_at_least(1).check_range(&Value::Int(5)).is_ok());
        let choice = ParamType::Choice { options: vec!["cpu".into(), "gpu".into()] };
        assert!(choice.check_range(&Value::Str("tpu".into())).is_err());
    }
}
