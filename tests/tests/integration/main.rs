//! Integration tests: the real CLI (`n2p-test` = `n2p` plus test-only kinds, and the shipped
//! `n2p`), each in its own temp directory with a scrubbed environment.

mod captures;
mod deploy;
mod diagnostics;
mod docs;
mod fingerprints;
mod graph_structure;
mod hit_rule;
mod llm;
mod pipelines;
mod plugins;
mod remote;
mod robustness;
mod runs;
mod shipped;
mod structured;
mod subgraphs;

use std::path::PathBuf;

use n2p_tests::harness::{Dir, Ran};

pub fn dir(name: &str) -> Dir {
    Dir::new(name, env!("CARGO_BIN_EXE_n2p-test"))
}

/// The repository's root (shipped graphs, scene descriptions, the plugin SDK).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A graph with a `foreach` over the `test` split of `data/`: each item's text is read (volatile)
/// and upper-cased, and `all` gathers them.
pub const SCENES: &str = r#"Graph(
    name: "scenes",
    params: { "dataset": Path(default: "data") },
    foreach: [
        ForEach(
            id: "each",
            over: Split(dataset: Param("dataset"), split: "test"),
            var: "scene",
            nodes: [
                Node(id: "load", kind: "read_file", params: { "path": Fmt("{dataset}/scenes/{scene}.txt") }),
                Node(id: "shout", kind: "upper", inputs: { "text": "load.text" }),
            ],
        ),
    ],
    nodes: [ Node(id: "all", kind: "concat", params: { "sep": "|" }, inputs: { "parts": "each.shout.text" }) ],
    outputs: { "all": "all.text" },
)"#;

/// `g.ron` (the [`SCENES`] graph) and its data: `data/splits.json` with `items` in `test` (and
/// one `train` item), and `data/scenes/<item>.txt` reading `scene <item>`.
pub fn write_scenes(d: &Dir, items: &[&str]) {
    d.create("g.ron", SCENES);
    let list: Vec<String> = items.iter().map(|s| format!("\"{s}\"")).collect();
    d.create("data/splits.json", &format!(r#"{{"train": ["x"], "test": [{}]}}"#, list.join(", ")));
    for s in items {
        d.create(&format!("data/scenes/{s}.txt"), &format!("scene {s}"));
    }
}

/// The digest of a run's output `name` (its first artifact).
pub fn output_digest(r: &Ran, name: &str) -> String {
    r.summary()["outputs"][name][0].as_str().unwrap_or_else(|| panic!("no output {name}{}", r.dump())).to_string()
}

/// A run's output `name` read back from the cache as JSON.
pub fn output_json(d: &Dir, r: &Ran, name: &str) -> serde_json::Value {
    let text = d.cmd(&["cache", "cat", &output_digest(r, name)]).ok().stdout;
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name} is not JSON ({e}): {text}"))
}
