//! Integration tests: the real CLI (`n2p-test` = `n2p` plus test-only kinds, and the shipped
//! `n2p`), each in its own temp directory with a scrubbed environment.

mod diagnostics;
mod llm;
mod pipelines;
mod plugins;
mod robustness;
mod runs;
mod shipped;

use n2p_tests::harness::Dir;

pub fn dir(name: &str) -> Dir {
    Dir::new(name, env!("CARGO_BIN_EXE_n2p-test"))
}
