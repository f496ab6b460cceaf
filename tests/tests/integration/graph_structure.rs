//! The shipped graphs' node structure, held to a snapshot (issue 29, part 1): every node's kind,
//! parameter values and the structure of what feeds it, digested. A key is a function of exactly
//! these (and the kind's code, which kinds.lock holds), so refactoring a graph into graphs it
//! uses, renaming nodes or moving parameter declarations re-runs nothing while the snapshot
//! holds. A change that means to re-key nodes updates it, with its reason:
//!
//!     N2P_UPDATE_GRAPH_STRUCTURE="why" cargo test -p n2p-tests --test integration graph_structure

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

use n2p_engine::diag::SourceFile;
use n2p_engine::graph::{PathDirs, ResolvedGraph};
use n2p_engine::plan::Planner;
use n2p_engine::value::Value;

use crate::repo;

const SNAPSHOT: &str = "tests/tests/snapshots/graph-structure.txt";

/// `path` with `.` and `..` taken out, relative to the repository (or the test's dataset) when it
/// lies in it.
fn shown(path: &str, root: &Path, data: &Path) -> String {
    let mut out = PathBuf::new();
    for c in Path::new(path).components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other.as_os_str()),
        }
    }
    if let Ok(p) = out.strip_prefix(data) {
        return format!("<dataset>/{}", p.display());
    }
    out.strip_prefix(root).map(|p| format!("<repo>/{}", p.display())).unwrap_or_else(|_| out.display().to_string())
}

fn value_text(v: &Value, root: &Path, data: &Path) -> String {
    match v {
        Value::Str(s) if s.starts_with('/') => shown(s, root, data),
        Value::List(items) => format!("[{}]", items.iter().map(|i| value_text(i, root, data)).collect::<Vec<_>>().join(", ")),
        other => format!("{other:?}"),
    }
}

/// Each node's structural digest, in the graph's topological order.
fn node_digests(g: &ResolvedGraph, root: &Path, data: &Path) -> Vec<String> {
    let mut digests = vec![String::new(); g.nodes.len()];
    for &i in &g.order {
        let n = &g.nodes[i];
        let mut text = format!("kind {}\n", n.kind);
        for (name, v) in &n.params {
            text.push_str(&format!("param {name} = {}\n", value_text(v, root, data)));
        }
        for (port, refs) in &n.inputs {
            let from: Vec<String> = refs.iter().map(|r| format!("{}.{}", digests[r.node], r.port)).collect();
            text.push_str(&format!("input {port} <- {}\n", from.join(", ")));
        }
        digests[i] = blake3::hash(text.as_bytes()).to_hex()[..16].to_string();
        if std::env::var_os("N2P_GRAPH_STRUCTURE_SHOW").is_some() {
            eprintln!("{} {} = {}\n{text}", g.name, n.id, digests[i]);
        }
    }
    digests
}

/// One line per shipped graph: its nodes' digests as a sorted multiset, and each output's.
fn structure() -> String {
    let root = repo().canonicalize().expect("the repository");
    let registry = Arc::new(n2p_kinds::builtin_registry().expect("the shipped registry"));
    let tmp = tempfile::tempdir().expect("temp dir");
    let dataset = tmp.path().join("abo");
    std::fs::create_dir_all(&dataset).expect("dataset dir");
    std::fs::write(dataset.join("splits.json"), r#"{"train": ["a"], "val": ["b"], "test": ["c", "d"]}"#).expect("splits");
    let mut graphs: Vec<PathBuf> = std::fs::read_dir(root.join("graphs"))
        .expect("graphs/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    graphs.sort();
    let mut out = String::new();
    for path in graphs {
        let text = std::fs::read_to_string(&path).expect("graph file");
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let dirs = PathDirs { graph: root.join("graphs"), cwd: root.clone() };
        let resolve = |overrides: Vec<SourceFile>| {
            Planner::new(registry.clone(), SourceFile::new(name.clone(), text.clone()), dirs.clone(), overrides, Vec::new()).resolved()
        };
        // A batch graph (its own foreach or a used file's) resolves only with a dataset's splits.
        let g = resolve(Vec::new())
            .or_else(|_| resolve(vec![SourceFile::new("--set", format!("dataset={}", dataset.display()))]))
            .unwrap_or_else(|d| panic!("{name} does not resolve: {d:?}"));
        let digests = node_digests(&g, &root, &dataset);
        let mut sorted = digests.clone();
        sorted.sort();
        out.push_str(&format!("{name} nodes {}\n", sorted.join(" ")));
        let outputs: BTreeMap<&str, Vec<String>> = g
            .outputs
            .iter()
            .map(|(o, refs)| (o.as_str(), refs.iter().map(|r| format!("{}.{}", digests[r.node], r.port)).collect()))
            .collect();
        for (o, refs) in outputs {
            out.push_str(&format!("{name} output {o} {}\n", refs.join(" ")));
        }
    }
    out
}

#[test]
fn refactoring_the_shipped_graphs_keeps_every_nodes_structure_and_so_its_key() {
    let now = structure();
    let path = repo().join(SNAPSHOT);
    if let Ok(reason) = std::env::var("N2P_UPDATE_GRAPH_STRUCTURE") {
        assert!(reason.len() > 3, "N2P_UPDATE_GRAPH_STRUCTURE takes the reason the shipped graphs' nodes change, in words");
        std::fs::write(&path, format!("# {reason}\n{now}")).expect("write the snapshot");
        return;
    }
    let before = std::fs::read_to_string(&path).unwrap_or_default();
    let before: String = before.lines().filter(|l| !l.starts_with('#')).map(|l| format!("{l}\n")).collect();
    if before != now {
        let changed: Vec<&str> = now.lines().filter(|l| !before.lines().any(|b| b == *l)).collect();
        panic!(
            "the shipped graphs' node structure changed, so their keys do and their nodes re-run:\n{}\n\
             if that is meant, update {SNAPSHOT} with N2P_UPDATE_GRAPH_STRUCTURE=\"why\"",
            changed.join("\n")
        );
    }
}
