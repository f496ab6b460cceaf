//! One rule for a cache hit (issue 29): for random graphs and random damage to the cache, a node
//! `graph plan` calls cached is not run by `graph run`, and a node it says will run because its
//! key is not cached does run. The library is driven directly (the CLI's planner and executor),
//! so a hundred graphs cost less than one CLI test.

use std::collections::BTreeSet;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use n2p_engine::diag::SourceFile;
use n2p_engine::events::{Event, EventSink};
use n2p_engine::exec::{ExecOptions, execute};
use n2p_engine::graph::PathDirs;
use n2p_engine::plan::{PlanReason, PlanState, Planner};
use n2p_engine::store::{ActionRecord, LocalStore, LockMode, SharedStore, Store};
use n2p_engine::{Digest, Registry};
use proptest::prelude::*;

/// One node of a generated graph: `text` with a word, or a kind over earlier nodes.
#[derive(Debug, Clone)]
enum GenNode {
    Text(u8),
    Upper(usize),
    Lower(usize),
    Concat(Vec<usize>),
}

/// What happens to one action record between the two runs.
#[derive(Debug, Clone, Copy)]
enum Damage {
    Keep,
    /// The record loses its declared outputs (a record another build wrote, or a torn one).
    DropOutputs,
    DeleteRecord,
    /// The blobs it names are gone (a gc, a partial copy).
    DeleteBlobs,
}

fn gen_graph() -> impl Strategy<Value = Vec<GenNode>> {
    (2usize..8).prop_flat_map(|n| {
        let nodes: Vec<BoxedStrategy<GenNode>> = (0..n)
            .map(|i| {
                // Few words, so outputs coincide and records share blobs.
                let text = (0u8..3).prop_map(GenNode::Text).boxed();
                if i == 0 {
                    return text;
                }
                prop_oneof![
                    text,
                    (0..i).prop_map(GenNode::Upper),
                    (0..i).prop_map(GenNode::Lower),
                    proptest::collection::vec(0..i, 1..4).prop_map(GenNode::Concat),
                ]
                .boxed()
            })
            .collect();
        nodes
    })
}

fn gen_damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        2 => Just(Damage::Keep),
        1 => Just(Damage::DropOutputs),
        1 => Just(Damage::DeleteRecord),
        1 => Just(Damage::DeleteBlobs),
    ]
}

