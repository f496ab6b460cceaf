//! `plugin`: a component's bytes as a bundle section, with its digest, manifest and the grants
//! the graph gave it.

use serde::{Deserialize, Serialize};

use n2p_plugin_host::{Grants, Manifest, PluginKind};

/// The bundle header of a `plugin` artifact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PluginHeader {
    pub format: u32,
    pub kind: PluginKind,
    pub digest: String,
    pub manifest: Manifest,
    pub grants: Grants,
}
