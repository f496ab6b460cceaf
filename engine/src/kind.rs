//! How a node kind runs: the [`NodeKind`] trait, what a running node sees ([`NodeContext`]),
//! and how it fails ([`NodeError`]).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::Digest;
use crate::files::{DigestMemo, FileStamp, RACY, stamp};
use crate::schema::{ArtifactType, NodeSchema, Resource};
use crate::value::Value;

/// An artifact handed to a running node.
#[derive(Debug, Clone)]
pub struct Artifact {
    pub ty: ArtifactType,
    pub digest: Digest,
    pub bytes: Arc<[u8]>,
}

/// What caused a node's failure, kept whole (not flattened into the message) so the CLI can
/// print the chain and retryability can be read from it.
pub type Cause = Arc<dyn std::error::Error + Send + Sync + 'static>;

/// Why a node failed. Retryable failures (network, out of memory) give exit code 4.
#[derive(Debug, Clone, thiserror::Error)]
pub enum NodeError {
    #[error("{message}")]
    Failed {
        message: String,
        help: Option<String>,
        #[source]
        source: Option<Cause>,
    },
    #[error("{message} (retryable)")]
    Retryable {
        message: String,
        #[source]
        source: Option<Cause>,
    },
    #[error("cancelled")]
    Cancelled,
}

/// I/O error kinds that a later try may not meet (a timeout, a dropped connection).
const TRANSIENT_IO: [std::io::ErrorKind; 7] = [
    std::io::ErrorKind::TimedOut,
    std::io::ErrorKind::Interrupted,
    std::io::ErrorKind::WouldBlock,
    std::io::ErrorKind::ConnectionReset,
    std::io::ErrorKind::ConnectionAborted,
    std::io::ErrorKind::ConnectionRefused,
    std::io::ErrorKind::BrokenPipe,
];

/// Whether anything in `error`'s chain is an I/O error of a transient kind.
fn transient(error: &(dyn std::error::Error + 'static)) -> bool {
    let mut next = Some(error);
    while let Some(e) = next {
        if e.downcast_ref::<std::io::Error>().is_some_and(|io| TRANSIENT_IO.contains(&io.kind())) {
            return true;
        }
        next = e.source();
    }
    false
}

impl NodeError {
    pub fn failed(message: impl Into<String>) -> Self {
        NodeError::Failed { message: message.into(), help: None, source: None }
    }

    pub fn failed_with_help(message: impl Into<String>, help: impl Into<String>) -> Self {
        NodeError::Failed { message: message.into(), help: Some(help.into()), source: None }
    }

    pub fn retryable(message: impl Into<String>) -> Self {
        NodeError::Retryable { message: message.into(), source: None }
    }

    /// `context` (what the node was doing), caused by `cause`, which is kept; retryable when
    /// the cause's chain holds a transient I/O error (a timeout, a reset connection).
    pub fn caused_by<E: std::error::Error + Send + Sync + 'static>(context: impl Into<String>, cause: E) -> Self {
        let retry = transient(&cause);
        Self::caused_by_with(context, cause, retry)
    }

    /// As [`NodeError::caused_by`], with the cause's own word on trying again (an error type
    /// that knows, such as an HTTP status).
    pub fn caused_by_with<E: std::error::Error + Send + Sync + 'static>(context: impl Into<String>, cause: E, retryable: bool) -> Self {
        let source: Option<Cause> = Some(Arc::new(cause));
        if retryable {
            NodeError::Retryable { message: context.into(), source }
        } else {
            NodeError::Failed { message: context.into(), help: None, source }
        }
    }

    /// Adds help to a failure (a retryable failure keeps its own words).
    pub fn with_help(self, help: impl Into<String>) -> Self {
        match self {
            NodeError::Failed { message, source, .. } => NodeError::Failed { message, help: Some(help.into()), source },
            other => other,
        }
    }

    /// The causes, outermost first, each as its own message.
    pub fn causes(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut next = std::error::Error::source(self);
        while let Some(e) = next {
            out.push(e.to_string());
            next = e.source();
        }
        out
    }
}