fn graph_text(nodes: &[GenNode]) -> String {
    let words = ["a", "A", "b"];
    let node = |i: usize, n: &GenNode| match n {
        GenNode::Text(w) => format!(r#"Node(id: "n{i}", kind: "text", params: {{ "text": "{}" }}),"#, words[*w as usize]),
        GenNode::Upper(u) => format!(r#"Node(id: "n{i}", kind: "upper", inputs: {{ "text": "n{u}.text" }}),"#),
        GenNode::Lower(u) => format!(r#"Node(id: "n{i}", kind: "lower", inputs: {{ "text": "n{u}.text" }}),"#),
        GenNode::Concat(us) => {
            let parts: Vec<String> = us.iter().map(|u| format!(r#""n{u}.text""#)).collect();
            format!(r#"Node(id: "n{i}", kind: "concat", inputs: {{ "parts": [{}] }}),"#, parts.join(", "))
        }
    };
    let body: Vec<String> = nodes.iter().enumerate().map(|(i, n)| node(i, n)).collect();
    format!("Graph(name: \"random\", nodes: [\n{}\n], outputs: {{ \"out\": \"n{}.text\" }})", body.join("\n"), nodes.len() - 1)
}

/// The nodes a run started, with their keys, and the blobs the nodes that ran produced.
#[derive(Default)]
struct Started(Mutex<BTreeSet<(String, Digest)>>, Mutex<BTreeSet<Digest>>);

impl EventSink for Started {
    fn event(&self, event: &Event) {
        match event {
            Event::NodeStarted { node, key, .. } => {
                self.0.lock().expect("not poisoned").insert((node.clone(), *key));
            }
            Event::NodeFinished { outputs, .. } => self.1.lock().expect("not poisoned").extend(outputs.values().copied()),
            _ => {}
        }
    }
}

type Nodes = BTreeSet<(String, Digest)>;

/// Plans and runs once; returns the nodes the plan calls cached, those it says run for want of a
/// cached key, and those the run started, each with its key, and the blobs the run produced.
fn plan_and_run(
    registry: &Arc<Registry>,
    store: &LocalStore,
    text: &str,
    root: &std::path::Path,
) -> (Nodes, Nodes, Nodes, BTreeSet<Digest>) {
    let dirs = PathDirs { graph: root.to_path_buf(), cwd: root.to_path_buf() };
    let mut planner = Planner::new(registry.clone(), SourceFile::new("random.ron", text), dirs, Vec::new(), Vec::new());
    let graph = planner.resolved().expect("the generated graph resolves");
    let plan = planner.plan(store).expect("store").expect("plans");
    let (mut cached, mut missing) = (BTreeSet::new(), BTreeSet::new());
    for (node, state) in graph.nodes.iter().zip(&plan.states) {
        match state {
            PlanState::Cached { key, .. } => {
                cached.insert((node.id.clone(), *key));
            }
            PlanState::Run { key: Some((key, _)), reason: PlanReason::NotCached } => {
                missing.insert((node.id.clone(), *key));
            }
            PlanState::Run { .. } => {}
        }
    }
    let previous = store.get_run(&graph.name).expect("store");
    let sink = Started::default();
    let opts = ExecOptions { jobs: 1, ..ExecOptions::default() };
    let (summary, _) = execute(registry, store, &graph, previous.as_ref(), &opts, &AtomicBool::new(false), &sink).expect("store");
    assert_eq!(summary.failed, 0, "the test kinds do not fail: {:?}\n{text}", summary.failures);
    (cached, missing, sink.0.into_inner().expect("not poisoned"), sink.1.into_inner().expect("not poisoned"))
}

/// Every action record in the store, by path, decoded.
fn records(root: &std::path::Path) -> Vec<(std::path::PathBuf, ActionRecord)> {
    let mut out = Vec::new();
    let Ok(shards) = std::fs::read_dir(root.join("actions")) else { return out };
    for shard in shards {
        for file in std::fs::read_dir(shard.expect("shard").path()).expect("shard dir") {
            let path = file.expect("record").path();
            let key: Digest = path.file_stem().and_then(|s| s.to_str()).expect("name").parse().expect("digest");
            let rec = ActionRecord::decode(&std::fs::read(&path).expect("reads"), &key).expect("decodes");
            out.push((path, rec));
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn damage(root: &std::path::Path, damages: &[Damage]) {
    for ((path, mut rec), d) in records(root).into_iter().zip(damages.iter().cycle()) {
        match d {
            Damage::Keep => {}
            Damage::DropOutputs => {
                rec.outputs.clear();
                std::fs::write(&path, rec.encode().expect("encodes")).expect("writes");
            }
            Damage::DeleteRecord => std::fs::remove_file(&path).expect("removes"),
            Damage::DeleteBlobs => {
                for o in rec.outputs.values() {
                    let hex = o.digest.hex();
                    // Shared blobs may already be gone.
                    let _ = std::fs::remove_file(root.join("blobs").join(&hex[..2]).join(&hex));
                }
            }
        }
    }
}

/// Plans and runs a graph, damages its cache, then checks that a second plan and run agree.
fn plan_and_run_agree(nodes: &[GenNode], damages: &[Damage]) -> Result<(), TestCaseError> {
    let registry = Arc::new(n2p_tests::kinds::registry().expect("registry"));
    let tmp = tempfile::tempdir().expect("temp dir");
    let cache = tmp.path().join("cache");
    let text = graph_text(nodes);
    let store = LocalStore::open(&cache, LockMode::Shared).expect("opens");
    plan_and_run(&registry, &store, &text, tmp.path());
    damage(&cache, damages);
    let (cached, missing, started, produced) = plan_and_run(&registry, &store, &text, tmp.path());
    let started_ids: BTreeSet<&String> = started.iter().map(|(id, _)| id).collect();
    let started_keys: BTreeSet<&Digest> = started.iter().map(|(_, k)| k).collect();
    for (id, _) in &cached {
        prop_assert!(!started_ids.contains(id), "`{}` planned as cached but run\n{}", id, text);
    }
    // Two nodes of one key run once: the second reuses the first's result. And a node whose
    // record stood but whose blobs were gone is reused when a node that ran before it made the
    // same bytes again (blobs are shared by content): the rule is the same, the store changed
    // between the plan and the dispatch.
    for (id, key) in &missing {
        let remade = store
            .get_action(key)
            .expect("store")
            .is_some_and(|rec| !rec.outputs.is_empty() && rec.outputs.values().all(|o| produced.contains(&o.digest)));
        prop_assert!(started_keys.contains(key) || remade, "`{}` planned to run (not cached) but reused\n{}", id, text);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn plan_and_run_agree_on_every_cache_hit(nodes in gen_graph(), damages in proptest::collection::vec(gen_damage(), 1..8)) {
        plan_and_run_agree(&nodes, &damages)?;
    }
}

/// Regression (a failure of the property above): `n1` (upper of "a") and `n2` (the text "A")
/// share a blob; with every blob deleted all three are planned to run, and `n1`'s run makes the
/// blob again, so `n2` is reused. That is the one rule applied to a store that changed during
/// the run.
#[test]
fn a_node_whose_shared_blob_an_earlier_node_remade_is_reused() {
    let nodes = [GenNode::Text(0), GenNode::Upper(0), GenNode::Text(1)];
    plan_and_run_agree(&nodes, &[Damage::DeleteBlobs]).unwrap_or_else(|e| panic!("{e}"));
}
