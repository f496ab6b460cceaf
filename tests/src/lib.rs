//! Test support: test-only node kinds and a hermetic harness for driving the CLI.

pub mod fake_llm;
pub mod harness;
pub mod kinds;
pub mod s3;
