//! The wasmtime host for n2p plugins (WIT package `n2p:plugin@0.1.0`, `plugins/wit/`).
//!
//! One shared [`Engine`] per process, compiled components cached on disk by content digest and
//! engine configuration, and every call in a fresh store under limits: fuel for property and
//! prompt plugins (deterministic), an epoch deadline for providers (wall clock), one memory budget
//! for all of a call's memories and tables, sleeps that cannot outlast the call (`limits`),
//! WASI with no files, no environment, and, for property and prompt plugins, a frozen clock and a
//! fixed-seed random source, so their outputs are pure. Providers may send HTTP only to URL
//! prefixes their manifest declares *and* the user grants; secrets are substituted by the host
//! into the request and are never readable by the guest.
//!
//! This crate knows nothing of nodes: it speaks the WIT interface in plain Rust types, and
//! `n2p-kinds` adapts them to its properties and providers.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use wasmtime::component::{Component, HasSelf, Linker, ResourceTable};
use wasmtime::{Config, Engine, Store, Trap};
use wasmtime_wasi::{WasiCtx, WasiCtxView, WasiView};

pub mod allow;
mod compiled;
mod limits;
pub use limits::MAX_RUNNING;
mod log;
pub mod manifest;
mod resolve;
pub mod secrets;

mod bindings {
    pub mod property {
        wasmtime::component::bindgen!({ path: "../../plugins/wit/n2p-plugin-0.1.0", world: "property-plugin" });
    }
    pub mod prompt {
        wasmtime::component::bindgen!({ path: "../../plugins/wit/n2p-plugin-0.1.0", world: "prompt-plugin" });
    }
    pub mod provider {
        wasmtime::component::bindgen!({ path: "../../plugins/wit/n2p-plugin-0.1.0", world: "provider-plugin" });
    }
}

/// The interface version this host speaks.
pub const WIT_PACKAGE: &str = "n2p:plugin@0.1.0";

/// Instructions a property or prompt call may execute (deterministic; well under a second of work).
pub const DEFAULT_FUEL: u64 = 500_000_000;
/// Memory a plugin call may hold: its linear memories and tables together.
pub const DEFAULT_MEMORY: usize = 64 << 20;
const EPOCH_TICK: Duration = Duration::from_millis(10);

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PluginKind {
    Property,
    Prompt,
    Provider,
}

impl PluginKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            PluginKind::Property => "property",
            PluginKind::Prompt => "prompt",
            PluginKind::Provider => "provider",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    pub name: String,
    pub version: String,
    pub description: String,
    pub http: Vec<String>,
    pub secrets: Vec<String>,
}

