//! The n2p engine: the graph DSL, the node registry, the content-addressed cache, incremental
//! planning and the parallel scheduler. It knows nothing of any particular node kind.
//!
//! Layers, each knowing nothing of those above it: [`diag`] and [`value`] → [`dsl`] (syntax) →
//! [`registry`] + [`graph`] (meaning) → [`key`] + [`store`] (caching) → [`plan`] (salsa) and
//! [`exec`] (running).

pub mod diag;
mod digest;
pub mod dsl;
pub mod events;
pub mod exec;
pub mod graph;
pub mod key;
pub mod plan;
pub mod registry;
pub mod store;
pub mod value;

pub use digest::{BadDigest, Digest};
pub use registry::{ArtifactType, Determinism, NodeContext, NodeError, NodeKind, NodeSchema, Outputs, Registry, Resource};
pub use value::{ParamType, Value};
