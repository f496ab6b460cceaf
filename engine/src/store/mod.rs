//! The artifact cache: content-addressed blobs, an action cache from node keys to output
//! digests, and the latest run record of each graph. [`Store`] knows nothing of nodes or graphs
//! beyond these records; the local directory backend keeps every file-system assumption
//! (renames, locks, mtimes) to itself.

mod local;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use local::{LocalStore, LockMode};

use crate::Digest;
use crate::key::{Change, KeyComponents};
use crate::schema::{ArtifactType, Determinism};

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputRecord {
    pub digest: Digest,
    #[serde(rename = "type")]
    pub ty: ArtifactType,
    pub size: u64,
}

/// What a node's key maps to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionRecord {
    pub key: Digest,
    pub components: KeyComponents,
    pub determinism: Determinism,
    pub outputs: BTreeMap<String, OutputRecord>,
    /// How long the node took; metadata only, never part of a key.
    pub duration_ms: u64,
    /// Notes the node left for the user (see `NodeContext::note`).
    #[serde(default)]
    pub notes: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeStatus {
    Ran,
    Cached,
    Failed,
    Skipped,
}

/// One node's part of a run record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeRunRecord {
    pub id: String,
    pub status: NodeStatus,
    pub key: Option<Digest>,
    pub components: Option<KeyComponents>,
    pub outputs: BTreeMap<String, Digest>,
    /// Why it ran (or failed, or was skipped), in words.
    pub reason: String,
    /// What changed in its key since the run before, when it ran.
    #[serde(default)]
    pub changes: Vec<Change>,
}

/// The latest run of a graph: what `explain` compares against and what GC keeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub graph: String,
    pub nodes: Vec<NodeRunRecord>,
    pub finished_unix: u64,
}

impl RunRecord {
    pub fn node(&self, id: &str) -> Option<&NodeRunRecord> {
        self.nodes.iter().find(|n| n.id == id)
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StoreStats {
    pub location: String,
    pub blobs: u64,
    pub blob_bytes: u64,
    pub actions: u64,
    pub recorded_actions: u64,
    pub runs: u64,
    pub temp_files: u64,
    pub temp_bytes: u64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GcReport {
    pub bytes_before: u64,
    pub bytes_after: u64,
    pub blobs_removed: u64,
    pub actions_removed: u64,
    pub temp_removed: u64,
    /// Bytes kept because the latest run of some graph needs them.
    pub protected_bytes: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("cache at {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cache at {path}: garbage collection needs the cache opened for exclusive use")]
    NotExclusive { path: String },
    #[error("cache at {path} was written by an incompatible n2p ({found}); use another --cache directory or remove it")]
    Incompatible { path: String, found: String },
}

/// A held per-key execution lock; dropping it releases the lock.
pub type KeyLock = Box<dyn std::any::Any + Send>;

/// The cache interface. Reads verify content and treat any mismatch as a miss.
pub trait Store: Send + Sync {
    /// A human-readable location, for messages.
    fn location(&self) -> String;
    /// The blob's bytes if present and intact. A corrupt blob is reported, removed, and a miss.
    fn get_blob(&self, digest: &Digest) -> Result<Option<Vec<u8>>, StoreError>;
    fn has_blob(&self, digest: &Digest) -> Result<bool, StoreError>;
    fn put_blob(&self, bytes: &[u8]) -> Result<Digest, StoreError>;
    fn get_action(&self, key: &Digest) -> Result<Option<ActionRecord>, StoreError>;
    fn put_action(&self, record: &ActionRecord) -> Result<(), StoreError>;
    fn get_run(&self, graph: &str) -> Result<Option<RunRecord>, StoreError>;
    fn put_run(&self, record: &RunRecord) -> Result<(), StoreError>;
    /// Serialises execution of one key across processes, so two runs do not compute it twice.
    fn lock_key(&self, key: &Digest) -> Result<KeyLock, StoreError>;
    fn stats(&self) -> Result<StoreStats, StoreError>;
    /// Evicts least-recently-used entries until the cache holds at most `max_bytes`, never
    /// touching what the latest run of any graph needs.
    fn gc(&self, max_bytes: u64) -> Result<GcReport, StoreError>;
}