/// What the user grants a plugin (the graph's `plugin` node says it).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Grants {
    pub http: Vec<String>,
    pub secrets: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PropertyDef {
    pub name: String,
    pub unit: String,
    pub k: u32,
    pub temperature: f32,
    pub integrated: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: String,
    pub low: f64,
    pub high: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Parsed {
    Materials(Vec<Material>),
    UseHostGrammar,
    Invalid(String),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub role: String,
    pub content: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CompletionRequest {
    pub base_url: String,
    pub model: String,
    pub messages: Vec<Message>,
    pub temperature: f32,
    pub max_tokens: u32,
    pub seed: Option<i64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    pub text: String,
    pub prompt_tokens: u32,
    pub completion_tokens: u32,
}

/// Why a call stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    OutOfFuel,
    Deadline(Duration),
    Memory,
    Trap(String),
    /// A capability the plugin used that the manifest did not declare or the user did not grant.
    Refused(String),
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stop::OutOfFuel => f.write_str("it ran out of fuel (an endless loop, or far more work than a call needs)"),
            Stop::Deadline(d) => write!(f, "it ran past its {:.1} s deadline", d.as_secs_f64()),
            Stop::Memory => {
                write!(f, "it tried to grow its memory past {} MiB (its linear memories and tables together)", DEFAULT_MEMORY >> 20)
            }
            Stop::Trap(t) => write!(f, "it trapped: {t}"),
            Stop::Refused(c) => write!(f, "refused capability: {c}"),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PluginError {
    #[error("plugin {origin}: {message}")]
    Load { origin: String, message: String },
    #[error("plugin {origin} does not implement a world of {WIT_PACKAGE}: {message}")]
    World { origin: String, message: String },
    #[error("plugin `{plugin}` {version}: {export} failed: {stop}")]
    Call { plugin: String, version: String, export: String, stop: Stop },
    /// The provider answered with a typed error.
    #[error("plugin `{plugin}`: {message}")]
    Provider { plugin: String, message: String, status: Option<u16>, retryable: bool, invalid_input: bool },
}

struct State {
    wasi: WasiCtx,
    table: ResourceTable,
    limits: limits::CallLimits,
    /// When a provider's call must end; `None` for pure plugins (their clock is frozen).
    deadline: Option<Instant>,
    plugin: String,
    /// For providers: what requests may reach, and the refusals seen (a guest may swallow the
    /// error `send` returns; the host reports it anyway).
    http: Option<HttpAccess>,
    refused: Vec<String>,
    /// What this call may still log.
    log: log::Budget,
    /// This call's place among the calls running at once.
    _slot: limits::Slot<'static>,
}

struct HttpAccess {
    prefixes: Vec<allow::UrlPrefix>,
    secrets: Vec<String>,
    timeout: Duration,
}

impl WasiView for State {
    fn ctx(&mut self) -> WasiCtxView<'_> {
        WasiCtxView { ctx: &mut self.wasi, table: &mut self.table }
    }
}

impl bindings::provider::n2p::plugin::http::Host for State {
    fn send(
        &mut self,
        req: bindings::provider::n2p::plugin::types::HttpRequest,
    ) -> Result<bindings::provider::n2p::plugin::types::HttpResponse, String> {
        let Some(access) = &self.http else { return Err("this plugin may not send HTTP requests".into()) };
        let url = match allow::check_request(&req.url, &access.prefixes) {
            Ok(url) => url,
            Err(why) => {
                self.refused.push(why.clone());
                return Err(format!("refused: {why}"));
            }
        };
        let (headers, used) = match secrets::substitute(&req.headers, &access.secrets, |name| std::env::var(name).ok()) {
            Ok(h) => h,
            Err(secrets::Refusal::Capability(why)) => {
                self.refused.push(why.clone());
                return Err(format!("refused: {why}"));
            }
            Err(secrets::Refusal::Unset(name)) => return Err(format!("the secret {name} is granted but not set in the environment")),
        };
        // Redirects are not followed: a 3xx goes back to the guest, whose next request is checked
        // like this one (a redirect could otherwise carry a granted secret to any host).
        // No proxy from the environment: the connection goes to the address the resolver checked.
        let config = ureq::Agent::config_builder()
            .timeout_global(Some(access.timeout))
            .http_status_as_error(false)
            .max_redirects(0)
            .proxy(None)
            .build();
        let Some(host) = url.host().map(|h| h.to_owned()) else { return Err(format!("refused: {url} has no host")) };
        let refusal = Arc::new(Mutex::new(None));
        let resolver = resolve::CheckedResolver { host, refusal: refusal.clone() };
        let agent = ureq::Agent::with_parts(config, ureq::unversioned::transport::DefaultConnector::default(), resolver);
        let mut builder = ureq::http::Request::builder().method(req.method.as_str()).uri(url.as_str());
        for (k, v) in &headers {
            builder = builder.header(k.as_str(), v.as_str());
        }
        let request = builder.body(req.body).map_err(|e| format!("building the request: {e}"))?;
        let resp = match agent.run(request) {
            Ok(resp) => resp,
            Err(e) => {
                if let Some(why) = refusal.lock().ok().and_then(|r| r.clone()) {
                    self.refused.push(why.clone());
                    return Err(format!("refused: {why}"));
                }
                return Err(format!("HTTP: {e}"));
            }
        };
        let status = resp.status().as_u16();
        // A server may echo what it was sent: no spelling of a secret reaches the guest.
        let headers = resp
            .headers()
            .iter()
            .map(|(k, v)| (k.to_string(), String::from_utf8_lossy(&secrets::redact(v.as_bytes(), &used)).into_owned()))
            .collect();
        let body = resp.into_body().with_config().limit(16 << 20).read_to_vec().map_err(|e| format!("reading the response: {e}"))?;
        let body = secrets::redact(&body, &used);
        Ok(bindings::provider::n2p::plugin::types::HttpResponse { status, headers, body })
    }
}

/// A frozen clock: property and prompt plugins must not see time.
struct Frozen;
impl wasmtime_wasi::HostWallClock for Frozen {
    fn resolution(&self) -> Duration {
        Duration::from_secs(1)
    }
    fn now(&self) -> Duration {
        Duration::ZERO
    }
}
impl wasmtime_wasi::HostMonotonicClock for Frozen {
    fn resolution(&self) -> u64 {
        1_000_000_000
    }
    fn now(&self) -> u64 {
        0
    }
}

/// The process's plugin host.
pub struct Host {
    engine: Engine,
    cache_dir: Mutex<Option<PathBuf>>,
    loaded: Mutex<HashMap<String, Arc<Plugin>>>,
    ticker: AtomicBool,
    running: limits::Running,
}

static HOST: OnceLock<Result<Host, String>> = OnceLock::new();

impl Host {
    /// The shared host; `cache_dir` (first caller wins) keeps compiled components.
    pub fn global(cache_dir: Option<&Path>) -> Result<&'static Host, PluginError> {
        let h = HOST.get_or_init(|| {
            let mut c = Config::new();
            // Canonical NaNs and deterministic relaxed SIMD: a plugin's answer is the same bytes on
            // every machine, so a recorded result reproduces elsewhere.
            c.consume_fuel(true)
                .epoch_interruption(true)
                .wasm_component_model(true)
                .cranelift_nan_canonicalization(true)
                .relaxed_simd_deterministic(true);
            Engine::new(&c)
                .map(|engine| Host {
                    engine,
                    cache_dir: Mutex::new(None),
                    loaded: Mutex::new(HashMap::new()),
                    ticker: AtomicBool::new(false),
                    running: limits::Running::default(),
                })
                .map_err(|e| e.to_string())
        });
        let h = h.as_ref().map_err(|m| PluginError::Load { origin: "(host)".into(), message: format!("cannot start wasmtime: {m}") })?;
        if let Some(d) = cache_dir
            && let Ok(mut c) = h.cache_dir.lock()
            && c.is_none()
        {
            *c = Some(d.to_path_buf());
        }
        Ok(h)
    }

    fn start_ticker(&'static self) {
        if self.ticker.swap(true, Ordering::SeqCst) {
            return;
        }
        let engine = self.engine.clone();
        std::thread::Builder::new()
            .name("n2p-plugin-epoch".into())
            .spawn(move || {
                loop {
                    std::thread::sleep(EPOCH_TICK);
                    engine.increment_epoch();
                }
            })
            .ok();
    }

    /// The engine-configuration half of compiled-cache file names.
    fn compat(&self) -> String {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.engine.precompile_compatibility_hash().hash(&mut h);
        format!("{:016x}", h.finish())
    }

    fn compile(&self, bytes: &[u8], digest: &str, origin: &str) -> Result<(Component, bool), PluginError> {
        let load = |m: String| PluginError::Load { origin: origin.into(), message: m };
        let dir = self.cache_dir.lock().ok().and_then(|d| d.clone());
        let cached = dir.as_ref().map(|d| d.join(format!("{digest}-{}.cwasm", self.compat())));
        // The folder's key: without one (an unwritable folder) nothing is read from it or kept.
        let signed = cached.and_then(|p| p.parent().and_then(|d| compiled::key(d).ok()).map(|k| (p, k)));
        if let Some((p, k)) = &signed
            && let Some(ser) = compiled::read(p, k)
        {
            // SAFETY: the bytes carry a MAC under this machine's key, so this host's
            // `Component::serialize` wrote them (the name holds the source digest and the engine's
            // compatibility hash); wasmtime checks the rest.
            if let Ok(c) = unsafe { Component::deserialize(&self.engine, &ser) } {
                return Ok((c, true));
            }
        }
        if bytes.len() < 8 || &bytes[..4] != b"\0asm" {
            return Err(load("not a WebAssembly component (bad magic); rebuild it with `n2p plugin build`".into()));
        }
        let c = Component::new(&self.engine, bytes).map_err(|e| load(format!("not a valid component: {e:#}")))?;
        if let Some((p, k)) = signed
            && let Ok(ser) = c.serialize()
            && let Err(e) = compiled::write(&p, &k, &ser)
        {
            tracing::debug!(file = %p.display(), "not keeping the compiled plugin: {e}");
        }
        Ok((c, false))
    }

    /// Compiles (or loads from the compiled cache) and checks a component; `origin` names it in errors.
    pub fn load(&'static self, bytes: &[u8], origin: &str) -> Result<Arc<Plugin>, PluginError> {
        self.load_with(bytes, origin, true)
    }

    /// As [`Host::load`]; `reuse: false` skips the in-process table (the on-disk compiled cache
    /// still applies), for measuring load times.
    pub fn load_with(&'static self, bytes: &[u8], origin: &str, reuse: bool) -> Result<Arc<Plugin>, PluginError> {
        let digest = blake3::hash(bytes).to_hex().to_string();
        if reuse && let Some(p) = self.loaded.lock().ok().and_then(|l| l.get(&digest).cloned()) {
            return Ok(p);
        }
        let (component, from_cache) = self.compile(bytes, &digest, origin)?;
        let ty = component.component_type();
        let exports: Vec<String> = ty.exports(&self.engine).map(|(n, _)| n.to_string()).collect();
        let imports: Vec<String> = ty.imports(&self.engine).map(|(n, _)| n.to_string()).collect();
        if let Some(other) = other_interface_version(exports.iter().chain(&imports)) {
            return Err(PluginError::World {
                origin: origin.into(),
                message: format!(
                    "it was built for n2p:plugin@{other}, and this n2p speaks {WIT_PACKAGE}: rebuild it against this n2p's SDK \
                     (`n2p plugin new` points a crate at it; `n2p plugin build`), or use an n2p that speaks n2p:plugin@{other}"
                ),
            });
        }
        let kind = if exports.iter().any(|e| e == "n2p:plugin/property@0.1.0") {
            PluginKind::Property
        } else if exports.iter().any(|e| e == "n2p:plugin/prompt@0.1.0") {
            PluginKind::Prompt
        } else if exports.iter().any(|e| e == "n2p:plugin/provider@0.1.0") {
            PluginKind::Provider
        } else {
            return Err(PluginError::World {
                origin: origin.into(),
                message: format!("it exports [{}], none of n2p:plugin/{{property,prompt,provider}}@0.1.0", exports.join(", ")),
            });
        };
        let mut linker: Linker<State> = Linker::new(&self.engine);
        wasmtime_wasi::p2::add_to_linker_sync(&mut linker)
            .and_then(|()| limits::link_capped_clock(&mut linker, |s: &State| s.deadline))
            .map_err(|e| PluginError::Load { origin: origin.into(), message: e.to_string() })?;
        let link = |r: wasmtime::Result<()>| r.map_err(|e| PluginError::Load { origin: origin.into(), message: e.to_string() });
        match kind {
            PluginKind::Property => link(bindings::property::PropertyPlugin::add_to_linker::<State, HasSelf<State>>(&mut linker, |s| s))?,
            PluginKind::Prompt => link(bindings::prompt::PromptPlugin::add_to_linker::<State, HasSelf<State>>(&mut linker, |s| s))?,
            PluginKind::Provider => link(bindings::provider::ProviderPlugin::add_to_linker::<State, HasSelf<State>>(&mut linker, |s| s))?,
        }
        let pre = linker.instantiate_pre(&component).map_err(|e| PluginError::World {
            origin: origin.into(),
            message: format!("as a {} plugin it imports what the host does not offer: {e:#}", kind.as_str()),
        })?;
        let mut plugin = Plugin {
            host: self,
            digest,
            kind,
            manifest: Manifest { name: origin.into(), version: "?".into(), description: String::new(), http: vec![], secrets: vec![] },
            pre,
            from_cache,
        };
        plugin.manifest = plugin.call_manifest()?;
        manifest::validate(&plugin.manifest).map_err(|message| PluginError::Load { origin: origin.into(), message })?;
        for prefix in &plugin.manifest.http {
            allow::UrlPrefix::parse(prefix).map_err(|why| PluginError::Load {
                origin: origin.into(),
                message: format!("its manifest declares http access that is not a URL prefix: {why}"),
            })?;
        }
        let plugin = Arc::new(plugin);
        if let Ok(mut l) = self.loaded.lock() {
            l.insert(plugin.digest.clone(), plugin.clone());
        }
        Ok(plugin)
    }
}

