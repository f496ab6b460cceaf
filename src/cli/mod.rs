//! The top-level command line: parsing, dispatch to each command's module, and what the
//! commands share (the cache, artifacts by digest, sizes).

mod cache;
mod eval;
mod field;
mod graph;
mod models;
mod nodes;
mod params;
mod plugin;
mod plugin_try;
mod report;
mod results;
mod scene;
mod sdk;
mod shard;
mod watch;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use n2p_engine::store::{LockMode, Store, StoreError};
use n2p_engine::{Digest, Registry};
use n2p_object_store::CacheLocation;

use crate::output;

/// Exit codes, documented in docs/cli.md.
pub mod exit {
    pub const OK: u8 = 0;
    pub const ERROR: u8 = 1;
    pub const GRAPH_ERROR: u8 = 2;
    pub const NODE_FAILED: u8 = 3;
    pub const RETRYABLE: u8 = 4;
    pub const INTERRUPTED: u8 = 130;
}

#[derive(Parser)]
#[command(name = "n2p", version, about = "Physical properties of real objects from posed photos, as an incremental dataflow graph")]
struct Cli {
    /// The cache: a directory, or a bucket shared by several machines (s3://BUCKET/PREFIX,
    /// gs://..., az://...; credentials from the environment). Default: $N2P_CACHE, else the XDG
    /// cache directory.
    #[arg(long, global = true, value_name = "DIR|URL")]
    cache: Option<String>,
    /// The local directory in front of a bucket cache (default: $N2P_LOCAL_CACHE, else a folder
    /// per bucket URL under the XDG cache directory).
    #[arg(long, global = true, value_name = "DIR")]
    local_cache: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check, plan, run, explain or watch a graph file.
    #[command(subcommand)]
    Graph(graph::GraphCommand),
    /// List and describe node kinds.
    #[command(subcommand)]
    Nodes(nodes::NodesCommand),
    /// Inspect and trim the artifact cache.
    #[command(subcommand)]
    Cache(cache::CacheCommand),
    /// Make and inspect scenes.
    #[command(subcommand)]
    Scene(scene::SceneCommand),
    /// Look at trained radiance fields.
    #[command(subcommand)]
    Field(field::FieldCommand),
    /// List, fetch and verify CLIP models (stored in $N2P_MODELS or the XDG data directory).
    #[command(subcommand)]
    Models(models::ModelsCommand),
    /// Write the HTML reports of a graph's latest run, with the run's provenance (every node's
    /// status, key, parameters and outputs, so model and plugin digests and what was cached).
    Report {
        /// The graph's name, or its file.
        graph: String,
        /// The directory to write (default: report/<graph>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print metrics (an `evaluate` node's output) as a table, and write them as CSV or JSON.
    Eval {
        /// The `metrics` artifact's digest (`n2p graph run` prints it).
        digest: String,
        #[arg(long)]
        csv: Option<PathBuf>,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Sandboxed plugins: list, check, scaffold and build them (docs/plugins.md).
    #[command(subcommand)]
    Plugin(plugin::PluginCommand),
}

/// Set by the first Ctrl-C; running nodes stop at their next check and `graph watch` ends.
pub(crate) static CANCEL: AtomicBool = AtomicBool::new(false);
static INTERRUPTS: AtomicUsize = AtomicUsize::new(0);

/// Runs the CLI with the given node kinds.
pub fn main_with(registry: Registry) -> ExitCode {
    init_tracing();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { exit::GRAPH_ERROR } else { exit::OK };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match dispatch(cli, Arc::new(registry)) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            output::eprint_line(&format!("error: {e:#}"));
            // An unreachable or slow cache endpoint may work on the next try; a batch system
            // retries exactly this code.
            let retryable = e.chain().any(|c| c.downcast_ref::<StoreError>().is_some_and(StoreError::retryable));
            ExitCode::from(if retryable { exit::RETRYABLE } else { exit::ERROR })
        }
    }
}

fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(|| output::StderrAroundProgress)
        .without_time()
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// The first Ctrl-C cancels (see [`CANCEL`]); the second exits at once.
pub(crate) fn install_ctrlc() {
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTS.fetch_add(1, Ordering::SeqCst) == 0 {
            CANCEL.store(true, Ordering::SeqCst);
            output::eprint_line("interrupted: stopping running nodes (press Ctrl-C again to abort at once)");
        } else {
            std::process::exit(i32::from(exit::INTERRUPTED));
        }
    });
}

/// Where the cache is: the global `--cache` and `--local-cache` flags.
#[derive(Debug, Clone, Default)]
pub(crate) struct CacheSpec {
    cache: Option<String>,
    local: Option<PathBuf>,
}

