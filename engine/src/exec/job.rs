//! One job on a worker: take the key's lock, look again, load and check the inputs, run the
//! node (a panic is a failure), store its outputs and its action record.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use tracing::{info_span, warn};

use crate::Digest;
use crate::graph::ResolvedGraph;
use crate::key::{self, KeyComponents};
use crate::kind::{Artifact, NodeContext, NodeError, NodeKind, Outputs, ProgressSink};
use crate::registry::Registry;
use crate::reuse::complete_and_present;
use crate::schema::{Determinism, NodeSchema};
use crate::store::{ActionRecord, OutputRecord, StampRecord, Store, StoreError};

pub(super) struct Job {
    pub node: usize,
    pub key: Digest,
    pub components: KeyComponents,
    /// Look the key up again after taking its lock: another process may have just computed it.
    pub recheck: bool,
    /// `--rehash`: hash every file again.
    pub rehash: bool,
    pub inputs: BTreeMap<String, Vec<(usize, OutputRecord)>>,
}

pub(super) enum JobResult {
    /// Inputs are loaded and verified; the node is computing.
    Started {
        node: usize,
    },
    Done {
        node: usize,
        outputs: BTreeMap<String, OutputRecord>,
        duration_ms: u64,
        from_cache: bool,
        notes: Vec<String>,
        /// Another worker's record was already standing (a recorded reply); its outputs won.
        adopted: bool,
    },
    Failed {
        node: usize,
        error: NodeError,
    },
    InputMissing {
        node: usize,
        producer: usize,
    },
    Store {
        node: usize,
        error: StoreError,
    },
}

impl JobResult {
    pub(super) fn node(&self) -> usize {
        match self {
            JobResult::Started { node }
            | JobResult::Done { node, .. }
            | JobResult::Failed { node, .. }
            | JobResult::InputMissing { node, .. }
            | JobResult::Store { node, .. } => *node,
        }
    }
}

/// Runs one job to its result. Each step either hands the next what it needs or ends the job
/// with its result: `Err` carries that result too (the worker takes either), so every step can
/// end the job with `?`.
pub(super) fn run_job(
    registry: &Registry,
    store: &dyn Store,
    graph: &ResolvedGraph,
    job: Job,
    cancel: &AtomicBool,
    progress: &dyn ProgressSink,
    on_start: &dyn Fn(),
) -> Result<JobResult, JobResult> {
    let _span = info_span!("node", id = %graph.nodes[job.node].id, kind = %graph.nodes[job.node].kind).entered();
    let i = job.node;
    let node = &graph.nodes[i];
    let Some(kind) = registry.get(&node.kind) else {
        return Err(JobResult::Failed { node: i, error: NodeError::failed(format!("unknown node kind `{}`", node.kind)) });
    };
    let schema = kind.schema();
    let store_error = |error| JobResult::Store { node: i, error };
    // Serialise cacheable work across processes; volatile nodes and sinks are not looked up by
    // key, and their keys leave out paths (so every foreach item's loader shares one), so they
    // take no lock.
    let _lock = if matches!(schema.determinism, Determinism::Volatile | Determinism::Sink) {
        None
    } else {
        Some(store.lock_key(&job.key).map_err(store_error)?)
    };
    let stale_record = if job.recheck { look_again(store, schema, &job)? } else { false };
    let inputs = load_inputs(store, &job)?;
    on_start();
    let started = Instant::now();
    let memo: Option<&dyn crate::files::DigestMemo> = if job.rehash { None } else { Some(store) };
    let ctx = NodeContext::new(&node.id, &node.params, &inputs, cancel, progress).with_memo(memo).with_facts(Some(store));
    let produced = run_kind(kind.as_ref(), &ctx, &node.kind).map_err(|error| JobResult::Failed { node: i, error })?;
    let duration_ms = started.elapsed().as_millis() as u64;
    let outputs = store_outputs(store, schema, &node.kind, &produced).map_err(|e| match e {
        Stored::Kind(error) => JobResult::Failed { node: i, error },
        Stored::Store(error) => JobResult::Store { node: i, error },
    })?;
    let notes = ctx.take_notes();
    if matches!(schema.determinism, Determinism::Volatile | Determinism::Sink) {
        // What it touched, so the next run here can skip it while the files stay as they are. A
        // failure to save it only costs that shortcut.
        if let Some(files) = ctx.take_files() {
            let key = key::stamp_key(&job.key, schema, &node.params);
            let stamps = StampRecord { key, files, outputs: outputs.clone(), notes: notes.clone() };
            if let Err(e) = store.put_stamps(&stamps) {
                warn!("could not save the file fingerprints of `{}`: {e}", node.id);
            }
        }
        // A sink's effect is files on this machine: nothing to share.
        if schema.determinism == Determinism::Sink {
            return Ok(JobResult::Done { node: i, outputs, duration_ms, from_cache: false, notes, adopted: false });
        }
    }
    let record = ActionRecord {
        key: job.key,
        components: job.components,
        determinism: schema.determinism,
        outputs: outputs.clone(),
        duration_ms,
        notes: notes.clone(),
    };
    // A forced run (--refresh, or a lost output) replaces a recorded reply; otherwise the first stands.
    let standing = store.put_action(&record, !job.recheck || stale_record).map_err(store_error)?;
    if standing.outputs != record.outputs {
        return Ok(JobResult::Done {
            node: i,
            outputs: standing.outputs,
            duration_ms,
            from_cache: false,
            notes: standing.notes,
            adopted: true,
        });
    }
    Ok(JobResult::Done { node: i, outputs, duration_ms, from_cache: false, notes, adopted: false })
}

