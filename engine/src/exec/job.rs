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
use crate::kind::{Artifact, NodeContext, NodeError, ProgressSink};
use crate::registry::Registry;
use crate::reuse::complete_and_present;
use crate::schema::Determinism;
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

pub(super) fn run_job(
    registry: &Registry,
    store: &dyn Store,
    graph: &ResolvedGraph,
    job: Job,
    cancel: &AtomicBool,
    progress: &dyn ProgressSink,
    on_start: &dyn Fn(),
) -> JobResult {
    let node = &graph.nodes[job.node];
    let i = job.node;
    let _span = info_span!("node", id = %node.id, kind = %node.kind).entered();
    let Some(kind) = registry.get(&node.kind) else {
        return JobResult::Failed { node: i, error: NodeError::failed(format!("unknown node kind `{}`", node.kind)) };
    };
    let schema = kind.schema();
    // Serialise cacheable work across processes; volatile nodes and sinks are not looked up by
    // key, and their keys leave out paths (so every foreach item's loader shares one), so they
    // take no lock.
    let _lock = if matches!(schema.determinism, Determinism::Volatile | Determinism::Sink) {
        None
    } else {
        match store.lock_key(&job.key) {
            Ok(l) => Some(l),
            Err(error) => return JobResult::Store { node: i, error },
        }
    };
    // A record that fails the one rule for a hit (crate::reuse) does not stand: this run's
    // result replaces it, even for a recorded kind, whose first result otherwise stands.
    let mut stale_record = false;
    if job.recheck {
        match store.get_action(&job.key) {
            Ok(Some(rec)) => match complete_and_present(store, schema, &rec.outputs) {
                Ok(true) => {
                    return JobResult::Done {
                        node: i,
                        outputs: rec.outputs,
                        duration_ms: 0,
                        from_cache: true,
                        notes: rec.notes,
                        adopted: false,
                    };
                }
                Ok(false) => stale_record = true,
                Err(error) => return JobResult::Store { node: i, error },
            },
            Ok(None) => {}
            Err(error) => return JobResult::Store { node: i, error },
        }
    }
    let mut inputs: BTreeMap<String, Vec<Artifact>> = BTreeMap::new();
    for (port, recs) in &job.inputs {
        let mut arts = Vec::with_capacity(recs.len());
        for (producer, rec) in recs {
            match store.get_blob_sized(&rec.digest, rec.size) {
                Ok(Some(bytes)) => arts.push(Artifact { ty: rec.ty.clone(), digest: rec.digest, bytes: bytes.into() }),
                Ok(None) => {
                    return JobResult::InputMissing { node: i, producer: *producer };
                }
                Err(error) => return JobResult::Store { node: i, error },
            }
        }
        inputs.insert(port.clone(), arts);
    }
    on_start();
    let started = Instant::now();
    let memo: Option<&dyn crate::files::DigestMemo> = if job.rehash { None } else { Some(store) };
    let ctx = NodeContext::new(&node.id, &node.params, &inputs, cancel, progress).with_memo(memo).with_facts(Some(store));
    let result = catch_unwind(AssertUnwindSafe(|| kind.run(&ctx)));
    let produced = match result {
        Ok(Ok(out)) => out,
        Ok(Err(error)) => return JobResult::Failed { node: i, error },
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            return JobResult::Failed {
                node: i,
                error: NodeError::failed_with_help(
                    format!("node kind `{}` panicked: {msg}", node.kind),
                    "this is a bug in the node kind; please report it",
                ),
            };
        }
    };
    let duration_ms = started.elapsed().as_millis() as u64;
    for name in produced.keys() {
        if schema.find_output(name).is_none() {
            return JobResult::Failed {
                node: i,
                error: NodeError::failed(format!("node kind `{}` produced output `{name}`, which it does not declare", node.kind)),
            };
        }
    }
    let mut outputs = BTreeMap::new();
    for spec in &schema.outputs {
        let Some(bytes) = produced.get(&spec.name) else {
            return JobResult::Failed {
                node: i,
                error: NodeError::failed(format!("node kind `{}` did not produce its output `{}`", node.kind, spec.name)),
            };
        };
        match store.put_blob(bytes) {
            Ok(digest) => {
                outputs.insert(spec.name.clone(), OutputRecord { digest, ty: spec.ty.clone(), size: bytes.len() as u64 });
            }
            Err(error) => return JobResult::Store { node: i, error },
        }
    }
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
            return JobResult::Done { node: i, outputs, duration_ms, from_cache: false, notes, adopted: false };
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
    match store.put_action(&record, !job.recheck || stale_record) {
        Ok(standing) if standing.outputs != record.outputs => {
            JobResult::Done { node: i, outputs: standing.outputs, duration_ms, from_cache: false, notes: standing.notes, adopted: true }
        }
        Ok(_) => JobResult::Done { node: i, outputs, duration_ms, from_cache: false, notes, adopted: false },
        Err(error) => JobResult::Store { node: i, error },
    }
}