/// The version of n2p's plugin interface a component names (`n2p:plugin/<interface>@<version>`)
/// when it is not the one this host speaks.
fn other_interface_version<'a>(names: impl Iterator<Item = &'a String>) -> Option<String> {
    let ours = WIT_PACKAGE.rsplit('@').next().unwrap_or_default();
    names
        .filter_map(|n| n.strip_prefix("n2p:plugin/"))
        .filter_map(|n| n.rsplit_once('@'))
        .map(|(_, v)| v)
        .find(|v| *v != ours)
        .map(str::to_string)
}

/// A loaded, checked plugin.
pub struct Plugin {
    host: &'static Host,
    /// BLAKE3 of the component's bytes: part of every key the plugin touches.
    pub digest: String,
    pub kind: PluginKind,
    pub manifest: Manifest,
    pre: wasmtime::component::InstancePre<State>,
    /// Whether the compiled code came from the on-disk cache.
    pub from_cache: bool,
}

impl Plugin {
    fn store(&self, http: Option<HttpAccess>) -> Store<State> {
        let mut wasi = WasiCtx::builder();
        // No preopens, no environment, no arguments, no network; property and prompt plugins
        // get a frozen clock and a fixed-seed random source, so they are pure.
        let deadline = http.as_ref().map(|h| h.timeout);
        if http.is_none() {
            wasi.wall_clock(Frozen).monotonic_clock(Frozen).insecure_random_seed(0).secure_random(FixedRandom(0));
        }
        let mut store = Store::new(
            &self.host.engine,
            State {
                wasi: wasi.build(),
                table: ResourceTable::new(),
                limits: limits::CallLimits::new(DEFAULT_MEMORY),
                deadline: deadline.map(|d| Instant::now() + d),
                plugin: self.manifest.name.clone(),
                http,
                refused: Vec::new(),
                log: log::Budget::default(),
                _slot: self.host.running.acquire(),
            },
        );
        store.limiter(|s| &mut s.limits);
        match deadline {
            Some(d) => {
                self.host.start_ticker();
                let _ = store.set_fuel(u64::MAX);
                store.set_epoch_deadline((d.as_millis() / EPOCH_TICK.as_millis()).max(1) as u64);
            }
            None => {
                let _ = store.set_fuel(DEFAULT_FUEL);
                store.set_epoch_deadline(u64::MAX / 2);
            }
        }
        store
    }