/// Under the key's lock, another process may have just computed it: its record, if it passes
/// the one rule for a hit (crate::reuse), ends the job. Else whether a record stands that fails
/// the rule: this run's result replaces it, even for a recorded kind, whose first result
/// otherwise stands.
fn look_again(store: &dyn Store, schema: &NodeSchema, job: &Job) -> Result<bool, JobResult> {
    let i = job.node;
    let store_error = |error| JobResult::Store { node: i, error };
    let Some(rec) = store.get_action(&job.key).map_err(store_error)? else {
        return Ok(false);
    };
    if complete_and_present(store, schema, &rec.outputs).map_err(store_error)? {
        return Err(JobResult::Done { node: i, outputs: rec.outputs, duration_ms: 0, from_cache: true, notes: rec.notes, adopted: false });
    }
    Ok(true)
}

/// The inputs' bytes, each read no longer than its recorded size; a missing one sends its
/// producer back to run.
fn load_inputs(store: &dyn Store, job: &Job) -> Result<BTreeMap<String, Vec<Artifact>>, JobResult> {
    let i = job.node;
    let mut inputs = BTreeMap::new();
    for (port, recs) in &job.inputs {
        let mut arts = Vec::with_capacity(recs.len());
        for (producer, rec) in recs {
            match store.get_blob_sized(&rec.digest, rec.size) {
                Ok(Some(bytes)) => arts.push(Artifact { ty: rec.ty.clone(), digest: rec.digest, bytes: bytes.into() }),
                Ok(None) => return Err(JobResult::InputMissing { node: i, producer: *producer }),
                Err(error) => return Err(JobResult::Store { node: i, error }),
            }
        }
        inputs.insert(port.clone(), arts);
    }
    Ok(inputs)
}

/// The kind's run; a panic is a failure that says it is a bug in the kind.
fn run_kind(kind: &dyn NodeKind, ctx: &NodeContext<'_>, kind_name: &str) -> Result<Outputs, NodeError> {
    match catch_unwind(AssertUnwindSafe(|| kind.run(ctx))) {
        Ok(result) => result,
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(NodeError::failed_with_help(
                format!("node kind `{kind_name}` panicked: {msg}"),
                "this is a bug in the node kind; please report it",
            ))
        }
    }
}

enum Stored {
    /// The kind broke its schema (an undeclared or a missing output).
    Kind(NodeError),
    Store(StoreError),
}

/// Every declared output stored as a blob; an output the schema does not declare, or one it
/// declares and the kind did not produce, fails the node.
fn store_outputs(store: &dyn Store, schema: &NodeSchema, kind: &str, produced: &Outputs) -> Result<BTreeMap<String, OutputRecord>, Stored> {
    if let Some(name) = produced.keys().find(|name| schema.find_output(name).is_none()) {
        return Err(Stored::Kind(NodeError::failed(format!("node kind `{kind}` produced output `{name}`, which it does not declare"))));
    }
    let mut outputs = BTreeMap::new();
    for spec in &schema.outputs {
        let Some(bytes) = produced.get(&spec.name) else {
            return Err(Stored::Kind(NodeError::failed(format!("node kind `{kind}` did not produce its output `{}`", spec.name))));
        };
        let digest = store.put_blob(bytes).map_err(Stored::Store)?;
        outputs.insert(spec.name.clone(), OutputRecord { digest, ty: spec.ty.clone(), size: bytes.len() as u64 });
    }
    Ok(outputs)
}
