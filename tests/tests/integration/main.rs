//! Integration tests: the real CLI (`n2p-test` = `n2p` plus test-only kinds, and the shipped
//! `n2p`), each in its own temp directory with a scrubbed environment.

mod deploy;
mod diagnostics;
mod llm;
mod pipelines;
mod plugins;
mod remote;
mod robustness;
mod runs;
mod shipped;

use std::path::PathBuf;

use n2p_tests::harness::{Dir, Ran};

pub fn dir(name: &str) -> Dir {
    Dir::new(name, env!("CARGO_BIN_EXE_n2p-test"))
}

/// The repository's root (shipped graphs, scene descriptions, the plugin SDK).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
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
