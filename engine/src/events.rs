//! What a run reports as it goes. The CLI turns these into a progress display or NDJSON.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::Digest;
use crate::store::Tier;

/// Version of the NDJSON event schema written by `--json`.
pub const EVENT_SCHEMA_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    RunStarted {
        graph: String,
        nodes: usize,
    },
    NodeCached {
        node: String,
        kind: String,
        key: Digest,
        tier: Tier,
    },
    NodeStarted {
        node: String,
        kind: String,
        key: Digest,
        reason: String,
    },
    NodeProgress {
        node: String,
        done: u64,
        total: u64,
        message: String,
    },
    NodeFinished {
        node: String,
        kind: String,
        duration_ms: u64,
        outputs: BTreeMap<String, Digest>,
    },
    /// `error`: the whole chain on one line (`message: cause: cause`); `message`: the node's own
    /// words; `causes`: what caused it, outermost first (empty when the node kept none).
    NodeFailed {
        node: String,
        kind: String,
        error: String,
        message: String,
        causes: Vec<String>,
        help: Option<String>,
        retryable: bool,
    },
    NodeSkipped {
        node: String,
        because: String,
    },
    NodeNote {
        node: String,
        message: String,
    },
    Warning {
        message: String,
    },
    RunFinished {
        summary: Summary,
    },
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Summary {
    pub graph: String,
    pub ran: usize,
    /// Of `ran`: volatile nodes that re-read their data and produced the same output as before.
    pub ran_unchanged: usize,
    pub cached: usize,
    /// Of `cached`: found in the shared backend rather than on this machine.
    pub cached_remote: usize,
    /// Nodes of other shards' foreach items (`--shard`); counted nowhere else.
    pub left_out: usize,
    pub failed: usize,
    pub skipped: usize,
    pub cancelled: bool,
    pub retryable_failures: usize,
    pub duration_ms: u64,
    /// Time spent deciding whether nodes can be reused (cache lookups, file fingerprints).
    pub check_micros: u64,
    /// The graph's declared outputs: name to digests (one per foreach item for gathered outputs).
    pub outputs: BTreeMap<String, Vec<Digest>>,
    /// Each output's artifact type, so a reader fetches only the outputs it shows.
    pub output_types: BTreeMap<String, crate::schema::ArtifactType>,
    pub failures: Vec<Failure>,
    /// Notes nodes left (node, message), from this run or from their cached result.
    pub notes: Vec<(String, String)>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    pub node: String,
    pub error: String,
    pub help: Option<String>,
    pub retryable: bool,
}

pub trait EventSink: Send + Sync {
    fn event(&self, event: &Event);
}

/// Discards events.
pub struct NoEvents;

impl EventSink for NoEvents {
    fn event(&self, _: &Event) {}
}