    fn stop(&self, export: &str, e: wasmtime::Error, store: &Store<State>, deadline: Option<Duration>) -> PluginError {
        let stop = if let Some(r) = store.data().refused.first() {
            Stop::Refused(r.clone())
        } else {
            match e.downcast_ref::<Trap>() {
                _ if e.downcast_ref::<limits::OverBudget>().is_some() => Stop::Memory,
                _ if e.downcast_ref::<limits::PastDeadline>().is_some() => Stop::Deadline(deadline.unwrap_or_default()),
                Some(Trap::OutOfFuel) => Stop::OutOfFuel,
                Some(Trap::Interrupt) => Stop::Deadline(deadline.unwrap_or_default()),
                _ => {
                    let text = format!("{e:#}");
                    if text.contains("forcing trap when growing memory") || text.contains("memory allocation") {
                        Stop::Memory
                    } else {
                        Stop::Trap(text.lines().next().unwrap_or("").to_string())
                    }
                }
            }
        };
        PluginError::Call { plugin: self.manifest.name.clone(), version: self.manifest.version.clone(), export: export.into(), stop }
    }

    fn call_manifest(&self) -> Result<Manifest, PluginError> {
        let mut store = self.store(None);
        macro_rules! get {
            ($m:ident, $world:ident, $iface:ident) => {{
                let inst = self
                    .pre
                    .instantiate(&mut store)
                    .and_then(|i| bindings::$m::$world::new(&mut store, &i))
                    .map_err(|e| self.stop("instantiate", e, &store, None))?;
                let m = inst.$iface().call_manifest(&mut store).map_err(|e| self.stop("manifest", e, &store, None))?;
                Manifest { name: m.name, version: m.version, description: m.description, http: m.http, secrets: m.secrets }
            }};
        }
        Ok(match self.kind {
            PluginKind::Property => get!(property, PropertyPlugin, n2p_plugin_property),
            PluginKind::Prompt => get!(prompt, PromptPlugin, n2p_plugin_prompt),
            PluginKind::Provider => get!(provider, ProviderPlugin, n2p_plugin_provider),
        })
    }

