//! The scheduler: runs a resolved graph against a store. Keys are computed when a node's
//! inputs are known, from their actual content digests, so a re-run upstream that reproduces the
//! same bytes stops there (early cutoff). Independent nodes run in parallel on crossbeam worker
//! pools, one pool per resource class.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

mod hit;
mod job;

use job::{Job, JobResult, run_job};

use crossbeam_channel::{Receiver, Sender, unbounded};
use tracing::warn;

use crate::Digest;
use crate::events::{Event, EventSink, Failure, Summary};
use crate::graph::ResolvedGraph;
use crate::key::{self, Change, KeyComponents, describe_changes};
use crate::kind::{NodeError, ProgressSink};
use crate::registry::Registry;
use crate::schema::{Determinism, Resource};
use crate::shard::ShardSelection;
use crate::store::{NodeRunRecord, NodeStatus, OutputRecord, RunRecord, Store, StoreError, Tier};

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

#[derive(Debug, Clone, PartialEq)]
enum State {
    Waiting,
    Ready,
    Running,
    Done { outputs: BTreeMap<String, OutputRecord>, ran: bool },
    Failed,
    Skipped(String),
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
    let n = graph.nodes.len();
    let dependents = graph.dependents();
    // Ready nodes start in the order the graph file declares them.
    let position: Vec<usize> = (0..n).collect();
    let mut state = vec![State::Waiting; n];
    let mut reasons: Vec<(String, Vec<Change>)> = vec![(String::new(), Vec::new()); n];
    let mut keys: Vec<Option<(Digest, KeyComponents)>> = vec![None; n];
    let mut forced: HashSet<usize> = opts.refresh.clone();
    let mut rerun_for_missing: HashMap<usize, usize> = HashMap::new();
    let mut halted: HashMap<Option<String>, String> = HashMap::new();
    let mut failures = Vec::new();
    let mut notes: Vec<(String, String)> = Vec::new();
    let mut cached_remote = 0;
    let mut known_miss: HashMap<usize, Digest> = HashMap::new();
    let mut check_micros = 0u64;
    let mut ready: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut left_out = 0;
    if let Some(shard) = &opts.shard {
        let gathered =
            format!("gathers every foreach item: runs when the graph runs without --shard (this is shard {}/{})", shard.index, shard.count);
        for &i in &shard.gathered {
            skip(&mut state, i, &gathered, events, &graph.nodes[i].id);
        }
        for (st, runs) in state.iter_mut().zip(&shard.runs) {
            if !runs && *st == State::Waiting {
                *st = State::Skipped(format!("belongs to another shard than {}/{}", shard.index, shard.count));
                left_out += 1;
            }
        }
    }
    for i in 0..n {
        if state[i] == State::Waiting && graph.nodes[i].inputs.values().all(Vec::is_empty) {
            state[i] = State::Ready;
            ready.insert((position[i], i));
        }
    }

    let limits = BTreeMap::from([
        (Resource::Cpu, opts.jobs.max(1)),
        (Resource::Gpu, opts.gpu_slots.max(1)),
        (Resource::Network, opts.network_slots.max(1)),
    ]);
    let mut running: BTreeMap<Resource, usize> = BTreeMap::new();
    // The class each running node was admitted under (asked of its kind once, at dispatch).
    let mut resource_of: Vec<Option<Resource>> = vec![None; graph.nodes.len()];
    let (result_tx, result_rx) = unbounded::<JobResult>();
    let progress = Forward(events);

