//! Cache keys. A node's key is a digest of everything its output may depend on, and of nothing
//! else: no paths, no clocks, no thread counts. See docs/caching.md.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::Digest;
use crate::graph::ResolvedGraph;
use crate::kind::NodeKind;
use crate::schema::NodeSchema;
use crate::value::{ParamType, Value, canonical_params};

/// Bumped when the key layout below changes; every old entry then misses.
pub const KEY_SCHEMA_VERSION: u32 = 1;

/// The parts a key is computed from, kept so `explain` can say what changed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyComponents {
    pub key_schema: u32,
    pub kind: String,
    pub kind_version: u32,
    pub implementation: Option<Digest>,
    /// Parameters that enter the key (every declared parameter but paths), by name.
    pub params: BTreeMap<String, Value>,
    /// Content digests of the inputs, by port, in wiring order.
    pub inputs: BTreeMap<String, Vec<Digest>>,
    /// What the kind derives from its parameters (the prompt text it sends), by name; see
    /// [`NodeKind::derived_key_inputs`]. Empty for most kinds, and then not hashed, so their keys
    /// are what they were before derived inputs existed.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub derived: BTreeMap<String, String>,
}

/// The key components of a node of `kind` with these parameters and input digests: the one key
/// derivation, used by planning and execution alike.
pub fn for_node(kind: &dyn NodeKind, params: &BTreeMap<String, Value>, inputs: BTreeMap<String, Vec<Digest>>) -> KeyComponents {
    let mut c = KeyComponents::new(kind.schema(), params, inputs);
    c.derived = kind.derived_key_inputs(params);
    c
}

impl KeyComponents {
    /// The components from a schema alone, without the kind's derived inputs: for tests and
    /// records. A node's key comes from [`for_node`].
    pub fn new(schema: &NodeSchema, params: &BTreeMap<String, Value>, inputs: BTreeMap<String, Vec<Digest>>) -> Self {
        let params = params
            .iter()
            .filter(|(name, _)| !schema.find_param(name).is_some_and(|p| is_path(&p.ty)))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Self {
            key_schema: KEY_SCHEMA_VERSION,
            kind: schema.kind.clone(),
            kind_version: schema.version,
            implementation: schema.implementation,
            params,
            inputs,
            derived: BTreeMap::new(),
        }
    }

    pub fn key(&self) -> Digest {
        let mut h = blake3::Hasher::new();
        h.update(b"n2p-key\0");
        h.update(&self.key_schema.to_le_bytes());
        h.update(&(self.kind.len() as u64).to_le_bytes());
        h.update(self.kind.as_bytes());
        h.update(&self.kind_version.to_le_bytes());
        match &self.implementation {
            Some(d) => {
                h.update(&[1]);
                h.update(&d.0);
            }
            None => {
                h.update(&[0]);
            }
        }
        h.update(&canonical_params(&self.params));
        for (port, digests) in &self.inputs {
            h.update(&(port.len() as u64).to_le_bytes());
            h.update(port.as_bytes());
            h.update(&(digests.len() as u64).to_le_bytes());
            for d in digests {
                h.update(&d.0);
            }
        }
        if !self.derived.is_empty() {
            h.update(b"derived\0");
            for (name, text) in &self.derived {
                h.update(&(name.len() as u64).to_le_bytes());
                h.update(name.as_bytes());
                h.update(&(text.len() as u64).to_le_bytes());
                h.update(text.as_bytes());
            }
        }
        Digest(*h.finalize().as_bytes())
    }

