//! The `n2p` command line. The binary registers the built-in node kinds and calls [`main_with`];
//! the test harness calls it with extra test-only kinds.

mod cli;
mod output;
pub mod render;

pub use cli::{exit, main_with, parse_size};