    std::thread::scope(|scope| -> Result<(), StoreError> {
        let mut pools: BTreeMap<Resource, Sender<Job>> = BTreeMap::new();
        for (&res, &count) in &limits {
            let (tx, rx): (Sender<Job>, Receiver<Job>) = unbounded();
            for _ in 0..count {
                let rx = rx.clone();
                let result_tx = result_tx.clone();
                let progress = &progress;
                scope.spawn(move || {
                    for job in rx.iter() {
                        let node = job.node;
                        let on_start = || {
                            let _ = result_tx.send(JobResult::Started { node });
                        };
                        let r = run_job(registry, store, graph, job, cancel, progress, &on_start);
                        if result_tx.send(r).is_err() {
                            break;
                        }
                    }
                });
            }
            pools.insert(res, tx);
        }

        loop {
            let cancelled = cancel.load(Ordering::Relaxed);
            let mut deferred = Vec::new();
            while let Some((pos, i)) = ready.pop_first() {
                let node = &graph.nodes[i];
                if cancelled {
                    skip(&mut state, i, "cancelled", events, &graph.nodes[i].id);
                    continue;
                }
                if let Some(why) = halted.get(&node.group) {
                    let why = why.clone();
                    skip(&mut state, i, &why, events, &node.id);
                    continue;
                }
                let Some(kind) = registry.get(&node.kind) else {
                    // Resolution checked every kind; a registry without it is a programming error.
                    skip(&mut state, i, "unknown node kind", events, &node.id);
                    continue;
                };
                // A producer sent back to run again (its output vanished from the cache) leaves
                // its other dependents ready with an input that is not there: they wait for it.
                if !node.inputs.values().flatten().all(|r| matches!(state[r.node], State::Done { .. })) {
                    state[i] = State::Waiting;
                    continue;
                }
                let schema = kind.schema();
                let mut input_digests = BTreeMap::new();
                let mut inputs = BTreeMap::new();
                for (port, refs) in &node.inputs {
                    let mut ds = Vec::new();
                    let mut recs = Vec::new();
                    for r in refs {
                        if let State::Done { outputs, .. } = &state[r.node]
                            && let Some(o) = outputs.get(&r.port)
                        {
                            ds.push(o.digest);
                            recs.push((r.node, o.clone()));
                        }
                    }
                    input_digests.insert(port.clone(), ds);
                    inputs.insert(port.clone(), recs);
                }
                let components = key::for_node(kind.as_ref(), &node.params, input_digests);
                let key = components.key();
                let is_forced = forced.contains(&i);
                // A node deferred for want of a slot was looked up already: once is enough (the
                // worker looks again under the key's lock), and a remote lookup is a round trip.
                let looked_up = known_miss.get(&i) == Some(&key);
                let ask = hit::Ask { schema, params: &node.params, key, forced: is_forced, looked_up, rehash: opts.rehash };
                let checked = Instant::now();
                let reuse = hit::reusable(store, &ask)?;
                check_micros += checked.elapsed().as_micros() as u64;
                if let Some(h) = reuse {
                    events.event(&Event::NodeCached { node: node.id.clone(), kind: node.kind.clone(), key, tier: h.tier });
                    for n in &h.notes {
                        events.event(&Event::NodeNote { node: node.id.clone(), message: n.clone() });
                        notes.push((node.id.clone(), n.clone()));
                    }
                    if h.tier == Tier::Remote {
                        cached_remote += 1;
                    }
                    reasons[i] = (h.reason, Vec::new());
                    keys[i] = Some((key, components));
                    state[i] = State::Done { outputs: h.outputs, ran: false };
                    release(&mut state, &mut ready, &position, graph, &dependents[i]);
                    continue;
                }
                let res = kind.resource(&node.params);
                if running.get(&res).copied().unwrap_or(0) >= limits[&res] {
                    known_miss.insert(i, key);
                    deferred.push((pos, i));
                    continue;
                }
                let (reason, changes) = explain_run(
                    i,
                    graph,
                    &components,
                    schema.determinism,
                    is_forced && opts.refresh.contains(&i),
                    rerun_for_missing.get(&i).copied(),
                    previous,
                );
                reasons[i] = (reason, changes);
                keys[i] = Some((key, components.clone()));
                state[i] = State::Running;
                *running.entry(res).or_default() += 1;
                resource_of[i] = Some(res);
                let recheck = matches!(schema.determinism, Determinism::Pure | Determinism::Recorded) && !is_forced;
                if pools[&res].send(Job { node: i, key, components, recheck, rehash: opts.rehash, inputs }).is_err() {
                    break;
                }
            }
            ready.extend(deferred);

            if running.values().all(|&c| c == 0) && (ready.is_empty() || cancelled) {
                break;
            }
            let result = match result_rx.recv_timeout(Duration::from_millis(50)) {
                Ok(r) => r,
                Err(_) => continue,
            };
            if let JobResult::Started { node: i } = result {
                let node = &graph.nodes[i];
                let key = keys[i].as_ref().map_or(Digest([0; 32]), |k| k.0);
                events.event(&Event::NodeStarted { node: node.id.clone(), kind: node.kind.clone(), key, reason: reasons[i].0.clone() });
                continue;
            }
            let node_of = |r: &JobResult| match r {
                JobResult::Started { node }
                | JobResult::Done { node, .. }
                | JobResult::Failed { node, .. }
                | JobResult::InputMissing { node, .. }
                | JobResult::Store { node, .. } => *node,
            };
            let i = node_of(&result);
            let node = &graph.nodes[i];
            if let Some(res) = resource_of[i].take() {
                *running.entry(res).or_default() -= 1;
            }
            match result {
                JobResult::Done { outputs, duration_ms, from_cache, notes: node_notes, adopted, .. } => {
                    if adopted {
                        let n =
                            "another n2p process recorded this node's result first; its result is kept, so every worker agrees".to_string();
                        events.event(&Event::NodeNote { node: node.id.clone(), message: n.clone() });
                        notes.push((node.id.clone(), n));
                    }
                    for n in node_notes {
                        events.event(&Event::NodeNote { node: node.id.clone(), message: n.clone() });
                        notes.push((node.id.clone(), n));
                    }
                    let digests = outputs.iter().map(|(k, o)| (k.clone(), o.digest)).collect();
                    if from_cache {
                        let key = keys[i].as_ref().map(|k| k.0).unwrap_or(Digest([0; 32]));
                        events.event(&Event::NodeCached { node: node.id.clone(), kind: node.kind.clone(), key, tier: Tier::Local });
                        reasons[i] = ("computed meanwhile by another n2p process sharing the cache".into(), Vec::new());
                    } else {
                        events.event(&Event::NodeFinished {
                            node: node.id.clone(),
                            kind: node.kind.clone(),
                            duration_ms,
                            outputs: digests,
                        });
                    }
                    state[i] = State::Done { outputs, ran: !from_cache };
                    release(&mut state, &mut ready, &position, graph, &dependents[i]);
                }
                JobResult::InputMissing { producer, .. } => {
                    if rerun_for_missing.contains_key(&producer) {
                        let error = NodeError::failed(format!(
                            "input from `{}` vanished from the cache twice; is something else deleting files in {}?",
                            graph.nodes[producer].id,
                            store.location()
                        ));
                        fail(i, error, graph, &mut state, &dependents, &mut halted, &mut failures, opts.keep_going, events);
                        continue;
                    }
                    warn!("output of `{}` is missing from the cache; running it again for `{}`", graph.nodes[producer].id, node.id);
                    rerun_for_missing.insert(producer, i);
                    forced.insert(producer);
                    state[producer] = State::Ready;
                    ready.insert((position[producer], producer));
                    state[i] = State::Waiting;
                }
                JobResult::Started { .. } => {}
                JobResult::Failed { error: NodeError::Cancelled, .. } => {
                    skip(&mut state, i, "cancelled", events, &node.id);
                }
                JobResult::Failed { error, .. } => {
                    fail(i, error, graph, &mut state, &dependents, &mut halted, &mut failures, opts.keep_going, events);
                }
                JobResult::Store { error, .. } => {
                    let error = if error.retryable() {
                        NodeError::retryable(format!("cache error: {error}"))
                    } else {
                        NodeError::failed(format!("cache error: {error}"))
                    };
                    fail(i, error, graph, &mut state, &dependents, &mut halted, &mut failures, opts.keep_going, events);
                }
            }
        }
        drop(pools);
        Ok(())
    })?;

