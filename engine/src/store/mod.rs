//! The artifact cache: content-addressed blobs, an action cache from node keys to output
//! digests, and the latest run record of each graph. It knows nothing of nodes or graphs beyond
//! these records.
//!
//! Two interfaces: [`SharedStore`] is what machines can share (blobs and action records, both
//! named by digests, so a remote backend needs no locks and no listing); [`Store`] adds what
//! stays on one machine (per-key locks, run records, stats, GC). The local directory backend
//! implements both and keeps every file-system assumption (renames, locks, mtimes) to itself;
//! [`TieredStore`] puts a local directory in front of any shared backend.

mod local;
mod record;
mod tiered;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

pub use local::{LocalStore, LockMode};
pub use record::{RECORD_FORMAT, RecordError, RecordKey, frame};
pub use tiered::TieredStore;

pub use crate::files::FileStamp;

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

/// What `n2p cache verify` found and removed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct VerifyReport {
    pub blobs: u64,
    pub corrupt_blobs: u64,
    pub actions: u64,
    pub corrupt_actions: u64,
    /// Intact action records another n2p version wrote, which this one cannot read (kept).
    pub foreign_actions: u64,
    /// Action records whose outputs are gone (they could never hit again).
    pub orphaned_actions: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeStatus {
    Ran,
    Cached,
    Failed,
    Skipped,
}

/// What a volatile reader or a sink did in its last run on this machine: the files it read or
/// wrote, and its outputs. Local only, since paths and inodes mean nothing elsewhere; named by a
/// digest of the node's key and its path parameters (paths stay out of keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StampRecord {
    pub key: Digest,
    pub files: Vec<crate::files::FileStamp>,
    pub outputs: BTreeMap<String, OutputRecord>,
    #[serde(default)]
    pub notes: Vec<String>,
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
    /// The foreach item it belongs to (`each/chair_01`), if any: ids alone do not say which of
    /// their segments are foreach items and which are uses of other graphs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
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
    /// File fingerprints of volatile nodes and sinks.
    pub stamps: u64,
    /// The shared backend behind this local cache, if any (its contents are not counted).
    pub remote: Option<String>,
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
    #[error(
        "cache at {location}: cannot reach the storage endpoint ({detail}); check the endpoint (AWS_ENDPOINT) and the network, then run again"
    )]
    Unreachable { location: String, detail: String },
    #[error(
        "cache at {location}: the storage service did not answer within {seconds} s ({detail}); run again when it is reachable (N2P_CACHE_TIMEOUT sets the limit)"
    )]
    Timeout { location: String, seconds: u64, detail: String },
    #[error("cache at {location}: the bucket `{bucket}` does not exist; create it (n2p does not create buckets) or fix the URL")]
    MissingBucket { location: String, bucket: String },
    #[error(
        "cache at {location}: access denied ({detail}); check the credentials in the environment (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_SESSION_TOKEN, or the web-identity, container or instance role)"
    )]
    Denied { location: String, detail: String },
    #[error("cache at {location}: {detail}")]
    Remote { location: String, detail: String },
    #[error("cache URL `{url}`: {why}")]
    BadUrl { url: String, why: String },
}

impl StoreError {
    /// Whether running again later may succeed without changing anything (the endpoint was
    /// unreachable or slow); the CLI exits with its retryable code for these.
    pub fn retryable(&self) -> bool {
        matches!(self, Self::Unreachable { .. } | Self::Timeout { .. })
    }
}

/// Which tier a cache hit came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tier {
    Local,
    Remote,
}

/// Bytes and objects moved to and from a remote backend, and how long its reads took.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TransferStats {
    pub location: String,
    pub uploaded_bytes: u64,
    pub uploaded_objects: u64,
    pub downloaded_bytes: u64,
    pub downloaded_objects: u64,
    /// Existence checks and reads that found nothing.
    pub lookups: u64,
    /// Intact action records this build could not use (another n2p version's, or unsigned
    /// where the fleet signs): skipped and left in place.
    pub skipped_records: u64,
    /// Total time spent in requests, in microseconds (for the mean latency).
    pub request_micros: u64,
    pub requests: u64,
}

/// A held per-key execution lock; dropping it releases the lock.
pub type KeyLock = Box<dyn std::any::Any + Send>;

/// What several machines can share: blobs and action records, both named by digests. Reads
/// verify content and treat any mismatch as a miss. A location never contains credentials.
pub trait SharedStore: Send + Sync {
    /// A human-readable location, for messages.
    fn location(&self) -> String;
    /// The blob's bytes if present and intact. A corrupt blob is reported, removed, and a miss.
    fn get_blob(&self, digest: &Digest) -> Result<Option<Vec<u8>>, StoreError>;
    /// [`SharedStore::get_blob`] for a blob whose size is recorded: a remote backend reads no
    /// more than `size` bytes (a longer object is a miss).
    fn get_blob_sized(&self, digest: &Digest, size: u64) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.get_blob(digest)?.filter(|b| b.len() as u64 == size))
    }
    fn has_blob(&self, digest: &Digest) -> Result<bool, StoreError>;
    /// Idempotent: the same bytes always go to the same name.
    fn put_blob(&self, bytes: &[u8]) -> Result<Digest, StoreError>;
    fn get_action(&self, key: &Digest) -> Result<Option<ActionRecord>, StoreError>;
    /// Stores the record and returns the one that stands. For a `recorded` kind the first writer
    /// wins (where the backend can tell), so every reader sees one reply, unless `replace` (a
    /// `--refresh` asked for a new one); a pure kind's record is the same whoever writes it.
    fn put_action(&self, record: &ActionRecord, replace: bool) -> Result<ActionRecord, StoreError>;
    /// What this backend moved over the network, if it is remote.
    fn transfer(&self) -> Option<TransferStats> {
        None
    }
}

/// The cache a run uses: the shared part plus what stays on one machine (including the memo of
/// file digests by fingerprint).
pub trait Store: SharedStore + crate::files::DigestMemo + crate::facts::FactMemo {
    /// The action record and the tier it came from.
    fn lookup_action(&self, key: &Digest) -> Result<Option<(ActionRecord, Tier)>, StoreError> {
        Ok(self.get_action(key)?.map(|r| (r, Tier::Local)))
    }
    fn get_run(&self, graph: &str) -> Result<Option<RunRecord>, StoreError>;
    fn put_run(&self, record: &RunRecord) -> Result<(), StoreError>;
    /// The files a volatile node or a sink touched in its last run here (see [`StampRecord`]).
    fn get_stamps(&self, key: &Digest) -> Result<Option<StampRecord>, StoreError>;
    fn put_stamps(&self, record: &StampRecord) -> Result<(), StoreError>;
    /// Serialises execution of one key across processes, so two runs do not compute it twice.
    fn lock_key(&self, key: &Digest) -> Result<KeyLock, StoreError>;
    fn stats(&self) -> Result<StoreStats, StoreError>;
    /// Reads every blob and action record of the local cache, removing what is corrupt (the
    /// next run recomputes it).
    fn verify(&self) -> Result<VerifyReport, StoreError>;
    /// Evicts least-recently-used entries until the cache holds at most `max_bytes`, never
    /// touching what the latest run of any graph needs.
    fn gc(&self, max_bytes: u64) -> Result<GcReport, StoreError>;
}
