//! `plugin`: reads a component (by path, or by installed name from `$N2P_PLUGIN_PATH` and the
//! data directory), checks it against the WIT worlds, and outputs it (bytes, digest, manifest,
//! the user's grants) as an artifact, so every node that uses it keys on the component's
//! digest; the language kinds take such artifacts on their `plugin`, `prompt_plugin` and
//! `provider_plugin` inputs.

use crate::artifacts::PluginHeader;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::artifacts::types;
use n2p_engine::{Artifact, NodeContext, Outputs, kind_params};
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value};
use n2p_plugin_host::{Grants, Host, Plugin, PluginError, PluginKind};

use crate::artifacts::Bundle;

/// Where compiled components are kept: `$N2P_PLUGIN_CACHE`, else the user cache directory.
pub fn compiled_cache_dir() -> PathBuf {
    std::env::var_os("N2P_PLUGIN_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| dirs::cache_dir().unwrap_or_else(|| PathBuf::from(".")).join("n2p").join("compiled-plugins"))
}

pub fn plugin_error(e: PluginError) -> NodeError {
    match &e {
        PluginError::Provider { retryable: true, .. } => NodeError::retryable(e.to_string()),
        PluginError::Call { stop: n2p_plugin_host::Stop::Refused(_), .. } => NodeError::failed_with_help(
            e.to_string(),
            "grant it on the graph's `plugin` node (allow_http / allow_secrets) if you trust the plugin with it",
        ),
        PluginError::Load { .. } | PluginError::World { .. } => NodeError::failed_with_help(
            e.to_string(),
            "`n2p plugin check FILE` shows what the component is; docs/plugins.md says how to build one",
        ),
        _ => NodeError::failed(e.to_string()),
    }
}

/// Loads a component from bytes (compiled cache on disk, shared engine).
pub fn load_component(bytes: &[u8], origin: &str) -> Result<Arc<Plugin>, PluginError> {
    Host::global(Some(&compiled_cache_dir()))?.load(bytes, origin)
}

fn list(s: &str) -> Vec<String> {
    s.split(',').map(str::trim).filter(|x| !x.is_empty()).map(str::to_string).collect()
}

kind_params! {
    pub struct Params {
        /// the component (.wasm); or leave it out and give `name`
        path: String = (ParamType::Path, Some(Value::Str(String::new()))),
        /// an installed plugin by name (`n2p plugin install`): found in $N2P_PLUGIN_PATH, then the user data directory's n2p/plugins
        name: String = (ParamType::Str, Some(Value::Str(String::new()))),
        /// comma-separated URL prefixes the plugin may reach (of those its manifest declares)
        allow_http: String = (ParamType::Str, Some(Value::Str(String::new()))),
        /// comma-separated secrets (environment variables) the host may put into its requests
        allow_secrets: String = (ParamType::Str, Some(Value::Str(String::new()))),
    }
}

/// A plugin artifact, loaded.
pub struct LoadedPlugin {
    pub plugin: Arc<Plugin>,
    pub grants: Grants,
}

pub fn from_artifact(a: &Artifact, want: PluginKind) -> Result<LoadedPlugin, NodeError> {
    let what = format!("plugin {}", a.digest.short());
    let b = Bundle::from_bytes(&a.bytes, &what)?;
    let h: PluginHeader = b.header(&what)?;
    let bytes = b.section("component").ok_or_else(|| NodeError::failed(format!("{what} has no component")))?;
    let plugin = load_component(bytes, &h.manifest.name).map_err(plugin_error)?;
    if plugin.kind != want {
        return Err(NodeError::failed_with_help(
            format!(
                "plugin `{}` is a {} plugin, wired where a {} plugin is expected",
                h.manifest.name,
                plugin.kind.as_str(),
                want.as_str()
            ),
            "wire it to the input of its kind: `plugin` (property), `prompt_plugin` or `provider_plugin`",
        ));
    }
    Ok(LoadedPlugin { plugin, grants: h.grants })
}

pub struct PluginNode {
    schema: NodeSchema,
}

impl PluginNode {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "plugin",
            2,
            "Loads a sandboxed plugin (a wasm32-wasip2 component of n2p:plugin@0.1.0: a property, a prompt transform or an LLM provider), checks it, and grants it capabilities. Its digest enters the key of every node it feeds.",
        )
        .params::<Params>()
        .output("plugin", types::PLUGIN, "the component, its manifest and its grants")
        .determinism(Determinism::Volatile);
        Self { schema }
    }
}