    // Anything never reached was stopped by a failure in its group or by Ctrl-C.
    let cancelled = cancel.load(Ordering::Relaxed);
    for i in 0..n {
        if matches!(state[i], State::Waiting | State::Ready | State::Running) {
            let why = if cancelled {
                "cancelled".to_string()
            } else {
                halted.get(&graph.nodes[i].group).cloned().unwrap_or_else(|| "not reached".into())
            };
            skip(&mut state, i, &why, events, &graph.nodes[i].id);
        }
    }

    let mut summary =
        Summary { graph: graph.name.clone(), cancelled, failures, notes, cached_remote, left_out, check_micros, ..Default::default() };
    let mut records = Vec::with_capacity(n);
    for i in 0..n {
        let node = &graph.nodes[i];
        let prev = previous.and_then(|p| p.node(&node.id));
        let (status, outputs, reason) = match &state[i] {
            State::Done { outputs, ran } => {
                if *ran {
                    summary.ran += 1;
                    let same = prev.is_some_and(|p| outputs.iter().all(|(k, o)| p.outputs.get(k) == Some(&o.digest)));
                    if same && registry.get(&node.kind).is_some_and(|k| k.schema().determinism == Determinism::Volatile) {
                        summary.ran_unchanged += 1;
                    }
                } else {
                    summary.cached += 1;
                }
                let status = if *ran { NodeStatus::Ran } else { NodeStatus::Cached };
                (status, outputs.iter().map(|(k, o)| (k.clone(), o.digest)).collect(), reasons[i].0.clone())
            }
            State::Failed => {
                summary.failed += 1;
                (NodeStatus::Failed, BTreeMap::new(), reasons[i].0.clone())
            }
            State::Skipped(why) => {
                let other_shard = opts.shard.as_ref().is_some_and(|s| !s.runs[i] && !s.gathered.contains(&i));
                if !other_shard {
                    summary.skipped += 1;
                }
                (NodeStatus::Skipped, BTreeMap::new(), why.clone())
            }
            State::Waiting | State::Ready | State::Running => (NodeStatus::Skipped, BTreeMap::new(), "not reached".into()),
        };
        // A node that did not complete keeps its previous outputs in the record, so GC goes on
        // protecting them.
        let (key, components, outputs) = match (status, prev) {
            (NodeStatus::Failed | NodeStatus::Skipped, Some(p)) => (p.key, p.components.clone(), p.outputs.clone()),
            _ => (keys[i].as_ref().map(|k| k.0), keys[i].as_ref().map(|k| k.1.clone()), outputs),
        };
        records.push(NodeRunRecord { id: node.id.clone(), status, key, components, outputs, reason, changes: reasons[i].1.clone() });
    }
    summary.retryable_failures = summary.failures.iter().filter(|f| f.retryable).count();
    for (name, refs) in &graph.outputs {
        let records: Vec<&OutputRecord> = refs
            .iter()
            .filter_map(|r| match &state[r.node] {
                State::Done { outputs, .. } => outputs.get(&r.port),
                _ => None,
            })
            .collect();
        if let Some(first) = records.first() {
            summary.output_types.insert(name.clone(), first.ty.clone());
        }
        summary.outputs.insert(name.clone(), records.iter().map(|o| o.digest).collect());
    }
    summary.duration_ms = started.elapsed().as_millis() as u64;
    let record = RunRecord {
        graph: graph.name.clone(),
        nodes: records,
        finished_unix: SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs()),
    };
    store.put_run(&record)?;
    events.event(&Event::RunFinished { summary: summary.clone() });
    Ok((summary, record))
}

