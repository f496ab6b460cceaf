//! Materials from language: property definitions (`property`, one file per built-in property
//! under `properties`), prompt composition (`prompt`), the reply grammar, LLM providers, and
//! the offline knowledge base with its provider. Artifact formats built on these live in
//! `n2p-kinds`.

pub mod grammar;
pub mod kb;
pub mod keys;
pub mod offline;
pub mod ollama;
pub mod prompt;
pub mod properties;
pub mod property;
pub mod provider;
pub mod reply_units;
pub mod structured;

pub use grammar::Entry;
/// The unit table replies and plugins' units are read with.
pub use n2p_units as units;
