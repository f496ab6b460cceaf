//! The registry: every node kind by name, built-in Rust kinds and wasm plugin kinds alike.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

use crate::Digest;
use crate::kind::NodeKind;
use crate::schema::{Determinism, NodeSchema};
use crate::value::ParamType;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RegistryError {
    #[error("node kind `{0}` is registered twice")]
    Duplicate(String),
    #[error("node kind `{kind}` takes path parameter `{param}` but is not volatile; paths never enter cache keys")]
    PathInCachedKind { kind: String, param: String },
    #[error("node kind `{kind}`: default of parameter `{param}` does not fit its type: {reason}")]
    BadDefault { kind: String, param: String, reason: String },
}

/// All known node kinds, by name.
#[derive(Default, Clone)]
pub struct Registry {
    kinds: BTreeMap<String, Arc<dyn NodeKind>>,
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn register(&mut self, kind: Arc<dyn NodeKind>) -> Result<(), RegistryError> {
        let schema = kind.schema();
        for p in &schema.params {
            if matches!(p.ty, ParamType::Path) && !matches!(schema.determinism, Determinism::Volatile | Determinism::Sink) {
                return Err(RegistryError::PathInCachedKind { kind: schema.kind.clone(), param: p.name.clone() });
            }
            if let Some(d) = &p.default {
                p.ty.coerce(d).map_err(|reason| RegistryError::BadDefault { kind: schema.kind.clone(), param: p.name.clone(), reason })?;
            }
        }
        if self.kinds.contains_key(&schema.kind) {
            return Err(RegistryError::Duplicate(schema.kind.clone()));
        }
        self.kinds.insert(schema.kind.clone(), kind);
        Ok(())
    }

    pub fn get(&self, kind: &str) -> Option<&Arc<dyn NodeKind>> {
        self.kinds.get(kind)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.kinds.keys().map(String::as_str)
    }

    pub fn schemas(&self) -> impl Iterator<Item = &NodeSchema> {
        self.kinds.values().map(|k| k.schema())
    }

    /// A digest of every schema, so a change of registry (a new kind version, a rebuilt plugin)
    /// invalidates in-memory plans.
    pub fn fingerprint(&self) -> Digest {
        let mut h = blake3::Hasher::new();
        for s in self.schemas() {
            h.update(s.kind.as_bytes());
            h.update(&s.version.to_le_bytes());
            if let Some(d) = &s.implementation {
                h.update(&d.0);
            }
        }
        Digest(*h.finalize().as_bytes())
    }
}

impl fmt::Debug for Registry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.kinds.keys()).finish()
    }
}