fn release(state: &mut [State], ready: &mut BTreeSet<(usize, usize)>, position: &[usize], graph: &ResolvedGraph, dependents: &[usize]) {
    for &d in dependents {
        if state[d] != State::Waiting {
            continue;
        }
        let all_done = graph.nodes[d].inputs.values().flatten().all(|r| matches!(state[r.node], State::Done { .. }));
        if all_done {
            state[d] = State::Ready;
            ready.insert((position[d], d));
        }
    }
}

fn skip(state: &mut [State], i: usize, why: &str, events: &dyn EventSink, id: &str) {
    state[i] = State::Skipped(why.to_string());
    events.event(&Event::NodeSkipped { node: id.to_string(), because: why.to_string() });
}

#[allow(clippy::too_many_arguments)]
fn fail(
    i: usize,
    error: NodeError,
    graph: &ResolvedGraph,
    state: &mut [State],
    dependents: &[Vec<usize>],
    halted: &mut HashMap<Option<String>, String>,
    failures: &mut Vec<Failure>,
    keep_going: bool,
    events: &dyn EventSink,
) {
    let node = &graph.nodes[i];
    let (message, mut help, retryable) = match &error {
        NodeError::Failed { message, help, .. } => (message.clone(), help.clone(), false),
        NodeError::Retryable { message, .. } => (message.clone(), None, true),
        NodeError::Cancelled => ("cancelled".to_string(), None, false),
    };
    let causes = error.causes();
    let chain = std::iter::once(message.clone()).chain(causes.iter().cloned()).collect::<Vec<_>>().join(": ");
    // A failed node's path parameters that do not exist, with the rule that resolved each: the
    // likeliest cause, said in words (looked at only once the node has failed).
    let missing = crate::paths::missing_paths(&node.path_origins, &node.params, Some(&message));
    if !missing.is_empty() && !matches!(error, NodeError::Cancelled) {
        let said = missing.join("; ");
        help = Some(match help {
            Some(h) => format!("{said}; {h}"),
            None => said,
        });
    }
    events.event(&Event::NodeFailed {
        node: node.id.clone(),
        kind: node.kind.clone(),
        error: chain.clone(),
        message,
        causes,
        help: help.clone(),
        retryable,
    });
    failures.push(Failure { node: node.id.clone(), error: chain, help, retryable });
    state[i] = State::Failed;
    let mut stack = dependents[i].clone();
    while let Some(d) = stack.pop() {
        if matches!(state[d], State::Waiting | State::Ready) {
            let why = format!("upstream `{}` failed", node.id);
            skip(state, d, &why, events, &graph.nodes[d].id);
            stack.extend(dependents[d].iter().copied());
        }
    }
    if !keep_going {
        halted
            .entry(node.group.clone())
            .or_insert_with(|| format!("stopped after `{}` failed (use --keep-going to run the rest)", node.id));
    }
}

