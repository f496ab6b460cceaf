//! Files the sink kinds write beside the cache (reports, physics exports).

use std::path::Path;

use n2p_engine::NodeError;

/// Writes a file that readers never see half-written: a temporary beside it, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), NodeError> {
    let tmp = path.with_extension("n2p-tmp");
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| NodeError::failed(format!("writing {}: {e}", path.display())))
}

/// A domain error (a view that does not decode, say) as a node failure.
pub(crate) fn failed(e: impl std::fmt::Display) -> NodeError {
    NodeError::failed(e.to_string())
}
