//! Dispatch: a ready node's key from its inputs' digests, then a cache hit at once, or a job for
//! a worker of its resource class when a slot is free (else it waits for the next round).

use std::collections::BTreeMap;
use std::time::Instant;

use crossbeam_channel::Sender;

use super::job::Job;
use super::{Run, hit};
use crate::Digest;
use crate::events::Event;
use crate::graph::ResolvedGraph;
use crate::key::{self, Change, KeyComponents, describe_changes};
use crate::schema::{Determinism, Resource};
use crate::store::{OutputRecord, RunRecord, StoreError, Tier};

/// What became of one ready node.
enum Dispatched {
    /// Reused, skipped, or back to waiting: nothing to send.
    Settled,
    /// No free slot of its class: ready again next round.
    Deferred,
    Send(Resource, Box<Job>),
}

/// A node's inputs by port: their digests (for the key) and their records (for the worker).
type Inputs = (BTreeMap<String, Vec<Digest>>, BTreeMap<String, Vec<(usize, OutputRecord)>>);

impl Run<'_> {
    /// Starts every ready node that can start; those without a free slot stay ready.
    pub(super) fn dispatch(&mut self, pools: &BTreeMap<Resource, Sender<Job>>, cancelled: bool) -> Result<(), StoreError> {
        let mut deferred = Vec::new();
        while let Some(i) = self.board.pop_ready() {
            match self.dispatch_one(i, cancelled)? {
                Dispatched::Settled => {}
                Dispatched::Deferred => deferred.push(i),
                Dispatched::Send(class, job) => {
                    // Only if every worker of the class has exited, which they do when the run ends.
                    if pools.get(&class).is_none_or(|pool| pool.send(*job).is_err()) {
                        break;
                    }
                }
            }
        }
        self.board.defer(deferred);
        Ok(())
    }

    fn dispatch_one(&mut self, i: usize, cancelled: bool) -> Result<Dispatched, StoreError> {
        let node = &self.graph.nodes[i];
        if cancelled {
            self.skip(i, "cancelled");
            return Ok(Dispatched::Settled);
        }
        if let Some(why) = self.halted.get(&node.group).cloned() {
            self.skip(i, &why);
            return Ok(Dispatched::Settled);
        }
        let Some(kind) = self.registry.get(&node.kind) else {
            // Resolution checked every kind; a registry without it is a programming error.
            self.skip(i, "unknown node kind");
            return Ok(Dispatched::Settled);
        };
        // A producer sent back to run again (its output vanished from the cache) leaves its other
        // dependents ready with an input that is not there: they wait for it.
        if !self.board.inputs_done(self.graph, i) {
            self.board.wait(i);
            return Ok(Dispatched::Settled);
        }
        let schema = kind.schema();
        let (input_digests, inputs) = self.inputs_of(i);
        let components = key::for_node(kind.as_ref(), &node.params, input_digests);
        let key = components.key();
        let forced = self.forced.contains(&i);
        // A node deferred for want of a slot was looked up already: once is enough (the worker
        // looks again under the key's lock), and a remote lookup is a round trip.
        let looked_up = self.known_miss.get(&i) == Some(&key);
        let ask = hit::Ask { schema, params: &node.params, key, forced, looked_up, rehash: self.opts.rehash };
        let checked = Instant::now();
        let reuse = hit::reusable(self.store, &ask)?;
        self.check_micros += checked.elapsed().as_micros() as u64;
        if let Some(h) = reuse {
            self.reuse(i, key, components, h);
            return Ok(Dispatched::Settled);
        }
        let class = kind.resource(&node.params);
        if !self.slots.admit(i, class) {
            self.known_miss.insert(i, key);
            return Ok(Dispatched::Deferred);
        }
        let refreshed = forced && self.opts.refresh.contains(&i);
        let missing_for = self.rerun_for_missing.get(&i).copied();
        self.reasons[i] = explain_run(i, self.graph, &components, schema.determinism, refreshed, missing_for, self.previous);
        self.keys[i] = Some((key, components.clone()));
        self.board.start(i);
        let recheck = matches!(schema.determinism, Determinism::Pure | Determinism::Recorded) && !forced;
        Ok(Dispatched::Send(class, Box::new(Job { node: i, key, components, recheck, rehash: self.opts.rehash, inputs })))
    }

    fn inputs_of(&self, i: usize) -> Inputs {
        let mut digests = BTreeMap::new();
        let mut records = BTreeMap::new();
        for (port, refs) in &self.graph.nodes[i].inputs {
            let mut ds = Vec::new();
            let mut recs = Vec::new();
            for r in refs {
                if let Some(o) = self.board.outputs(r.node).and_then(|outputs| outputs.get(&r.port)) {
                    ds.push(o.digest);
                    recs.push((r.node, o.clone()));
                }
            }
            digests.insert(port.clone(), ds);
            records.insert(port.clone(), recs);
        }
        (digests, records)
    }

    /// A cache hit: done at once, with the notes its record kept.
    fn reuse(&mut self, i: usize, key: Digest, components: KeyComponents, h: hit::Hit) {
        let node = &self.graph.nodes[i];
        self.events.event(&Event::NodeCached { node: node.id.clone(), kind: node.kind.clone(), key, tier: h.tier });
        for n in h.notes {
            self.note(i, n);
        }
        if h.tier == Tier::Remote {
            self.cached_remote += 1;
        }
        self.reasons[i] = (h.reason, Vec::new());
        self.keys[i] = Some((key, components));
        self.board.finish(self.graph, i, h.outputs, false);
    }
}

/// Why a node is about to run, in words, with the key changes since the previous run.
pub(super) fn explain_run(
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