impl Default for PluginNode {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for PluginNode {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let (given, name) = (p.path.as_str(), p.name.as_str());
        let found;
        let path = match (given.is_empty(), name.is_empty()) {
            (false, true) => Path::new(given),
            (true, false) => {
                found = find_installed(name)?;
                ctx.note(format!("plugin `{name}`: {}", found.display()));
                found.as_path()
            }
            _ => {
                return Err(NodeError::failed_with_help(
                    "a `plugin` node needs exactly one of `path` and `name`",
                    "give `path` (a .wasm file) or `name` (an installed plugin, `n2p plugin list`)",
                ));
            }
        };
        // A plugin named by its path is that file: fingerprint it (one found by name depends on
        // what is installed, so it is looked up every run).
        if !given.is_empty() {
            ctx.track_file(path);
        }
        let bytes = std::fs::read(path).map_err(|e| {
            NodeError::failed_with_help(
                format!("cannot read plugin {}: {e}", path.display()),
                "scripts/build-plugins.sh builds the example plugins",
            )
        })?;
        let plugin = load_component(&bytes, &path.display().to_string()).map_err(plugin_error)?;
        let grants = Grants { http: list(p.allow_http.as_str()), secrets: list(p.allow_secrets.as_str()) };
        let m = &plugin.manifest;
        for h in &m.http {
            if !grants.http.iter().any(|g| h.starts_with(g.as_str())) {
                ctx.note(format!("plugin `{}` declares http {h}, which is not granted: its requests there will be refused", m.name));
            }
        }
        for s in &m.secrets {
            if !grants.secrets.contains(s) {
                ctx.note(format!("plugin `{}` declares secret {s}, which is not granted", m.name));
            }
        }
        let header = PluginHeader { format: 1, kind: plugin.kind, digest: plugin.digest.clone(), manifest: m.clone(), grants };
        let mut b = Bundle::new(&header)?;
        b.push("component", bytes);
        Ok(Outputs::from([("plugin".to_string(), b.to_bytes())]))
    }
}

/// Where installed plugins are looked up by name, in order: `$N2P_PLUGIN_PATH` (a `:`-separated
/// list of directories, an explicit override), then the user data directory's `n2p/plugins`
/// (where `n2p plugin install` puts them).
pub fn installed_dirs() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var_os("N2P_PLUGIN_PATH").map(|v| std::env::split_paths(&v).collect()).unwrap_or_default();
    if let Some(d) = install_dir() {
        dirs.push(d);
    }
    dirs
}

/// Where `n2p plugin install` copies components.
pub fn install_dir() -> Option<PathBuf> {
    dirs::data_dir().map(|d| d.join("n2p").join("plugins"))
}

/// A plugin's name as file stems and manifests may spell it: `youngs-modulus`, `youngs_modulus`.
pub fn normalise_name(name: &str) -> String {
    name.trim().to_ascii_lowercase().replace('-', "_")
}

/// The first `<name>.wasm` (any spelling of `-` / `_`) in [`installed_dirs`].
pub fn find_installed(name: &str) -> Result<PathBuf, NodeError> {
    let want = normalise_name(name);
    let dirs = installed_dirs();
    for d in &dirs {
        let Ok(entries) = std::fs::read_dir(d) else { continue };
        let mut files: Vec<PathBuf> = entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "wasm")).collect();
        files.sort();
        if let Some(f) = files.into_iter().find(|f| f.file_stem().is_some_and(|s| normalise_name(&s.to_string_lossy()) == want)) {
            return Ok(f);
        }
    }
    let looked: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    Err(NodeError::failed_with_help(
        format!("no installed plugin `{name}` (looked in {})", if looked.is_empty() { "no directory".into() } else { looked.join(", ") }),
        "`n2p plugin install FILE.wasm` installs one (`n2p plugin list` says where names are looked up); or give the node a `path`",
    ))
}
