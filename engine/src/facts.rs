//! Facts: small notes a node kind keeps on this machine across runs, in the local cache, such
//! as which reply format an LLM server accepts. A fact is never part of a key or an artifact: it
//! only saves work a node would otherwise redo (a request the server refuses), so a lost or
//! stale fact costs a request, never a wrong result.

/// Where facts are kept (the local cache implements it).
pub trait FactMemo: Send + Sync {
    fn recall_fact(&self, topic: &str, key: &str) -> Option<String>;
    /// Best effort: a fact not kept is only learnt again.
    fn remember_fact(&self, topic: &str, key: &str, value: &str);
}

/// A fact's file name under its topic: the key's digest (keys hold URLs and model names).
pub fn fact_file(topic: &str, key: &str) -> std::path::PathBuf {
    let topic: String = topic.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    std::path::Path::new(&topic).join(crate::Digest::of(key.as_bytes()).hex())
}