/// Equal when they say the same: message, help, retryability and every cause's words.
impl PartialEq for NodeError {
    fn eq(&self, other: &Self) -> bool {
        let parts = |e: &NodeError| match e {
            NodeError::Failed { message, help, .. } => (0, message.clone(), help.clone()),
            NodeError::Retryable { message, .. } => (1, message.clone(), None),
            NodeError::Cancelled => (2, String::new(), None),
        };
        parts(self) == parts(other) && self.causes() == other.causes()
    }
}

/// Progress a running node reports: `done` of `total` units, with a short message.
pub trait ProgressSink: Send + Sync {
    fn progress(&self, node: &str, done: u64, total: u64, message: &str);
}

/// What a running node sees: its validated parameters, its input artifacts, a cancellation flag
/// and a progress sink. Nodes must not read anything else that could change their output, or
/// they must be declared `volatile`.
///
/// A `volatile` node that reads files, and a `sink` that writes them, say which through
/// [`NodeContext::track_file`] and [`NodeContext::write_file`]. Doing so promises that the
/// node's outputs depend only on its parameters, its inputs and those files: a later run on this
/// machine with the same key and every file unchanged reuses the outputs without running.
pub struct NodeContext<'a> {
    pub node_id: &'a str,
    pub params: &'a BTreeMap<String, Value>,
    pub inputs: &'a BTreeMap<String, Vec<Artifact>>,
    pub(crate) cancel: &'a AtomicBool,
    pub(crate) progress: &'a dyn ProgressSink,
    notes: std::sync::Mutex<Vec<String>>,
    started: std::time::SystemTime,
    files: std::sync::Mutex<Vec<FileStamp>>,
    /// A file could not be fingerprinted, or changed too recently to trust: no reuse next time.
    untracked: AtomicBool,
    memo: Option<&'a dyn DigestMemo>,
    facts: Option<&'a dyn crate::facts::FactMemo>,
}

impl<'a> NodeContext<'a> {
    pub fn new(
        node_id: &'a str,
        params: &'a BTreeMap<String, Value>,
        inputs: &'a BTreeMap<String, Vec<Artifact>>,
        cancel: &'a AtomicBool,
        progress: &'a dyn ProgressSink,
    ) -> Self {
        Self {
            node_id,
            params,
            inputs,
            cancel,
            progress,
            notes: std::sync::Mutex::new(Vec::new()),
            started: std::time::SystemTime::now(),
            files: std::sync::Mutex::new(Vec::new()),
            untracked: AtomicBool::new(false),
            memo: None,
            facts: None,
        }
    }

    /// Remembers file digests across runs (the scheduler passes the local cache).
    pub fn with_memo(mut self, memo: Option<&'a dyn DigestMemo>) -> Self {
        self.memo = memo;
        self
    }

    /// Keeps facts across runs (the scheduler passes the local cache; [`crate::facts`]).
    pub fn with_facts(mut self, facts: Option<&'a dyn crate::facts::FactMemo>) -> Self {
        self.facts = facts;
        self
    }

    /// A fact this kind kept on this machine under `topic` and `key`, if any.
    pub fn recall_fact(&self, topic: &str, key: &str) -> Option<String> {
        self.facts.and_then(|f| f.recall_fact(topic, key))
    }

    /// Keeps a fact for later runs on this machine (best effort).
    pub fn remember_fact(&self, topic: &str, key: &str, value: &str) {
        if let Some(f) = self.facts {
            f.remember_fact(topic, key, value);
        }
    }

    /// A file's BLAKE3 digest; a file whose fingerprint (size, modification time, inode) is
    /// unchanged since it was last hashed on this machine is not read again.
    pub fn file_digest(&self, path: &std::path::Path) -> Result<Digest, NodeError> {
        crate::files::digest_file(path, self.memo).map_err(|e| NodeError::failed(format!("reading {}: {e}", path.display())))
    }

    /// Records a file this node read (any time during the run, before or after reading it). A
    /// file modified within [`RACY`] before the node started, or while it ran, is not
    /// fingerprinted: what was read may not be what the fingerprint describes, so the next run
    /// runs the node again.
    pub fn track_file(&self, path: &std::path::Path) {
        let earliest = self.started - RACY;
        match stamp(path, None) {
            Ok(s) if std::time::UNIX_EPOCH + std::time::Duration::from_nanos(s.mtime_ns.max(0) as u64) < earliest => {
                self.files.lock().unwrap_or_else(|p| p.into_inner()).push(s);
            }
            _ => self.untracked.store(true, Ordering::Relaxed),
        }
    }

