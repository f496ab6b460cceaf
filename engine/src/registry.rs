//! Node kinds: what a kind declares (its schema) and how it runs. Built-in Rust kinds and wasm
//! plugin kinds register in the same [`Registry`].

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

use crate::Digest;
use crate::value::{ParamType, Value};

/// The type of an artifact flowing along an edge. Well-known types are constants; plugins may
/// introduce their own names.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ArtifactType(pub std::borrow::Cow<'static, str>);

impl ArtifactType {
    pub const SCENE: Self = Self::known("scene");
    pub const DATASET: Self = Self::known("dataset");
    pub const RADIANCE_FIELD: Self = Self::known("radiance_field");
    pub const POINT_CLOUD: Self = Self::known("point_cloud");
    pub const DEPTH_MAPS: Self = Self::known("depth_maps");
    pub const FEATURES: Self = Self::known("features");
    pub const CAPTION: Self = Self::known("caption");
    pub const MATERIAL_DICT: Self = Self::known("material_dict");
    pub const PROPERTY_FIELD: Self = Self::known("property_field");
    pub const SCALAR_RANGE: Self = Self::known("scalar_range");
    pub const METRICS: Self = Self::known("metrics");
    pub const REPORT: Self = Self::known("report");
    pub const TEXT: Self = Self::known("text");

    pub const fn known(name: &'static str) -> Self {
        Self(std::borrow::Cow::Borrowed(name))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for ArtifactType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// How far a kind's outputs can be trusted to be reproduced from its key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Determinism {
    /// Same key, same bytes. Cached; evictable, since it can always be recomputed.
    Pure,
    /// Not reproducible (an LLM call, a non-deterministic GPU reduction): the first result is kept
    /// and reused until the key changes or the user passes `--refresh`. GC evicts these last.
    Recorded,
    /// Reads the outside world (files named by a path): runs every time; early cutoff on its
    /// output digest keeps its dependents cached when nothing changed.
    Volatile,
}

impl fmt::Display for Determinism {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Determinism::Pure => "pure",
            Determinism::Recorded => "recorded",
            Determinism::Volatile => "volatile",
        })
    }
}

/// Which scheduler pool a kind runs in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Resource {
    Cpu,
    Gpu,
    Network,
}

impl fmt::Display for Resource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Resource::Cpu => "cpu",
            Resource::Gpu => "gpu",
            Resource::Network => "network",
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamSpec {
    pub name: String,
    #[serde(flatten)]
    pub ty: ParamType,
    /// `None`: the parameter is required.
    pub default: Option<Value>,
    pub doc: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PortSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub ty: ArtifactType,
    pub doc: String,
    /// Input ports only: the port takes any number of artifacts (for example every scene's mass).
    pub many: bool,
    /// Input ports only: the port may be left unconnected.
    pub optional: bool,
}

/// Everything the engine knows about a kind before running it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeSchema {
    pub kind: String,
    /// Bumped whenever the kind's outputs would change for the same inputs; enters the cache key.
    pub version: u32,
    pub doc: String,
    pub params: Vec<ParamSpec>,
    pub inputs: Vec<PortSpec>,
    pub outputs: Vec<PortSpec>,
    pub determinism: Determinism,
    pub resource: Resource,
    /// For plugin kinds, the digest of the component that implements it; enters the cache key.
    pub implementation: Option<Digest>,
}

impl NodeSchema {
    pub fn new(kind: impl Into<String>, version: u32, doc: impl Into<String>) -> Self {
        Self {
            kind: kind.into(),
            version,
            doc: doc.into(),
            params: Vec::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            determinism: Determinism::Pure,
            resource: Resource::Cpu,
            implementation: None,
        }
    }

    pub fn param(mut self, name: &str, ty: ParamType, default: Option<Value>, doc: &str) -> Self {
        self.params.push(ParamSpec { name: name.into(), ty, default, doc: doc.into() });
        self
    }

    pub fn input(mut self, name: &str, ty: ArtifactType, doc: &str) -> Self {
        self.inputs.push(PortSpec { name: name.into(), ty, doc: doc.into(), many: false, optional: false });
        self
    }

    pub fn optional_input(mut self, name: &str, ty: ArtifactType, doc: &str) -> Self {
        self.inputs.push(PortSpec { name: name.into(), ty, doc: doc.into(), many: false, optional: true });
        self
    }

    pub fn many_input(mut self, name: &str, ty: ArtifactType, doc: &str) -> Self {
        self.inputs.push(PortSpec { name: name.into(), ty, doc: doc.into(), many: true, optional: true });
        self
    }

    pub fn output(mut self, name: &str, ty: ArtifactType, doc: &str) -> Self {
        self.outputs.push(PortSpec { name: name.into(), ty, doc: doc.into(), many: false, optional: false });
        self
    }

    pub fn determinism(mut self, d: Determinism) -> Self {
        self.determinism = d;
        self
    }

    pub fn resource(mut self, r: Resource) -> Self {
        self.resource = r;
        self
    }

    pub fn find_param(&self, name: &str) -> Option<&ParamSpec> {
        self.params.iter().find(|p| p.name == name)
    }

    pub fn find_input(&self, name: &str) -> Option<&PortSpec> {
        self.inputs.iter().find(|p| p.name == name)
    }

