//! Helpers the kinds share. Files beside the cache (reports, physics exports) are written with
//! `NodeContext::write_file`, which also remembers them for the next run.

use n2p_engine::NodeError;

/// A domain error (a view that does not decode, say) as a node failure.
pub(crate) fn failed(e: impl std::fmt::Display) -> NodeError {
    NodeError::failed(e.to_string())
}