    /// Writes a file outside the cache (a sink's report, an export) whole or not at all (a temp
    /// file renamed into place), and records it with its digest: a later run re-runs the node
    /// if the file is gone or was changed.
    pub fn write_file(&self, path: &std::path::Path, bytes: &[u8]) -> Result<(), NodeError> {
        let fail = |e: std::io::Error| NodeError::failed(format!("cannot write {}: {e}", path.display()));
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        std::fs::create_dir_all(dir).map_err(fail)?;
        let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(fail)?;
        std::io::Write::write_all(&mut tmp, bytes).map_err(fail)?;
        tmp.persist(path).map_err(|e| fail(e.error))?;
        match stamp(path, Some(Digest::of_large(bytes))) {
            Ok(s) => self.files.lock().unwrap_or_else(|p| p.into_inner()).push(s),
            Err(_) => self.untracked.store(true, Ordering::Relaxed),
        }
        Ok(())
    }

    /// The files the node read or wrote, if every one was fingerprinted.
    pub fn take_files(&self) -> Option<Vec<FileStamp>> {
        let files = std::mem::take(&mut *self.files.lock().unwrap_or_else(|p| p.into_inner()));
        (!files.is_empty() && !self.untracked.load(Ordering::Relaxed)).then_some(files)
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

    /// The node's parameters as its kind's [`KindParams`](crate::KindParams) struct.
    pub fn typed<P: crate::KindParams>(&self) -> Result<P, NodeError> {
        P::from_values(self.params)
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

    /// What the kind derives from its parameters, that its outputs depend on, and that is no
    /// parameter itself: the prompt text a language kind sends, by name. It enters the cache key
    /// (see `key::for_node`), so editing a built-in prompt in the code re-runs exactly the nodes
    /// that send it. Planning calls it: it must be a pure function of the parameters.
    fn derived_key_inputs(&self, _params: &BTreeMap<String, Value>) -> BTreeMap<String, String> {
        BTreeMap::new()
    }

    /// The resource class a node of this kind runs in, given its parameters: by default the
    /// schema's; a kind whose `backend` parameter picks a device answers `Gpu` when it will use
    /// one, so `--gpu-slots` gates it. The scheduler asks only when the node is about to run (never
    /// while planning, never for a cached node), so an answer may probe the hardware.
    fn resource(&self, _params: &BTreeMap<String, Value>) -> Resource {
        self.schema().resource
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error with a cause of its own, as a library's would be.
    #[derive(Debug, thiserror::Error)]
    #[error("the request failed")]
    struct Request(#[source] std::io::Error);

    #[test]
    fn a_cause_is_kept_and_decides_whether_to_retry() {
        let timeout = NodeError::caused_by("asking the model", Request(std::io::Error::new(std::io::ErrorKind::TimedOut, "timed out")));
        assert!(matches!(timeout, NodeError::Retryable { .. }), "a timeout deep in the chain: retryable");
        assert_eq!(timeout.causes(), ["the request failed", "timed out"]);
        assert_eq!(timeout.to_string(), "asking the model (retryable)", "the message does not repeat its causes");
        let missing = NodeError::caused_by("reading a.png", std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"));
        assert!(matches!(missing, NodeError::Failed { .. }), "a missing file is not transient");
        assert_eq!(missing.causes(), ["no such file"]);
        let said = NodeError::caused_by_with("asking", std::io::Error::other("HTTP 503"), true);
        assert!(matches!(said, NodeError::Retryable { .. }), "the cause's own word");
        assert!(NodeError::failed("plain").causes().is_empty());
    }

    #[test]
    fn help_joins_a_failure_and_equality_reads_the_causes() {
        let e = NodeError::caused_by("reading", std::io::Error::other("disk")).with_help("check the disk");
        assert!(matches!(&e, NodeError::Failed { help: Some(h), .. } if h == "check the disk"));
        assert_eq!(e.clone(), e);
        assert_ne!(
            NodeError::caused_by("reading", std::io::Error::other("disk")),
            NodeError::caused_by("reading", std::io::Error::other("net"))
        );
    }
}
