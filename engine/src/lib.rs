//! The n2p engine: the graph DSL, the node registry, the content-addressed cache, incremental
//! planning and the parallel scheduler. It knows nothing of any particular node kind.
//!
//! Layers, each knowing nothing of those above it: [`diag`] and [`value`] → [`dsl`] (syntax) →
//! [`schema`], [`kind`] and [`registry`] (what kinds declare and how they run) → [`graph`]
//! (meaning) → [`shard`] (splitting a batch) → [`key`] + [`store`] (caching) → [`plan`] (salsa) and [`exec`] (running).

pub mod diag;
mod digest;
pub mod dsl;
pub mod events;
pub mod exec;
pub mod facts;
pub mod files;
pub mod graph;
pub mod key;
pub mod kind;
mod overrides;
pub mod paths;
pub mod plan;
pub mod registry;
mod reuse;
pub mod schema;
pub mod shard;
pub mod store;
pub mod typed_params;
pub mod value;

pub use digest::{BadDigest, Digest};
pub use kind::{Artifact, NodeContext, NodeError, NodeKind, Outputs, ProgressSink};
pub use registry::{Registry, RegistryError};
pub use schema::{ArtifactType, Determinism, NodeSchema, ParamSpec, PortSpec, Resource};
pub use typed_params::KindParams;
pub use value::{ParamType, Value};
