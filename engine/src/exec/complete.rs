//! Completion: what a worker's result does to the run. A result frees its slot; a finished node
//! releases its dependents; a lost input sends its producer back to run (once); a failure skips
//! what depends on it and, without `--keep-going`, stops the rest of its group.

use std::collections::BTreeMap;

use tracing::warn;

use super::Run;
use super::job::JobResult;
use crate::Digest;
use crate::events::{Event, Failure};
use crate::kind::NodeError;
use crate::store::{OutputRecord, Tier};

/// A worker's finished node, as `JobResult::Done` carries it.
pub(super) struct Finished {
    pub outputs: BTreeMap<String, OutputRecord>,
    pub duration_ms: u64,
    /// Another process computed it meanwhile; its record was taken under the key's lock.
    pub from_cache: bool,
    pub notes: Vec<String>,
    /// Another writer's recorded reply stood; this worker adopted it.
    pub adopted: bool,
}

impl Run<'_> {
    pub(super) fn complete(&mut self, result: JobResult) {
        if let JobResult::Started { node } = result {
            return self.started(node);
        }
        let i = result.node();
        self.slots.release(i);
        match result {
            JobResult::Started { .. } => {}
            JobResult::Done { outputs, duration_ms, from_cache, notes, adopted, .. } => {
                self.finished(i, Finished { outputs, duration_ms, from_cache, notes, adopted });
            }
            JobResult::InputMissing { producer, .. } => self.input_missing(i, producer),
            JobResult::Failed { error: NodeError::Cancelled, .. } => self.skip(i, "cancelled"),
            JobResult::Failed { error, .. } => self.fail(i, error),
            JobResult::Store { error, .. } => {
                let error = if error.retryable() {
                    NodeError::retryable(format!("cache error: {error}"))
                } else {
                    NodeError::failed(format!("cache error: {error}"))
                };
                self.fail(i, error);
            }
        }
    }

    /// The node's inputs are loaded and it computes: said now, with why it runs.
    fn started(&mut self, i: usize) {
        let node = &self.graph.nodes[i];
        let key = self.keys[i].as_ref().map_or(Digest([0; 32]), |k| k.0);
        self.events.event(&Event::NodeStarted { node: node.id.clone(), kind: node.kind.clone(), key, reason: self.reasons[i].0.clone() });
    }

    pub(super) fn finished(&mut self, i: usize, done: Finished) {
        if done.adopted {
            self.note(i, "another n2p process recorded this node's result first; its result is kept, so every worker agrees".into());
        }
        for n in done.notes {
            self.note(i, n);
        }
        let node = &self.graph.nodes[i];
        if done.from_cache {
            let key = self.keys[i].as_ref().map_or(Digest([0; 32]), |k| k.0);
            self.events.event(&Event::NodeCached { node: node.id.clone(), kind: node.kind.clone(), key, tier: Tier::Local });
            self.reasons[i] = ("computed meanwhile by another n2p process sharing the cache".into(), Vec::new());
        } else {
            let outputs = done.outputs.iter().map(|(k, o)| (k.clone(), o.digest)).collect();
            self.events.event(&Event::NodeFinished {
                node: node.id.clone(),
                kind: node.kind.clone(),
                duration_ms: done.duration_ms,
                outputs,
            });
        }
        self.board.finish(self.graph, i, done.outputs, !done.from_cache);
    }

    /// Node `i` found `producer`'s output gone from the cache: the producer runs again, forced,
    /// and `i` waits for it; a loss of the output it made again fails `i`.
    pub(super) fn input_missing(&mut self, i: usize, producer: usize) {
        let graph = self.graph;
        let sent_back = self.rerun_for_missing.contains_key(&producer);
        if sent_back && self.board.outputs(producer).is_none() {
            // Another consumer found the same loss first: this one waits for the same run.
            self.board.wait(i);
            return;
        }
        if sent_back {
            let error = NodeError::failed(format!(
                "input from `{}` vanished from the cache twice; is something else deleting files in {}?",
                graph.nodes[producer].id,
                self.store.location()
            ));
            return self.fail(i, error);
        }
        warn!("output of `{}` is missing from the cache; running it again for `{}`", graph.nodes[producer].id, graph.nodes[i].id);
        self.rerun_for_missing.insert(producer, i);
        self.forced.insert(producer);
        self.board.send_back(producer, i);
    }

    /// Node `i` failed: said with its causes and help, its dependents skipped, and without
    /// `--keep-going` the rest of its group stopped.
    pub(super) fn fail(&mut self, i: usize, error: NodeError) {
        let node = &self.graph.nodes[i];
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
        self.events.event(&Event::NodeFailed {
            node: node.id.clone(),
            kind: node.kind.clone(),
            error: chain.clone(),
            message,
            causes,
            help: help.clone(),
            retryable,
        });
        self.failures.push(Failure { node: node.id.clone(), error: chain, help, retryable });
        self.board.fail(self.graph, i, self.events);
        if !self.opts.keep_going {
            self.halted
                .entry(node.group.clone())
                .or_insert_with(|| format!("stopped after `{}` failed (use --keep-going to run the rest)", node.id));
        }
    }
}