    pub fn find_output(&self, name: &str) -> Option<&PortSpec> {
        self.outputs.iter().find(|p| p.name == name)
    }
}

/// An artifact handed to a running node.
#[derive(Debug, Clone)]
pub struct Artifact {
    pub ty: ArtifactType,
    pub digest: Digest,
    pub bytes: Arc<[u8]>,
}

/// Why a node failed. Retryable failures (network, out of memory) give exit code 4.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum NodeError {
    #[error("{message}")]
    Failed { message: String, help: Option<String> },
    #[error("{message} (retryable)")]
    Retryable { message: String },
    #[error("cancelled")]
    Cancelled,
}

impl NodeError {
    pub fn failed(message: impl Into<String>) -> Self {
        NodeError::Failed { message: message.into(), help: None }
    }

    pub fn failed_with_help(message: impl Into<String>, help: impl Into<String>) -> Self {
        NodeError::Failed { message: message.into(), help: Some(help.into()) }
    }

    pub fn retryable(message: impl Into<String>) -> Self {
        NodeError::Retryable { message: message.into() }
    }
}

/// Progress a running node reports: `done` of `total` units, with a short message.
pub trait ProgressSink: Send + Sync {
    fn progress(&self, node: &str, done: u64, total: u64, message: &str);
}

/// What a running node sees: its validated parameters, its input artifacts, a cancellation flag
/// and a progress sink. Nodes must not read anything else that could change their output, or
/// they must be declared `volatile`.
pub struct NodeContext<'a> {
    pub node_id: &'a str,
    pub params: &'a BTreeMap<String, Value>,
    pub inputs: &'a BTreeMap<String, Vec<Artifact>>,
    pub(crate) cancel: &'a AtomicBool,
    pub(crate) progress: &'a dyn ProgressSink,
    notes: std::sync::Mutex<Vec<String>>,
}

impl<'a> NodeContext<'a> {
    pub fn new(
        node_id: &'a str,
        params: &'a BTreeMap<String, Value>,
        inputs: &'a BTreeMap<String, Vec<Artifact>>,
        cancel: &'a AtomicBool,
        progress: &'a dyn ProgressSink,
    ) -> Self {
        Self { node_id, params, inputs, cancel, progress, notes: std::sync::Mutex::new(Vec::new()) }
    }

    /// Something the user should know about this result (which provider answered, what was
    /// assumed). Kept with the cached result and shown in every run's summary.
    pub fn note(&self, message: impl Into<String>) {
        self.notes.lock().unwrap_or_else(|p| p.into_inner()).push(message.into());
    }

    pub fn take_notes(&self) -> Vec<String> {
        std::mem::take(&mut *self.notes.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// Returns `Err(Cancelled)` once the user pressed Ctrl-C; long loops call this often.
    pub fn check_cancelled(&self) -> Result<(), NodeError> {
        if self.cancel.load(Ordering::Relaxed) { Err(NodeError::Cancelled) } else { Ok(()) }
    }

    pub fn progress(&self, done: u64, total: u64, message: &str) {
        self.progress.progress(self.node_id, done, total, message);
    }

    pub fn param(&self, name: &str) -> Result<&Value, NodeError> {
        self.params.get(name).ok_or_else(|| NodeError::failed(format!("parameter `{name}` is missing")))
    }

    pub fn str_param(&self, name: &str) -> Result<&str, NodeError> {
        self.param(name)?.as_str().ok_or_else(|| NodeError::failed(format!("parameter `{name}` is not a string")))
    }

    pub fn f64_param(&self, name: &str) -> Result<f64, NodeError> {
        self.param(name)?.as_f64().ok_or_else(|| NodeError::failed(format!("parameter `{name}` is not a number")))
    }

    pub fn i64_param(&self, name: &str) -> Result<i64, NodeError> {
        self.param(name)?.as_i64().ok_or_else(|| NodeError::failed(format!("parameter `{name}` is not an integer")))
    }

    /// The single artifact on a port.
    pub fn input(&self, port: &str) -> Result<&Artifact, NodeError> {
        self.inputs.get(port).and_then(|v| v.first()).ok_or_else(|| NodeError::failed(format!("input `{port}` is not connected")))
    }

    /// Every artifact on a `many` port, in the order the graph lists them.
    pub fn inputs_of(&self, port: &str) -> &[Artifact] {
        self.inputs.get(port).map_or(&[], Vec::as_slice)
    }
}

/// A node's outputs: the bytes of each declared output port.
pub type Outputs = BTreeMap<String, Vec<u8>>;

/// A kind of node. Implementations are stateless between runs: everything a run depends on
/// arrives through the [`NodeContext`].
pub trait NodeKind: Send + Sync {
    fn schema(&self) -> &NodeSchema;
    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError>;
}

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
            if matches!(p.ty, ParamType::Path) && schema.determinism != Determinism::Volatile {
                return Err(RegistryError::PathInCachedKind { kind: schema.kind.clone(), param: p.name.clone() });
            }
            if let Some(d) = &p.default {
                crate::graph::coerce_value(d, &p.ty).map_err(|reason| RegistryError::BadDefault {
                    kind: schema.kind.clone(),
                    param: p.name.clone(),
                    reason,
                })?;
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
