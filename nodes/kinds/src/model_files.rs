//! Model files by content: digests of the files a model kind read, where this process found
//! them, and models loaded once per process.

use crate::artifacts::FileDigest;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, LazyLock, Mutex};

use n2p_engine::NodeError;

use n2p_clip::runtime::{HELP_LIBRARY, RuntimeError};

/// Digest -> a path holding those bytes, filled by `clip_model` and `text_model` runs in this process.
pub(crate) static FILES: LazyLock<Mutex<HashMap<String, PathBuf>>> = LazyLock::new(Default::default);

/// The value `cache` holds for `key`, else `load`'s, kept for the rest of the process: models
/// are loaded once however many nodes use them.
pub(crate) fn shared<K: std::hash::Hash + Eq, V>(
    cache: &Mutex<HashMap<K, Arc<V>>>,
    key: K,
    load: impl FnOnce() -> Result<V, NodeError>,
) -> Result<Arc<V>, NodeError> {
    if let Some(v) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
        return Ok(v);
    }
    let v = Arc::new(load()?);
    if let Ok(mut c) = cache.lock() {
        c.insert(key, v.clone());
    }
    Ok(v)
}

/// A model file's digest (remembered by the file's fingerprint through `ctx`, so an unchanged
/// 90 MB model is not hashed on every run), noted as where this process can find those bytes.
pub(crate) fn digest_file(path: &std::path::Path, ctx: Option<&n2p_engine::NodeContext<'_>>) -> Result<FileDigest, NodeError> {
    let digest = match ctx {
        Some(ctx) => ctx.file_digest(path)?,
        None => n2p_engine::files::digest_file(path, None).map_err(|e| NodeError::caused_by(format!("reading {}", path.display()), e))?,
    };
    let size = std::fs::metadata(path).map_err(|e| NodeError::caused_by(path.display().to_string(), e))?.len();
    let d = digest.hex();
    if let Ok(mut m) = FILES.lock() {
        m.insert(d.clone(), path.to_path_buf());
    }
    Ok(FileDigest { blake3: d, size })
}

pub(crate) fn path_of(d: &FileDigest) -> Result<PathBuf, NodeError> {
    FILES
        .lock()
        .ok()
        .and_then(|m| m.get(&d.blake3).cloned())
        .ok_or_else(|| NodeError::failed("the model's files were not resolved in this run; a `clip_model` node must feed this one"))
}

pub(crate) fn runtime_error(e: RuntimeError) -> NodeError {
    match e {
        RuntimeError::Library(_) => NodeError::failed_with_help(e.to_string(), HELP_LIBRARY),
        other => NodeError::failed(other.to_string()),
    }
}