fn xdg_cache() -> Result<PathBuf> {
    match dirs::cache_dir() {
        Some(d) => Ok(d.join("n2p")),
        None => bail!("no cache directory: pass --cache DIR or set N2P_CACHE"),
    }
}

fn env_value(name: &str) -> Option<String> {
    std::env::var(name).ok().filter(|v| !v.is_empty())
}

/// The cache named by `--cache`, `$N2P_CACHE` or the XDG cache directory; a bucket gets a local
/// directory in front of it.
pub(crate) fn open_store(spec: CacheSpec, mode: LockMode) -> Result<Box<dyn Store>> {
    let location = match spec.cache.or_else(|| env_value("N2P_CACHE")) {
        Some(value) => CacheLocation::parse(&value)?,
        None => CacheLocation::Local(xdg_cache()?),
    };
    let front = match (&location, spec.local.or_else(|| env_value("N2P_LOCAL_CACHE").map(PathBuf::from))) {
        (_, Some(dir)) => dir,
        (CacheLocation::Remote(url), None) => xdg_cache()?.join("remote").join(&Digest::of(url.as_bytes()).hex()[..16]),
        (CacheLocation::Local(dir), None) => dir.clone(),
    };
    let shown = match &location {
        CacheLocation::Local(dir) => dir.display().to_string(),
        CacheLocation::Remote(url) => url.clone(),
    };
    n2p_object_store::open(&location, &front, mode).with_context(|| format!("opening the cache at {shown}"))
}

fn dispatch(cli: Cli, registry: Arc<Registry>) -> Result<u8> {
    let cache = CacheSpec { cache: cli.cache, local: cli.local_cache };
    match cli.command {
        Command::Graph(cmd) => graph::graph_command(cmd, cache, registry),
        Command::Nodes(cmd) => nodes::nodes_command(cmd, &registry),
        Command::Cache(cmd) => cache::cache_command(cmd, cache),
        Command::Scene(cmd) => scene::scene_command(cmd),
        Command::Field(cmd) => field::field_command(cmd, cache),
        Command::Models(cmd) => models::models_command(cmd),
        Command::Plugin(cmd) => plugin::plugin_command(cmd),
        Command::Eval { digest, csv, json } => eval::eval_command(cache, &digest, csv, json),
        Command::Report { graph, out } => report::report_command(cache, &graph, out, &registry),
    }
}

/// An artifact's bytes by digest, or the exit code after saying why there are none.
pub(crate) fn load_blob(cache: CacheSpec, digest: &str) -> Result<Result<(Digest, Vec<u8>), u8>> {
    let d: Digest = match digest.parse() {
        Ok(d) => d,
        Err(e) => {
            output::eprint_line(&format!("error: {e}"));
            return Ok(Err(exit::GRAPH_ERROR));
        }
    };
    let store = open_store(cache, LockMode::Shared)?;
    match store.get_blob(&d)? {
        Some(bytes) => Ok(Ok((d, bytes))),
        None => {
            output::eprint_line(&format!("error: no artifact {d} in the cache at {}", store.location()));
            Ok(Err(exit::ERROR))
        }
    }
}

/// `500M`, `10G`, `1.5GiB`, `123`: decimal units for K/M/G/T, binary for KiB/MiB/GiB/TiB.
pub fn parse_size(s: &str) -> Option<u64> {
    let s = s.trim();
    let split = s.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(s.len());
    let (num, unit) = s.split_at(split);
    let n: f64 = num.parse().ok()?;
    let mult: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "m" | "mb" => 1e6,
        "g" | "gb" => 1e9,
        "t" | "tb" => 1e12,
        "kib" => 1024.0,
        "mib" => 1024.0 * 1024.0,
        "gib" => 1024.0 * 1024.0 * 1024.0,
        "tib" => 1024.0f64.powi(4),
        _ => return None,
    };
    (n >= 0.0).then_some((n * mult) as u64)
}

/// Bytes in binary units, one decimal (`1.5 GiB`); plain bytes below 1 KiB.
pub(crate) fn human_bytes(b: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u < UNITS.len() - 1 {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 { format!("{b} B") } else { format!("{v:.1} {}", UNITS[u]) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("500M"), Some(500_000_000));
        assert_eq!(parse_size("1.5GiB"), Some(1_610_612_736));
        assert_eq!(parse_size("123"), Some(123));
        assert_eq!(parse_size("10 G"), Some(10_000_000_000));
        assert_eq!(parse_size("ten"), None);
        assert_eq!(parse_size("5Q"), None);
    }
}
