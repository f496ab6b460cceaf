//! What a node kind declares before it runs: its parameters, ports and artifact types, how far
//! its outputs can be trusted to be reproduced (determinism), and which pool it runs in.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::Digest;
use crate::value::{ParamType, Value};

/// The type of an artifact flowing along an edge: a name. The engine knows no particular type;
/// the kinds that produce and consume one agree on its name and format.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ArtifactType(pub std::borrow::Cow<'static, str>);

impl ArtifactType {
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
    /// Reads the outside world (files named by a path): runs every time, unless the files it
    /// tracked are unchanged since its last run on this machine; early cutoff on its output
    /// digest keeps its dependents cached when nothing changed.
    Volatile,
    /// Writes files outside the cache (reports, exports): keyed on its inputs and non-path
    /// parameters like a pure node, and run again when the key changes, when a file it wrote is
    /// missing or changed, or when it would write somewhere else. What it wrote is remembered on
    /// this machine only.
    Sink,
}

impl fmt::Display for Determinism {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Determinism::Pure => "pure",
            Determinism::Recorded => "recorded",
            Determinism::Volatile => "volatile",
            Determinism::Sink => "sink",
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

    /// The parameters of a [`KindParams`](crate::KindParams) struct, in its order.
    pub fn params<P: crate::KindParams>(mut self) -> Self {
        self.params.extend(P::specs());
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