    fn property(&self) -> Result<(Store<State>, bindings::property::PropertyPlugin), PluginError> {
        if self.kind != PluginKind::Property {
            return Err(self.wrong_kind("property"));
        }
        let mut store = self.store(None);
        let inst = self
            .pre
            .instantiate(&mut store)
            .and_then(|i| bindings::property::PropertyPlugin::new(&mut store, &i))
            .map_err(|e| self.stop("instantiate", e, &store, None))?;
        Ok((store, inst))
    }

    fn wrong_kind(&self, want: &str) -> PluginError {
        PluginError::World {
            origin: self.manifest.name.clone(),
            message: format!("it is a {} plugin, not a {want} plugin", self.kind.as_str()),
        }
    }

    pub fn definition(&self) -> Result<PropertyDef, PluginError> {
        let (mut store, inst) = self.property()?;
        let d = inst.n2p_plugin_property().call_definition(&mut store).map_err(|e| self.stop("definition", e, &store, None))?;
        Ok(PropertyDef { name: d.name, unit: d.unit, k: d.k, temperature: d.temperature, integrated: d.integrated })
    }

    pub fn system_prompt(&self, k: u32) -> Result<String, PluginError> {
        let (mut store, inst) = self.property()?;
        inst.n2p_plugin_property().call_system_prompt(&mut store, k).map_err(|e| self.stop("system-prompt", e, &store, None))
    }

