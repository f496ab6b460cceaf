//! Readiness: each node's state and the set of nodes ready to start, in the order the graph
//! file declares them. A node is ready when every producer it reads is done; a failure skips
//! what depends on it; a producer sent back to run again makes its consumer wait again.

use std::collections::{BTreeMap, BTreeSet};

use crate::events::{Event, EventSink};
use crate::graph::ResolvedGraph;
use crate::shard::ShardSelection;
use crate::store::OutputRecord;

#[derive(Debug, Clone, PartialEq)]
pub(super) enum State {
    Waiting,
    Ready,
    Running,
    Done { outputs: BTreeMap<String, OutputRecord>, ran: bool },
    Failed,
    Skipped(String),
}

pub(super) struct Board {
    pub(super) state: Vec<State>,
    /// Ready nodes by index, which is their order in the graph file: they start in that order.
    ready: BTreeSet<usize>,
    dependents: Vec<Vec<usize>>,
    /// Nodes of other shards, never run here.
    pub(super) left_out: usize,
}

impl Board {
    /// Every node waiting, those without inputs ready; with a shard, the gathered nodes and
    /// other shards' nodes skipped (the gathered ones with an event, since a user asked for them).
    pub(super) fn new(graph: &ResolvedGraph, shard: Option<&ShardSelection>, events: &dyn EventSink) -> Self {
        let n = graph.nodes.len();
        let mut board = Board { state: vec![State::Waiting; n], ready: BTreeSet::new(), dependents: graph.dependents(), left_out: 0 };
        if let Some(shard) = shard {
            let gathered = format!(
                "gathers every foreach item: runs when the graph runs without --shard (this is shard {}/{})",
                shard.index, shard.count
            );
            for &i in &shard.gathered {
                board.skip(i, &gathered, events, &graph.nodes[i].id);
            }
            for (st, runs) in board.state.iter_mut().zip(&shard.runs) {
                if !runs && *st == State::Waiting {
                    *st = State::Skipped(format!("belongs to another shard than {}/{}", shard.index, shard.count));
                    board.left_out += 1;
                }
            }
        }
        for i in 0..n {
            if board.state[i] == State::Waiting && graph.nodes[i].inputs.values().all(Vec::is_empty) {
                board.make_ready(i);
            }
        }
        board
    }

    fn make_ready(&mut self, i: usize) {
        self.state[i] = State::Ready;
        self.ready.insert(i);
    }

    pub(super) fn pop_ready(&mut self) -> Option<usize> {
        self.ready.pop_first()
    }

    pub(super) fn has_ready(&self) -> bool {
        !self.ready.is_empty()
    }

    /// Puts back nodes that were popped but could not start yet (no free slot).
    pub(super) fn defer(&mut self, nodes: Vec<usize>) {
        self.ready.extend(nodes);
    }

    /// Whether every producer node `i` reads is done.
    pub(super) fn inputs_done(&self, graph: &ResolvedGraph, i: usize) -> bool {
        graph.nodes[i].inputs.values().flatten().all(|r| matches!(self.state[r.node], State::Done { .. }))
    }

    /// Node `i` is done: the dependents whose inputs are now all done become ready.
    pub(super) fn finish(&mut self, graph: &ResolvedGraph, i: usize, outputs: BTreeMap<String, OutputRecord>, ran: bool) {
        self.state[i] = State::Done { outputs, ran };
        for d in self.dependents[i].clone() {
            if self.state[d] == State::Waiting && self.inputs_done(graph, d) {
                self.make_ready(d);
            }
        }
    }

    pub(super) fn start(&mut self, i: usize) {
        self.state[i] = State::Running;
    }

    /// Back to waiting (for a producer sent back to run).
    pub(super) fn wait(&mut self, i: usize) {
        self.state[i] = State::Waiting;
    }

    /// `producer`'s output vanished from the cache while `consumer` read it: the producer runs
    /// again, and the consumer waits for it.
    pub(super) fn send_back(&mut self, producer: usize, consumer: usize) {
        self.make_ready(producer);
        self.wait(consumer);
    }

    pub(super) fn skip(&mut self, i: usize, why: &str, events: &dyn EventSink, id: &str) {
        self.state[i] = State::Skipped(why.to_string());
        events.event(&Event::NodeSkipped { node: id.to_string(), because: why.to_string() });
    }

    /// Node `i` failed: everything that depends on it, directly or not, is skipped.
    pub(super) fn fail(&mut self, graph: &ResolvedGraph, i: usize, events: &dyn EventSink) {
        self.state[i] = State::Failed;
        let why = format!("upstream `{}` failed", graph.nodes[i].id);
        let mut stack = self.dependents[i].clone();
        while let Some(d) = stack.pop() {
            if matches!(self.state[d], State::Waiting | State::Ready) {
                self.skip(d, &why, events, &graph.nodes[d].id);
                stack.extend(self.dependents[d].iter().copied());
            }
        }
    }

    /// Every node not done, failed or skipped when the run ends, with `why_for(node)`.
    pub(super) fn skip_unfinished(&mut self, graph: &ResolvedGraph, events: &dyn EventSink, why_for: impl Fn(usize) -> String) {
        for i in 0..self.state.len() {
            if matches!(self.state[i], State::Waiting | State::Ready | State::Running) {
                self.skip(i, &why_for(i), events, &graph.nodes[i].id);
            }
        }
    }

