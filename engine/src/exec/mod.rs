//! The scheduler: runs a resolved graph against a store. Keys are computed when a node's
//! inputs are known, from their actual content digests, so a re-run upstream that reproduces the
//! same bytes stops there (early cutoff). Independent nodes run in parallel on crossbeam worker
//! pools, one pool per resource class.
//!
//! In parts, each with its own tests:
//! - readiness ([`board`]): each node's state, what is ready, what a failure skips;
//! - dispatch under resource classes ([`dispatch`], [`slots`]): a ready node's key, a cache hit
//!   at once ([`hit`]), else a worker of its class when a slot is free;
//! - completion ([`complete`]): a worker's result, a lost input sent back to its producer, a
//!   failure and what it stops;
//! - cancellation and the end of a run ([`summary`]): what was never reached, the summary and
//!   the run record.
//!
//! The work itself (lock, look again, load inputs, run, store) is a [`job`] on a worker.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

mod board;
mod complete;
mod dispatch;
mod hit;
mod job;
mod slots;
mod summary;
#[cfg(test)]
mod tests;

use board::Board;
use job::{Job, JobResult, run_job};
use slots::Slots;

use crossbeam_channel::{Receiver, Sender, unbounded};

use crate::Digest;
use crate::events::{Event, EventSink, Failure, Summary};
use crate::graph::ResolvedGraph;
use crate::key::{Change, KeyComponents};
use crate::kind::ProgressSink;
use crate::registry::Registry;
use crate::schema::Resource;
use crate::shard::ShardSelection;
use crate::store::{RunRecord, Store, StoreError};

#[derive(Debug, Clone)]
pub struct ExecOptions {
    /// Workers for cpu nodes.
    pub jobs: usize,
    /// Gpu nodes at once (1: kernels from two nodes would fight for one device).
    pub gpu_slots: usize,
    /// Network calls at once.
    pub network_slots: usize,
    /// Run everything that does not depend on a failure, in every scene.
    pub keep_going: bool,
    /// Node indices to run even if cached.
    pub refresh: HashSet<usize>,
    /// Run only this shard's nodes (`--shard I/N`).
    pub shard: Option<ShardSelection>,
    /// Distrust file fingerprints: run every volatile node and sink (`--rehash`).
    pub rehash: bool,
}

impl Default for ExecOptions {
    fn default() -> Self {
        Self {
            jobs: std::thread::available_parallelism().map_or(2, |n| n.get()),
            gpu_slots: 1,
            network_slots: 4,
            keep_going: false,
            refresh: HashSet::new(),
            shard: None,
            rehash: false,
        }
    }
}

struct Forward<'a>(&'a dyn EventSink);

impl ProgressSink for Forward<'_> {
    fn progress(&self, node: &str, done: u64, total: u64, message: &str) {
        self.0.event(&Event::NodeProgress { node: node.to_string(), done, total, message: message.to_string() });
    }
}

/// Runs the graph. Returns the summary and the run record (already saved in the store).
pub fn execute(
    registry: &Registry,
    store: &dyn Store,
    graph: &ResolvedGraph,
    previous: Option<&RunRecord>,
    opts: &ExecOptions,
    cancel: &AtomicBool,
    events: &dyn EventSink,
) -> Result<(Summary, RunRecord), StoreError> {
    let started = Instant::now();
    events.event(&Event::RunStarted { graph: graph.name.clone(), nodes: graph.nodes.len() });
    let mut run = Run::new(registry, store, graph, previous, opts, events);
    let (results, result_rx) = unbounded::<JobResult>();
    let progress = Forward(events);
    let env = WorkerEnv { registry, store, graph, cancel, progress: &progress, results };
    std::thread::scope(|scope| -> Result<(), StoreError> {
        let pools = spawn_workers(scope, run.slots.limits(), &env);
        loop {
            let cancelled = cancel.load(Ordering::Relaxed);
            run.dispatch(&pools, cancelled)?;
            if run.slots.idle() && (!run.board.has_ready() || cancelled) {
                break;
            }
            if let Ok(result) = result_rx.recv_timeout(Duration::from_millis(50)) {
                run.complete(result);
            }
        }
        // Closing the queues ends the workers.
        drop(pools);
        Ok(())
    })?;
    run.finish(cancel.load(Ordering::Relaxed), started)
}