    pub fn user_message(&self, caption: &str, materials: &[String]) -> Result<String, PluginError> {
        let (mut store, inst) = self.property()?;
        inst.n2p_plugin_property().call_user_message(&mut store, caption, materials).map_err(|e| self.stop("user-message", e, &store, None))
    }

    pub fn parse(&self, reply: &str) -> Result<Parsed, PluginError> {
        let (mut store, inst) = self.property()?;
        use bindings::property::n2p::plugin::types::ParseResult as P;
        Ok(match inst.n2p_plugin_property().call_parse(&mut store, reply).map_err(|e| self.stop("parse", e, &store, None))? {
            P::Parsed(m) => Parsed::Materials(m.into_iter().map(|m| Material { name: m.name, low: m.low, high: m.high }).collect()),
            P::UseHostGrammar => Parsed::UseHostGrammar,
            P::Invalid(s) => Parsed::Invalid(s),
        })
    }

    pub fn transform(&self, node_kind: &str, messages: &[Message]) -> Result<Vec<Message>, PluginError> {
        if self.kind != PluginKind::Prompt {
            return Err(self.wrong_kind("prompt"));
        }
        let mut store = self.store(None);
        let inst = self
            .pre
            .instantiate(&mut store)
            .and_then(|i| bindings::prompt::PromptPlugin::new(&mut store, &i))
            .map_err(|e| self.stop("instantiate", e, &store, None))?;
        use bindings::prompt::n2p::plugin::types::Message as M;
        let ms: Vec<M> = messages.iter().map(|m| M { role: m.role.clone(), content: m.content.clone() }).collect();
        let out =
            inst.n2p_plugin_prompt().call_transform(&mut store, node_kind, &ms).map_err(|e| self.stop("transform", e, &store, None))?;
        Ok(out.into_iter().map(|m| Message { role: m.role, content: m.content }).collect())
    }