    pub(super) fn outputs(&self, i: usize) -> Option<&BTreeMap<String, OutputRecord>> {
        match &self.state[i] {
            State::Done { outputs, .. } => Some(outputs),
            _ => None,
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use std::collections::BTreeMap;
    use std::sync::Mutex;

    use super::*;
    use crate::Digest;
    use crate::graph::{OutRef, ResolvedNode};
    use crate::schema::ArtifactType;

    /// A graph of `kind` nodes named `n0`, `n1`, ...; `inputs[i]` lists the nodes `i` reads.
    pub(crate) fn graph(inputs: &[&[usize]]) -> ResolvedGraph {
        let nodes = inputs
            .iter()
            .enumerate()
            .map(|(i, from)| ResolvedNode {
                id: format!("n{i}"),
                kind: "k".into(),
                params: BTreeMap::new(),
                inputs: if from.is_empty() {
                    BTreeMap::new()
                } else {
                    BTreeMap::from([("in".to_string(), from.iter().map(|&node| OutRef { node, port: "out".into() }).collect())])
                },
                group: None,
                decl_span: 0..0,
                path_origins: BTreeMap::new(),
            })
            .collect();
        ResolvedGraph {
            name: "g".into(),
            nodes,
            order: (0..inputs.len()).collect(),
            outputs: Vec::new(),
            params: Vec::new(),
            graph_args: Vec::new(),
        }
    }

    #[derive(Default)]
    pub(crate) struct Recorder(pub(crate) Mutex<Vec<Event>>);

    impl EventSink for Recorder {
        fn event(&self, e: &Event) {
            self.0.lock().expect("events").push(e.clone());
        }
    }

    fn out() -> BTreeMap<String, OutputRecord> {
        BTreeMap::from([("out".into(), OutputRecord { digest: Digest::of(b"x"), ty: ArtifactType::known("text"), size: 1 })])
    }

    fn drain(b: &mut Board) -> Vec<usize> {
        std::iter::from_fn(|| b.pop_ready()).collect()
    }

    #[test]
    fn roots_are_ready_in_declaration_order_and_a_node_waits_for_all_its_inputs() {
        // n0, n1 roots; n2 reads both; n3 reads n2.
        let g = graph(&[&[], &[], &[0, 1], &[2]]);
        let events = Recorder::default();
        let mut b = Board::new(&g, None, &events);
        assert_eq!(drain(&mut b), [0, 1]);
        b.finish(&g, 1, out(), true);
        assert!(!b.has_ready(), "n2 still waits for n0");
        b.finish(&g, 0, out(), false);
        assert_eq!(drain(&mut b), [2]);
        b.defer(vec![2]);
        assert_eq!(drain(&mut b), [2], "a deferred node is ready again");
        b.finish(&g, 2, out(), true);
        assert_eq!(drain(&mut b), [3]);
    }

    #[test]
    fn a_failure_skips_everything_downstream_and_nothing_else() {
        let g = graph(&[&[], &[0], &[1], &[]]);
        let events = Recorder::default();
        let mut b = Board::new(&g, None, &events);
        assert_eq!(drain(&mut b), [0, 3]);
        b.fail(&g, 0, &events);
        assert_eq!(b.state[1], State::Skipped("upstream `n0` failed".into()));
        assert_eq!(b.state[2], State::Skipped("upstream `n0` failed".into()));
        assert_eq!(b.state[3], State::Ready);
        let skipped: Vec<String> = events
            .0
            .lock()
            .expect("events")
            .iter()
            .filter_map(|e| match e {
                Event::NodeSkipped { node, .. } => Some(node.clone()),
                _ => None,
            })
            .collect();
        assert_eq!(skipped, ["n1", "n2"]);
    }

    #[test]
    fn a_producer_sent_back_runs_again_and_its_consumers_wait_for_it() {
        let g = graph(&[&[], &[0], &[0]]);
        let events = Recorder::default();
        let mut b = Board::new(&g, None, &events);
        drain(&mut b);
        b.finish(&g, 0, out(), false);
        assert_eq!(drain(&mut b), [1, 2]);
        b.start(1);
        b.defer(vec![2]); // no free slot for n2
        b.send_back(0, 1); // n1 found n0's output gone
        assert_eq!(b.state[1], State::Waiting);
        assert_eq!(drain(&mut b), [0, 2]);
        // What dispatch does with n2: its producer is no longer done, so it waits too.
        assert!(!b.inputs_done(&g, 2));
        b.wait(2);
        b.start(0);
        b.finish(&g, 0, out(), true);
        assert_eq!(drain(&mut b), [1, 2], "both start once n0 is done again");
    }

    #[test]
    fn a_shard_skips_other_shards_nodes_quietly_and_gathered_ones_with_an_event() {
        let g = graph(&[&[], &[], &[0, 1]]);
        let shard = ShardSelection { index: 0, count: 2, runs: vec![true, false, false], gathered: vec![2], items: Vec::new() };
        let events = Recorder::default();
        let mut b = Board::new(&g, Some(&shard), &events);
        assert_eq!(drain(&mut b), [0]);
        assert_eq!(b.left_out, 1);
        assert!(matches!(&b.state[2], State::Skipped(why) if why.starts_with("gathers every foreach item")));
        assert_eq!(events.0.lock().expect("events").len(), 1);
    }

    #[test]
    fn at_the_end_unfinished_nodes_are_skipped_with_their_reason() {
        let g = graph(&[&[], &[0], &[1]]);
        let events = Recorder::default();
        let mut b = Board::new(&g, None, &events);
        drain(&mut b);
        b.start(0);
        b.skip_unfinished(&g, &events, |i| format!("cancelled ({i})"));
        assert_eq!(b.state, [0, 1, 2].map(|i| State::Skipped(format!("cancelled ({i})"))));
    }
}