    /// What differs between an earlier key's components and these.
    pub fn changes_since(&self, old: &KeyComponents) -> Vec<Change> {
        let mut out = Vec::new();
        if old.key_schema != self.key_schema {
            out.push(Change::KeySchema { old: old.key_schema, new: self.key_schema });
        }
        if old.kind != self.kind || old.kind_version != self.kind_version {
            out.push(Change::Kind {
                old: format!("{} v{}", old.kind, old.kind_version),
                new: format!("{} v{}", self.kind, self.kind_version),
            });
        }
        if old.implementation != self.implementation {
            out.push(Change::Implementation { old: old.implementation, new: self.implementation });
        }
        for (name, new) in &self.params {
            match old.params.get(name) {
                Some(o) if o == new => {}
                o => out.push(Change::Param { name: name.clone(), old: o.cloned(), new: Some(new.clone()) }),
            }
        }
        for (name, o) in &old.params {
            if !self.params.contains_key(name) {
                out.push(Change::Param { name: name.clone(), old: Some(o.clone()), new: None });
            }
        }
        for (port, new) in &self.inputs {
            if old.inputs.get(port) != Some(new) {
                out.push(Change::Input { port: port.clone(), old: old.inputs.get(port).cloned().unwrap_or_default(), new: new.clone() });
            }
        }
        for (port, o) in &old.inputs {
            if !self.inputs.contains_key(port) {
                out.push(Change::Input { port: port.clone(), old: o.clone(), new: Vec::new() });
            }
        }
        let names: std::collections::BTreeSet<&String> = self.derived.keys().chain(old.derived.keys()).collect();
        for name in names {
            let (o, n) = (old.derived.get(name), self.derived.get(name));
            if o != n {
                out.push(Change::Derived {
                    name: name.clone(),
                    old: o.map(|t| short_text_digest(t)),
                    new: n.map(|t| short_text_digest(t)),
                });
            }
        }
        out
    }
}

/// The name of a volatile node's or a sink's file fingerprints on this machine: its key and the
/// paths it reads or writes (which keys leave out, so that a re-run elsewhere still hits).
pub fn stamp_key(key: &Digest, schema: &NodeSchema, params: &BTreeMap<String, Value>) -> Digest {
    let mut bytes = format!("n2p-stamps 1\n{}\n", key.hex()).into_bytes();
    for (name, value) in params {
        if schema.find_param(name).is_some_and(|p| is_path(&p.ty)) {
            bytes.extend_from_slice(name.as_bytes());
            bytes.push(b'=');
            value.canonical_bytes(&mut bytes);
            bytes.push(b'\n');
        }
    }
    Digest::of(&bytes)
}

fn is_path(ty: &ParamType) -> bool {
    match ty {
        ParamType::Path => true,
        ParamType::List { item } => is_path(item),
        _ => false,
    }
}

/// One difference between two keys' components.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "what", rename_all = "snake_case")]
pub enum Change {
    KeySchema {
        old: u32,
        new: u32,
    },
    Kind {
        old: String,
        new: String,
    },
    Implementation {
        old: Option<Digest>,
        new: Option<Digest>,
    },
    Param {
        name: String,
        old: Option<Value>,
        new: Option<Value>,
    },
    Input {
        port: String,
        old: Vec<Digest>,
        new: Vec<Digest>,
    },
    /// A derived input (the prompt text sent) changed; old and new are short digests of the text.
    Derived {
        name: String,
        old: Option<String>,
        new: Option<String>,
    },
}

fn short_text_digest(text: &str) -> String {
    Digest::of(text.as_bytes()).short()
}

impl fmt::Display for Change {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn opt(v: &Option<Value>) -> String {
            v.as_ref().map_or("(unset)".into(), |v| v.to_string())
        }
        fn digests(d: &[Digest]) -> String {
            if d.is_empty() {
                return "(none)".into();
            }
            d.iter().map(Digest::short).collect::<Vec<_>>().join(",")
        }
        match self {
            Change::KeySchema { old, new } => {
                write!(f, "the cache key schema changed (v{old} -> v{new})")
            }
            Change::Kind { old, new } => write!(f, "the node kind changed ({old} -> {new})"),
            Change::Implementation { old, new } => write!(
                f,
                "the plugin implementing it changed ({} -> {})",
                old.map_or("built-in".into(), |d| d.short()),
                new.map_or("built-in".into(), |d| d.short())
            ),
            Change::Param { name, old, new } => write!(f, "parameter `{name}` changed: {} -> {}", opt(old), opt(new)),
            Change::Input { port, old, new } => write!(f, "input `{port}` changed: {} -> {}", digests(old), digests(new)),
            Change::Derived { name, old, new } => {
                write!(f, "the {name} changed (text {} -> {})", old.as_deref().unwrap_or("(none)"), new.as_deref().unwrap_or("(none)"))
            }
        }
    }
}