/// Why a node is about to run, in words, with the key changes since the previous run.
#[allow(clippy::too_many_arguments)]
fn explain_run(
    i: usize,
    graph: &ResolvedGraph,
    components: &KeyComponents,
    determinism: Determinism,
    refreshed: bool,
    missing_for: Option<usize>,
    previous: Option<&RunRecord>,
) -> (String, Vec<Change>) {
    let node = &graph.nodes[i];
    let changes = previous.and_then(|p| p.node(&node.id)).and_then(|p| p.components.as_ref()).map(|old| components.changes_since(old));
    let described = changes.as_ref().map(|c| describe_changes(c, i, graph)).unwrap_or_default();
    let reason = if refreshed {
        "forced by --refresh".to_string()
    } else if let Some(consumer) = missing_for {
        format!("its cached output was missing or corrupt and `{}` needs it", graph.nodes[consumer].id)
    } else if determinism == Determinism::Volatile {
        "volatile: reads data outside the cache, and no unchanged fingerprint of its files is known here".to_string()
    } else if determinism == Determinism::Sink && changes.as_ref().is_some_and(Vec::is_empty) {
        "sink: a file it wrote is missing or changed, or it writes somewhere new".to_string()
    } else {
        match &changes {
            None => "no earlier run of this node: nothing cached for its key".to_string(),
            Some(c) if c.is_empty() => {
                "its key is unchanged but the cached result is gone (evicted, corrupt or never finished)".to_string()
            }
            Some(_) => described,
        }
    };
    (reason, changes.unwrap_or_default())
}