/// What every worker shares.
struct WorkerEnv<'a> {
    registry: &'a Registry,
    store: &'a dyn Store,
    graph: &'a ResolvedGraph,
    cancel: &'a AtomicBool,
    progress: &'a Forward<'a>,
    results: Sender<JobResult>,
}

/// One worker thread per slot of each class, each taking jobs from its class's queue.
fn spawn_workers<'scope, 'env>(
    scope: &'scope std::thread::Scope<'scope, 'env>,
    limits: &BTreeMap<Resource, usize>,
    env: &'env WorkerEnv<'env>,
) -> BTreeMap<Resource, Sender<Job>> {
    let mut pools = BTreeMap::new();
    for (&class, &count) in limits {
        let (tx, rx): (Sender<Job>, Receiver<Job>) = unbounded();
        for _ in 0..count {
            let rx = rx.clone();
            let results = env.results.clone();
            scope.spawn(move || {
                for job in rx.iter() {
                    let node = job.node;
                    let on_start = || {
                        let _ = results.send(JobResult::Started { node });
                    };
                    let r =
                        run_job(env.registry, env.store, env.graph, job, env.cancel, env.progress, &on_start).unwrap_or_else(|done| done);
                    if results.send(r).is_err() {
                        break;
                    }
                }
            });
        }
        pools.insert(class, tx);
    }
    pools
}

/// One run's bookkeeping, from the first dispatch to the run record.
struct Run<'a> {
    registry: &'a Registry,
    store: &'a dyn Store,
    graph: &'a ResolvedGraph,
    previous: Option<&'a RunRecord>,
    opts: &'a ExecOptions,
    events: &'a dyn EventSink,
    board: Board,
    slots: Slots,
    /// Why each node ran or was reused, with its key's changes since the previous run.
    reasons: Vec<(String, Vec<Change>)>,
    keys: Vec<Option<(Digest, KeyComponents)>>,
    /// Nodes to run even if cached: `--refresh`, and producers whose output was lost.
    forced: HashSet<usize>,
    /// A producer sent back to run, and the consumer that found its output gone.
    rerun_for_missing: HashMap<usize, usize>,
    /// Per foreach group (None: the top level), why the rest of it stopped.
    halted: HashMap<Option<String>, String>,
    failures: Vec<Failure>,
    notes: Vec<(String, String)>,
    cached_remote: usize,
    /// Nodes looked up and missed while waiting for a slot, by key: looked up once only.
    known_miss: HashMap<usize, Digest>,
    check_micros: u64,
}

impl<'a> Run<'a> {
    fn new(
        registry: &'a Registry,
        store: &'a dyn Store,
        graph: &'a ResolvedGraph,
        previous: Option<&'a RunRecord>,
        opts: &'a ExecOptions,
        events: &'a dyn EventSink,
    ) -> Self {
        let n = graph.nodes.len();
        Run {
            registry,
            store,
            graph,
            previous,
            opts,
            events,
            board: Board::new(graph, opts.shard.as_ref(), events),
            slots: Slots::new(n, opts.jobs, opts.gpu_slots, opts.network_slots),
            reasons: vec![(String::new(), Vec::new()); n],
            keys: vec![None; n],
            forced: opts.refresh.clone(),
            rerun_for_missing: HashMap::new(),
            halted: HashMap::new(),
            failures: Vec::new(),
            notes: Vec::new(),
            cached_remote: 0,
            known_miss: HashMap::new(),
            check_micros: 0,
        }
    }

    /// A note for the user from node `i`: an event now, and a line of the summary.
    fn note(&mut self, i: usize, message: String) {
        let id = self.graph.nodes[i].id.clone();
        self.events.event(&Event::NodeNote { node: id.clone(), message: message.clone() });
        self.notes.push((id, message));
    }

    fn skip(&mut self, i: usize, why: &str) {
        self.board.skip(i, why, self.events, &self.graph.nodes[i].id);
    }
}