/// Change descriptions, naming the producer of a changed input.
pub fn describe_changes(changes: &[Change], i: usize, graph: &ResolvedGraph) -> String {
    let node = &graph.nodes[i];
    changes
        .iter()
        .map(|c| match c {
            Change::Input { port, .. } => {
                let producers: Vec<String> = node
                    .inputs
                    .get(port)
                    .map(|refs| refs.iter().map(|r| format!("`{}`", graph.nodes[r.node].id)).collect())
                    .unwrap_or_default();
                if producers.is_empty() { c.to_string() } else { format!("input `{port}` has new content from {}", producers.join(", ")) }
            }
            other => other.to_string(),
        })
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::Determinism;

    fn schema() -> NodeSchema {
        NodeSchema::new("k", 1, "")
            .param("a", ParamType::float(), None, "")
            .param("p", ParamType::Path, None, "")
            .determinism(Determinism::Volatile)
    }

    #[test]
    fn key_ignores_param_order_and_paths_but_not_values() {
        let s = schema();
        let mut p1 = BTreeMap::new();
        p1.insert("a".to_string(), Value::Float(1.0));
        p1.insert("p".to_string(), Value::Str("/home/me/x".into()));
        let mut p2 = BTreeMap::new();
        p2.insert("p".to_string(), Value::Str("/other/place".into()));
        p2.insert("a".to_string(), Value::Float(1.0));
        let k1 = KeyComponents::new(&s, &p1, BTreeMap::new());
        let k2 = KeyComponents::new(&s, &p2, BTreeMap::new());
        assert_eq!(k1.key(), k2.key());
        p2.insert("a".to_string(), Value::Float(1.5));
        let k3 = KeyComponents::new(&s, &p2, BTreeMap::new());
        assert_ne!(k1.key(), k3.key());
        let changes = k3.changes_since(&k1);
        assert_eq!(changes, vec![Change::Param { name: "a".into(), old: Some(Value::Float(1.0)), new: Some(Value::Float(1.5)) }]);
        assert_eq!(changes[0].to_string(), "parameter `a` changed: 1.0 -> 1.5");
    }

    #[test]
    fn inputs_kind_version_and_implementation_enter_the_key() {
        let s = schema();
        let p = BTreeMap::from([("a".to_string(), Value::Float(1.0))]);
        let base = KeyComponents::new(&s, &p, BTreeMap::from([("x".to_string(), vec![Digest::of(b"1")])]));
        let other_input = KeyComponents::new(&s, &p, BTreeMap::from([("x".to_string(), vec![Digest::of(b"2")])]));
        assert_ne!(base.key(), other_input.key());
        let mut s2 = s.clone();
        s2.version = 2;
        assert_ne!(base.key(), KeyComponents::new(&s2, &p, base.inputs.clone()).key());
        let mut s3 = s.clone();
        s3.implementation = Some(Digest::of(b"plugin"));
        let k3 = KeyComponents::new(&s3, &p, base.inputs.clone());
        assert_ne!(base.key(), k3.key());
        assert!(matches!(k3.changes_since(&base)[0], Change::Implementation { .. }));
    }

    #[test]
    fn derived_inputs_enter_the_key_only_when_a_kind_has_them() {
        let s = schema();
        let p = BTreeMap::from([("a".to_string(), Value::Float(1.0))]);
        let plain = KeyComponents::new(&s, &p, BTreeMap::new());
        let mut sent = plain.clone();
        sent.derived.insert("prompt sent".into(), "system: give me 5 materials".into());
        let mut edited = sent.clone();
        edited.derived.insert("prompt sent".into(), "system: give me 5 materials, briefly".into());
        assert_ne!(plain.key(), sent.key());
        assert_ne!(sent.key(), edited.key());
        let changes = edited.changes_since(&sent);
        assert_eq!(changes.len(), 1);
        assert!(changes[0].to_string().starts_with("the prompt sent changed (text "), "{}", changes[0]);
        // Components recorded before derived inputs existed read back as having none.
        let old: KeyComponents =
            serde_json::from_str(&serde_json::to_string(&plain).expect("json").replace(",\"derived\":{}", "")).expect("parses");
        assert_eq!(old.key(), plain.key());
    }
}