    /// One completion, under a wall-clock deadline, with HTTP limited to what is declared and granted.
    pub fn complete(&self, req: &CompletionRequest, grants: &Grants, deadline: Duration) -> Result<Completion, PluginError> {
        if self.kind != PluginKind::Provider {
            return Err(self.wrong_kind("provider"));
        }
        let prefixes = allow::allowed(&self.manifest.http, &grants.http).map_err(|why| PluginError::Call {
            plugin: self.manifest.name.clone(),
            version: self.manifest.version.clone(),
            export: "complete".into(),
            stop: Stop::Refused(why),
        })?;
        let secrets = self.manifest.secrets.iter().filter(|s| grants.secrets.contains(s)).cloned().collect();
        let mut store = self.store(Some(HttpAccess { prefixes, secrets, timeout: deadline }));
        let inst = self
            .pre
            .instantiate(&mut store)
            .and_then(|i| bindings::provider::ProviderPlugin::new(&mut store, &i))
            .map_err(|e| self.stop("instantiate", e, &store, Some(deadline)))?;
        use bindings::provider::n2p::plugin::types as t;
        let r = t::CompletionRequest {
            base_url: req.base_url.clone(),
            model: req.model.clone(),
            messages: req.messages.iter().map(|m| t::Message { role: m.role.clone(), content: m.content.clone() }).collect(),
            temperature: req.temperature,
            max_tokens: req.max_tokens,
            seed: req.seed,
        };
        let out = inst.n2p_plugin_provider().call_complete(&mut store, &r).map_err(|e| self.stop("complete", e, &store, Some(deadline)))?;
        if let Some(r) = store.data().refused.first() {
            return Err(PluginError::Call {
                plugin: self.manifest.name.clone(),
                version: self.manifest.version.clone(),
                export: "complete".into(),
                stop: Stop::Refused(r.clone()),
            });
        }
        let plugin = self.manifest.name.clone();
        match out {
            Ok(c) => Ok(Completion { text: c.text, prompt_tokens: c.usage.prompt_tokens, completion_tokens: c.usage.completion_tokens }),
            Err(t::ProviderError::InvalidInput(m)) => {
                Err(PluginError::Provider { plugin, message: m, status: None, retryable: false, invalid_input: true })
            }
            Err(t::ProviderError::Provider(f)) => Err(PluginError::Provider {
                plugin,
                message: f.message,
                status: Some(f.status),
                retryable: f.retryable,
                invalid_input: false,
            }),
            Err(t::ProviderError::Internal(m)) => {
                Err(PluginError::Provider { plugin, message: m, status: None, retryable: false, invalid_input: false })
            }
        }
    }
}

/// A constant "random" source for pure plugins.
struct FixedRandom(u8);

impl rand::TryRng for FixedRandom {
    type Error = core::convert::Infallible;
    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        Ok(self.0 as u32)
    }
    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        Ok(self.0 as u64)
    }
    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Self::Error> {
        dst.fill(self.0);
        Ok(())
    }
}
