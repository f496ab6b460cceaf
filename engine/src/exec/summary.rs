//! The end of a run, cancelled or not: what was never reached is skipped with its reason, then
//! the summary and the run record (saved: what `graph explain` compares against and GC keeps).

use std::collections::BTreeMap;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use super::Run;
use super::board::State;
use crate::events::{Event, Summary};
use crate::schema::Determinism;
use crate::store::{NodeRunRecord, NodeStatus, OutputRecord, RunRecord, StoreError};

impl Run<'_> {
    pub(super) fn finish(mut self, cancelled: bool, started: Instant) -> Result<(Summary, RunRecord), StoreError> {
        // Anything never reached was stopped by a failure in its group or by Ctrl-C.
        let (graph, halted) = (self.graph, &self.halted);
        self.board.skip_unfinished(graph, self.events, |i| {
            if cancelled {
                "cancelled".to_string()
            } else {
                halted.get(&graph.nodes[i].group).cloned().unwrap_or_else(|| "not reached".into())
            }
        });
        let mut summary = Summary {
            graph: self.graph.name.clone(),
            cancelled,
            failures: std::mem::take(&mut self.failures),
            notes: std::mem::take(&mut self.notes),
            cached_remote: self.cached_remote,
            left_out: self.board.left_out,
            check_micros: self.check_micros,
            ..Default::default()
        };
        let nodes = (0..self.graph.nodes.len()).map(|i| self.node_record(i, &mut summary)).collect();
        summary.retryable_failures = summary.failures.iter().filter(|f| f.retryable).count();
        for (name, refs) in &self.graph.outputs {
            let records: Vec<&OutputRecord> = refs.iter().filter_map(|r| self.board.outputs(r.node)?.get(&r.port)).collect();
            if let Some(first) = records.first() {
                summary.output_types.insert(name.clone(), first.ty.clone());
            }
            summary.outputs.insert(name.clone(), records.iter().map(|o| o.digest).collect());
        }
        summary.duration_ms = started.elapsed().as_millis() as u64;
        let record = RunRecord {
            graph: self.graph.name.clone(),
            nodes,
            finished_unix: SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs()),
        };
        self.store.put_run(&record)?;
        self.events.event(&Event::RunFinished { summary: summary.clone() });
        Ok((summary, record))
    }

    /// Node `i`'s line of the run record, counted in the summary.
    fn node_record(&self, i: usize, summary: &mut Summary) -> NodeRunRecord {
        let node = &self.graph.nodes[i];
        let prev = self.previous.and_then(|p| p.node(&node.id));
        let (status, outputs, reason) = match &self.board.state[i] {
            State::Done { outputs, ran } => {
                if *ran {
                    summary.ran += 1;
                    let same = prev.is_some_and(|p| outputs.iter().all(|(k, o)| p.outputs.get(k) == Some(&o.digest)));
                    if same && self.registry.get(&node.kind).is_some_and(|k| k.schema().determinism == Determinism::Volatile) {
                        summary.ran_unchanged += 1;
                    }
                } else {
                    summary.cached += 1;
                }
                let status = if *ran { NodeStatus::Ran } else { NodeStatus::Cached };
                (status, outputs.iter().map(|(k, o)| (k.clone(), o.digest)).collect(), self.reasons[i].0.clone())
            }
            State::Failed => {
                summary.failed += 1;
                (NodeStatus::Failed, BTreeMap::new(), self.reasons[i].0.clone())
            }
            State::Skipped(why) => {
                let other_shard = self.opts.shard.as_ref().is_some_and(|s| !s.runs[i] && !s.gathered.contains(&i));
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
            _ => (self.keys[i].as_ref().map(|k| k.0), self.keys[i].as_ref().map(|k| k.1.clone()), outputs),
        };
        NodeRunRecord {
            id: node.id.clone(),
            status,
            key,
            components,
            outputs,
            reason,
            changes: self.reasons[i].1.clone(),
            group: node.group.clone(),
        }
    }
}
