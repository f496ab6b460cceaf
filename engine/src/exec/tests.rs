//! The scheduler's parts working together, driven by hand: a `Run` over a small graph of one
//! kind, a real local store, and worker results fed to it as a worker would send them.

use std::collections::BTreeMap;
use std::sync::Arc;

use crossbeam_channel::{Receiver, Sender, unbounded};

use super::board::State;
use super::board::tests::{Recorder, graph};
use super::job::{Job, JobResult};
use super::{ExecOptions, Run};
use crate::events::Event;
use crate::kind::{NodeContext, NodeError, NodeKind, Outputs};
use crate::registry::Registry;
use crate::schema::{ArtifactType, NodeSchema, Resource};
use crate::store::{LocalStore, LockMode, OutputRecord, Store};

struct Echo(NodeSchema);

impl NodeKind for Echo {
    fn schema(&self) -> &NodeSchema {
        &self.0
    }
    fn run(&self, _ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        Ok(BTreeMap::from([("out".to_string(), b"echo".to_vec())]))
    }
}

fn registry() -> Registry {
    let text = ArtifactType::known("text");
    let schema = NodeSchema::new("k", 1, "test").many_input("in", text.clone(), "in").output("out", text, "out");
    let mut r = Registry::new();
    r.register(Arc::new(Echo(schema))).expect("register");
    r
}

fn pools() -> (BTreeMap<Resource, Sender<Job>>, Receiver<Job>) {
    let (tx, rx) = unbounded();
    (BTreeMap::from([(Resource::Cpu, tx.clone()), (Resource::Gpu, tx.clone()), (Resource::Network, tx)]), rx)
}

fn done(node: usize, store: &dyn Store) -> JobResult {
    let digest = store.put_blob(format!("out of {node}").as_bytes()).expect("blob");
    let outputs = BTreeMap::from([("out".into(), OutputRecord { digest, ty: ArtifactType::known("text"), size: 8 })]);
    JobResult::Done { node, outputs, duration_ms: 1, from_cache: false, notes: Vec::new(), adopted: false }
}

fn sent(rx: &Receiver<Job>) -> Vec<usize> {
    rx.try_iter().map(|j| j.node).collect()
}

#[test]
fn ready_nodes_go_to_workers_within_their_slots_and_dependents_follow_completion() {
    let (dir, registry, events) = (tempfile::tempdir().expect("tmp"), registry(), Recorder::default());
    let store = LocalStore::open(dir.path(), LockMode::Shared).expect("store");
    // Three roots and a node reading all three, on one cpu slot.
    let g = graph(&[&[], &[], &[], &[0, 1, 2]]);
    let opts = ExecOptions { jobs: 1, ..ExecOptions::default() };
    let mut run = Run::new(&registry, &store, &g, None, &opts, &events);
    let (pools, rx) = pools();
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [0], "one cpu slot: one job, the others wait");
    run.complete(done(0, &store));
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [1], "a deferred node is not looked up twice, and starts when the slot frees");
    run.complete(done(1, &store));
    run.dispatch(&pools, false).expect("dispatch");
    run.complete(done(2, &store));
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [2, 3]);
    run.complete(done(3, &store));
    assert!(run.slots.idle() && !run.board.has_ready());
    let (summary, record) = run.finish(false, std::time::Instant::now()).expect("finish");
    assert_eq!((summary.ran, summary.failed, summary.skipped), (4, 0, 0));
    assert_eq!(record.nodes.len(), 4);
}

#[test]
fn a_lost_input_reruns_its_producer_once_and_a_second_loss_fails_the_consumer() {
    let (dir, registry, events) = (tempfile::tempdir().expect("tmp"), registry(), Recorder::default());
    let store = LocalStore::open(dir.path(), LockMode::Shared).expect("store");
    let g = graph(&[&[], &[0]]);
    let opts = ExecOptions { jobs: 2, ..ExecOptions::default() };
    let mut run = Run::new(&registry, &store, &g, None, &opts, &events);
    let (pools, rx) = pools();
    run.dispatch(&pools, false).expect("dispatch");
    run.complete(done(0, &store));
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [0, 1]);
    run.complete(JobResult::InputMissing { node: 1, producer: 0 });
    assert_eq!(run.board.state[1], State::Waiting);
    assert!(run.forced.contains(&0), "the producer runs again even though its record stands");
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [0]);
    assert!(run.reasons[0].0.contains("`n1` needs it"), "{}", run.reasons[0].0);
    run.complete(done(0, &store));
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [1]);
    run.complete(JobResult::InputMissing { node: 1, producer: 0 });
    assert_eq!(run.board.state[1], State::Failed);
    assert!(run.failures[0].error.contains("vanished from the cache twice"), "{:?}", run.failures);
}

