//! Materials from language: property definitions, the reply grammar, LLM providers, the
//! offline knowledge base, and the material dictionary artifact.

pub mod grammar;
pub mod kb;
pub mod property;
pub mod provider;