#[test]
fn a_failure_stops_its_group_and_cancellation_skips_the_rest_with_its_reason() {
    let (dir, registry, events) = (tempfile::tempdir().expect("tmp"), registry(), Recorder::default());
    let store = LocalStore::open(dir.path(), LockMode::Shared).expect("store");
    // n0 -> n1, and two more roots; one slot, so n2 and n3 are still waiting when n0 fails.
    let g = graph(&[&[], &[0], &[], &[]]);
    let opts = ExecOptions { jobs: 1, ..ExecOptions::default() };
    let mut run = Run::new(&registry, &store, &g, None, &opts, &events);
    let (pools, rx) = pools();
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [0]);
    run.complete(JobResult::Failed { node: 0, error: NodeError::failed("broke") });
    assert_eq!(run.board.state[1], State::Skipped("upstream `n0` failed".into()));
    run.dispatch(&pools, false).expect("dispatch");
    assert!(sent(&rx).is_empty(), "without --keep-going the group stops");
    assert!(matches!(&run.board.state[2], State::Skipped(why) if why.contains("stopped after `n0` failed")));

    // With --keep-going the others run; a cancel then skips what has not started.
    let dir = tempfile::tempdir().expect("tmp");
    let store = LocalStore::open(dir.path(), LockMode::Shared).expect("store");
    let opts = ExecOptions { jobs: 1, keep_going: true, ..ExecOptions::default() };
    let mut run = Run::new(&registry, &store, &g, None, &opts, &events);
    run.dispatch(&pools, false).expect("dispatch");
    run.complete(JobResult::Failed { node: 0, error: NodeError::failed("broke") });
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [0, 2]);
    run.dispatch(&pools, true).expect("dispatch");
    assert_eq!(run.board.state[3], State::Skipped("cancelled".into()));
    let (summary, _) = run.finish(true, std::time::Instant::now()).expect("finish");
    assert!(summary.cancelled);
    assert_eq!(summary.failed, 1);
    let skipped: Vec<(String, String)> = events
        .0
        .lock()
        .expect("events")
        .iter()
        .filter_map(|e| match e {
            Event::NodeSkipped { node, because } => Some((node.clone(), because.clone())),
            _ => None,
        })
        .collect();
    assert!(skipped.contains(&("n2".into(), "cancelled".into())), "the running node is skipped as cancelled at the end: {skipped:?}");
}

/// Regression: two consumers that found one producer's output gone both wait for its one run
/// again; the second was failed as if the output had vanished twice.
#[test]
fn two_consumers_of_a_lost_output_wait_for_one_run_of_its_producer() {
    let (dir, registry, events) = (tempfile::tempdir().expect("tmp"), registry(), Recorder::default());
    let store = LocalStore::open(dir.path(), LockMode::Shared).expect("store");
    let g = graph(&[&[], &[0], &[0]]);
    let opts = ExecOptions { jobs: 3, ..ExecOptions::default() };
    let mut run = Run::new(&registry, &store, &g, None, &opts, &events);
    let (pools, rx) = pools();
    run.dispatch(&pools, false).expect("dispatch");
    run.complete(done(0, &store));
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [0, 1, 2]);
    run.complete(JobResult::InputMissing { node: 1, producer: 0 });
    run.complete(JobResult::InputMissing { node: 2, producer: 0 });
    assert!(run.failures.is_empty(), "{:?}", run.failures);
    assert_eq!((&run.board.state[1], &run.board.state[2]), (&State::Waiting, &State::Waiting));
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [0], "the producer runs once");
    run.complete(done(0, &store));
    run.dispatch(&pools, false).expect("dispatch");
    assert_eq!(sent(&rx), [1, 2], "and both consumers start again");
}
