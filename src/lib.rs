//! The `n2p` command line. The binary registers the built-in node kinds and calls [`main_with`];
//! the test harness calls it with extra test-only kinds.

mod output;
pub mod render;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, SystemTime};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use n2p_engine::diag::{Diagnostic, SourceFile, did_you_mean};
use n2p_engine::events::{EventSink, Summary};
use n2p_engine::exec::{ExecOptions, execute};
use n2p_engine::graph::ResolvedGraph;
use n2p_engine::plan::{PlanState, Planner, explain};
use n2p_engine::store::{LocalStore, LockMode, RunRecord, Store};
use n2p_engine::{Digest, Registry};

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
    /// Cache directory (default: $N2P_CACHE, else the XDG cache directory).
    #[arg(long, global = true, value_name = "DIR")]
    cache: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check, plan, run, explain or watch a graph file.
    #[command(subcommand)]
    Graph(GraphCommand),
    /// List and describe node kinds.
    #[command(subcommand)]
    Nodes(NodesCommand),
    /// Inspect and trim the artifact cache.
    #[command(subcommand)]
    Cache(CacheCommand),
    /// Make and inspect scenes.
    #[command(subcommand)]
    Scene(SceneCommand),
    /// Look at trained radiance fields.
    #[command(subcommand)]
    Field(FieldCommand),
    /// List, fetch and verify CLIP models (stored in $N2P_MODELS or the XDG data directory).
    #[command(subcommand)]
    Models(ModelsCommand),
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
    Plugin(PluginCommand),
}

#[derive(Subcommand)]
enum PluginCommand {
    /// The plugins in ./plugins, target/n2p-assets/plugins, $N2P_PLUGIN_PATH and the user data directory.
    List,
    /// Load a component, check it against the n2p:plugin@0.1.0 worlds, print its manifest.
    Check { file: PathBuf },
    /// Check a component and copy it into the user data directory's n2p/plugins as
    /// `<manifest name>.wasm`, so graphs can name it (`Node(kind: "plugin", params: { "name": .. })`).
    Install {
        file: PathBuf,
        /// Replace an installed plugin of the same name.
        #[arg(long)]
        force: bool,
    },
    /// Scaffold a plugin crate.
    New {
        name: String,
        #[arg(long, value_parser = ["property", "prompt", "provider"])]
        kind: String,
        /// The SDK crate (a path; the default suits a checkout of n2p).
        #[arg(long, default_value = "plugins/sdk")]
        sdk: PathBuf,
    },
    /// Build a plugin crate for wasm32-wasip2 and check the component.
    Build {
        #[arg(default_value = ".")]
        dir: PathBuf,
    },
}

#[derive(Subcommand)]
enum ModelsCommand {
    /// The known models, their size and whether they are fetched.
    List,
    /// Download a model's files (resumable, checked against their sha256).
    Fetch { name: String },
    /// Check the fetched files of one model, or of every model, against their sizes and sha256.
    Verify { name: Option<String> },
    /// Print the directory a model's files live in (for local exports).
    Path { name: String },
}

#[derive(Subcommand)]
enum FieldCommand {
    /// Render RGB (and depth) from a trained field at a training pose or an orbit pose.
    Render {
        /// The `radiance_field` artifact's digest (`n2p graph run` prints it).
        digest: String,
        /// A training camera's index.
        #[arg(long, conflicts_with = "orbit")]
        view: Option<usize>,
        /// An orbit pose around where the cameras look: azimuth and elevation in degrees, `30,20`.
        #[arg(long, value_name = "AZ,EL")]
        orbit: Option<String>,
        /// Render a square image of this many pixels a side (default: the camera's own size).
        #[arg(long)]
        size: Option<u32>,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum SceneCommand {
    /// Render a synthetic scene with exact ground truth from a RON description (graphs/scenes/).
    Synth {
        /// The scene description.
        desc: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        render: RenderArgs,
    },
    /// Render an ABO-500-style dataset of synthetic scenes (splits.json, filtered_product_weights.json,
    /// scenes/<ASIN>_SYN/) for graphs/abo500.ron.
    Dataset {
        /// Scene descriptions (graphs/scenes/*.ron).
        #[arg(required = true)]
        descs: Vec<PathBuf>,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        /// The split of splits.json the scenes go in.
        #[arg(long, default_value = "test", value_parser = ["train", "val", "test"])]
        split: String,
        #[command(flatten)]
        render: RenderArgs,
    },
    /// Load a nerfstudio scene directory, check it, and summarise it.
    Check { dir: PathBuf },
}

/// How synthetic scenes are rendered (`scene synth`, `scene dataset`).
#[derive(clap::Args, Clone, Copy)]
struct RenderArgs {
    #[arg(long, default_value_t = 30)]
    views: usize,
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 256)]
    size: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl RenderArgs {
    fn options(self) -> n2p_nodes::synth::SynthOptions {
        n2p_nodes::synth::SynthOptions { views: self.views, width: self.size, height: self.size, seed: self.seed, ..Default::default() }
    }
}

#[derive(clap::Args, Clone)]
struct GraphArgs {
    /// The graph file (RON).
    file: PathBuf,
    /// Override a graph parameter: --set name=value (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
}

#[derive(clap::Args, Clone)]
struct RunArgs {
    #[command(flatten)]
    graph: GraphArgs,
    /// Run this node even if cached (an id, or the last part of ids inside a foreach; repeatable).
    #[arg(long, value_name = "NODE")]
    refresh: Vec<String>,
    /// Run everything that does not depend on a failure, and report every failure at the end.
    #[arg(long)]
    keep_going: bool,
    /// Workers for cpu nodes (default: the number of cores).
    #[arg(long, short = 'j')]
    jobs: Option<usize>,
    /// Gpu nodes at once.
    #[arg(long, default_value_t = 1)]
    gpu_slots: usize,
    /// Network calls at once.
    #[arg(long, default_value_t = 4)]
    network_slots: usize,
    /// Write NDJSON events to stdout instead of a progress display.
    #[arg(long)]
    json: bool,
    /// Also list cached nodes.
    #[arg(long, short = 'v')]
    verbose: bool,
}

#[derive(Subcommand)]
enum GraphCommand {
    /// Report every error in a graph (exit 2 if any).
    Check(GraphArgs),
    /// Show what would run, what is cached, and why; runs nothing.
    Plan {
        #[command(flatten)]
        graph: GraphArgs,
        #[arg(long, value_name = "NODE")]
        refresh: Vec<String>,
    },
    /// Run a graph; only stale nodes run.
    Run(RunArgs),
    /// Explain why each node ran last time and whether it will run next time.
    Explain {
        #[command(flatten)]
        graph: GraphArgs,
        /// Only this node (or nodes whose id ends with it).
        node: Option<String>,
    },
    /// Re-plan on every save and re-run only what changed.
    Watch(RunArgs),
}

#[derive(Subcommand)]
enum NodesCommand {
    /// Every registered node kind.
    List,
    /// One kind's parameters, ports, determinism and resource class.
    Describe {
        kind: String,
        #[arg(long)]
        json: bool,
    },
    /// Markdown reference of every kind (docs/nodes.md is generated with this).
    Docs,
}

#[derive(Subcommand)]
enum CacheCommand {
    /// Sizes and counts.
    Stats {
        #[arg(long)]
        json: bool,
    },
    /// Evict least-recently-used entries down to a size, keeping what each graph's latest run needs.
    Gc {
        /// Target size: bytes, or with a unit (500M, 10G, 1.5GiB).
        #[arg(long, value_name = "SIZE")]
        max_size: String,
    },
    /// Write an artifact's bytes to stdout.
    Cat { digest: String },
    /// Write a `point_cloud`, `features` (coloured by PCA) or `property_field` (coloured by value,
    /// or by material with --by-material) artifact as a binary PLY file (Open3D, MeshLab, CloudCompare).
    Ply {
        digest: String,
        /// The .ply file to write.
        out: PathBuf,
        /// Colour a property field by its most probable material instead of its value.
        #[arg(long)]
        by_material: bool,
    },
}

static CANCEL: AtomicBool = AtomicBool::new(false);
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
            ExitCode::from(exit::ERROR)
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

fn install_ctrlc() {
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTS.fetch_add(1, Ordering::SeqCst) == 0 {
            CANCEL.store(true, Ordering::SeqCst);
            output::eprint_line("interrupted: stopping running nodes (press Ctrl-C again to abort at once)");
        } else {
            std::process::exit(i32::from(exit::INTERRUPTED));
        }
    });
}

fn cache_dir(flag: Option<PathBuf>) -> Result<PathBuf> {
    if let Some(d) = flag {
        return Ok(d);
    }
    if let Some(d) = std::env::var_os("N2P_CACHE").filter(|d| !d.is_empty()) {
        return Ok(PathBuf::from(d));
    }
    match dirs::cache_dir() {
        Some(d) => Ok(d.join("n2p")),
        None => bail!("no cache directory: pass --cache DIR or set N2P_CACHE"),
    }
}

fn open_store(dir: Option<PathBuf>, mode: LockMode) -> Result<LocalStore> {
    let dir = cache_dir(dir)?;
    LocalStore::open(&dir, mode).with_context(|| format!("opening the cache at {}", dir.display()))
}

fn dispatch(cli: Cli, registry: Arc<Registry>) -> Result<u8> {
    match cli.command {
        Command::Graph(cmd) => graph_command(cmd, cli.cache, registry),
        Command::Nodes(cmd) => nodes_command(cmd, &registry),
        Command::Cache(cmd) => cache_command(cmd, cli.cache),
        Command::Scene(cmd) => scene_command(cmd),
        Command::Field(cmd) => field_command(cmd, cli.cache),
        Command::Models(cmd) => models_command(cmd),
        Command::Plugin(cmd) => plugin_command(cmd),
        Command::Eval { digest, csv, json } => eval_command(cli.cache, &digest, csv, json),
        Command::Report { graph, out } => report_command(cli.cache, &graph, out),
    }
}

struct Loaded {
    source: SourceFile,
    overrides: Vec<SourceFile>,
    planner: Planner,
}

fn load(args: &GraphArgs, registry: Arc<Registry>, refresh: Vec<String>) -> Result<Result<Loaded, u8>> {
    let text = match std::fs::read_to_string(&args.file) {
        Ok(t) => t,
        Err(e) => {
            output::eprint_line(&format!("error: cannot read graph file {}: {e}", args.file.display()));
            return Ok(Err(exit::GRAPH_ERROR));
        }
    };
    let source = SourceFile::new(args.file.display().to_string(), text);
    let overrides: Vec<SourceFile> = args.set.iter().map(|s| SourceFile::new("--set", s.as_str())).collect();
    let base_dir = absolute_parent(&args.file)?;
    let planner = Planner::new(registry, source.clone(), base_dir, overrides.clone(), refresh);
    Ok(Ok(Loaded { source, overrides, planner }))
}

fn absolute_parent(file: &Path) -> Result<PathBuf> {
    let parent = file.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let cwd = std::env::current_dir().context("reading the current directory")?;
    Ok(cwd.join(parent))
}

fn report_diags(l: &Loaded, diags: &[Diagnostic]) -> u8 {
    render::to_stderr(&l.source, &l.overrides, diags);
    let n = diags.len();
    output::eprint_line(&format!("error: {} has {n} error{}", l.source.name, if n == 1 { "" } else { "s" }));
    exit::GRAPH_ERROR
}

fn refresh_indices(graph: &ResolvedGraph, patterns: &[String]) -> Result<HashSet<usize>, String> {
    let mut out = HashSet::new();
    for p in patterns {
        let found = graph.matching(p);
        if found.is_empty() {
            let mut msg = format!("--refresh {p}: graph `{}` has no such node", graph.name);
            let last: Vec<&str> = graph.nodes.iter().map(|n| n.id.rsplit('/').next().unwrap_or(&n.id)).collect();
            if let Some(s) = did_you_mean(p, last) {
                msg.push_str(&format!(" (did you mean `{s}`?)"));
            }
            return Err(msg);
        }
        out.extend(found);
    }
    Ok(out)
}

fn graph_command(cmd: GraphCommand, cache: Option<PathBuf>, registry: Arc<Registry>) -> Result<u8> {
    match cmd {
        GraphCommand::Check(args) => {
            let mut l = match load(&args, registry, Vec::new())? {
                Ok(l) => l,
                Err(code) => return Ok(code),
            };
            match l.planner.resolved() {
                Ok(g) => {
                    let groups: HashSet<_> = g.nodes.iter().filter_map(|n| n.group.as_ref()).collect();
                    println!("ok: graph `{}` in {}: {} nodes, {} foreach items", g.name, l.source.name, g.nodes.len(), groups.len());
                    Ok(exit::OK)
                }
                Err(diags) => Ok(report_diags(&l, &diags)),
            }
        }
        GraphCommand::Plan { graph, refresh } => {
            let mut l = match load(&graph, registry, refresh.clone())? {
                Ok(l) => l,
                Err(code) => return Ok(code),
            };
            let g = match l.planner.resolved() {
                Ok(g) => g,
                Err(diags) => return Ok(report_diags(&l, &diags)),
            };
            if let Err(msg) = refresh_indices(&g, &refresh) {
                output::eprint_line(&format!("error: {msg}"));
                return Ok(exit::GRAPH_ERROR);
            }
            let store = open_store(cache, LockMode::Shared)?;
            let previous = store.get_run(&g.name)?;
            let plan = match l.planner.plan(&store)? {
                Ok(p) => p,
                Err(diags) => return Ok(report_diags(&l, &diags)),
            };
            let width = g.nodes.iter().map(|n| n.id.len()).max().unwrap_or(4).max(4);
            let mut to_run = 0;
            for &i in &g.order {
                let n = &g.nodes[i];
                let state = match &plan.states[i] {
                    PlanState::Cached { .. } => "cached",
                    PlanState::Run { .. } => {
                        to_run += 1;
                        "run"
                    }
                };
                println!("{state:<7} {:<width$}  {:<18} {}", n.id, n.kind, explain(&g, &plan, i, previous.as_ref()));
            }
            println!("{to_run} of {} nodes to run", g.nodes.len());
            Ok(exit::OK)
        }
        GraphCommand::Run(args) => {
            install_ctrlc();
            let mut l = match load(&args.graph, registry.clone(), args.refresh.clone())? {
                Ok(l) => l,
                Err(code) => return Ok(code),
            };
            let store = open_store(cache, LockMode::Shared)?;
            run_once(&mut l, &args, &registry, &store)
        }
        GraphCommand::Explain { graph, node } => {
            let mut l = match load(&graph, registry, Vec::new())? {
                Ok(l) => l,
                Err(code) => return Ok(code),
            };
            let g = match l.planner.resolved() {
                Ok(g) => g,
                Err(diags) => return Ok(report_diags(&l, &diags)),
            };
            let store = open_store(cache, LockMode::Shared)?;
            let previous = store.get_run(&g.name)?;
            let plan = match l.planner.plan(&store)? {
                Ok(p) => p,
                Err(diags) => return Ok(report_diags(&l, &diags)),
            };
            let selected: Vec<usize> = match &node {
                Some(p) => {
                    let m = g.matching(p);
                    if m.is_empty() {
                        output::eprint_line(&format!("error: graph `{}` has no node `{p}`", g.name));
                        return Ok(exit::GRAPH_ERROR);
                    }
                    g.order.iter().copied().filter(|i| m.contains(i)).collect()
                }
                None => g.order.clone(),
            };
            if previous.is_none() {
                println!("graph `{}` has not run with this cache yet", g.name);
            }
            for i in selected {
                let n = &g.nodes[i];
                println!("{} ({})", n.id, n.kind);
                if let Some(p) = previous.as_ref().and_then(|p| p.node(&n.id)) {
                    let status = serde_json::to_value(p.status).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
                    println!("  last run: {status}: {}", p.reason);
                }
                println!("  next run: {}", explain(&g, &plan, i, previous.as_ref()));
            }
            Ok(exit::OK)
        }
        GraphCommand::Watch(args) => {
            install_ctrlc();
            let mut l = match load(&args.graph, registry.clone(), args.refresh.clone())? {
                Ok(l) => l,
                Err(code) => return Ok(code),
            };
            let store = open_store(cache, LockMode::Shared)?;
            let mut last_seen = file_stamp(&args.graph.file);
            loop {
                let _ = run_once(&mut l, &args, &registry, &store)?;
                // --refresh applies to the first run only.
                l.planner.set_refresh(Vec::new());
                output::eprint_line(&format!("watching {} for changes (Ctrl-C to stop)", args.graph.file.display()));
                loop {
                    if CANCEL.load(Ordering::SeqCst) {
                        return Ok(exit::INTERRUPTED);
                    }
                    std::thread::sleep(Duration::from_millis(200));
                    let now = file_stamp(&args.graph.file);
                    if now != last_seen {
                        last_seen = now;
                        break;
                    }
                }
                match std::fs::read_to_string(&args.graph.file) {
                    Ok(text) => {
                        l.source = SourceFile::new(args.graph.file.display().to_string(), text);
                        l.planner.set_source(l.source.clone());
                    }
                    Err(e) => output::eprint_line(&format!("error: cannot read {}: {e}", args.graph.file.display())),
                }
            }
        }
    }
}

fn file_stamp(path: &Path) -> Option<(SystemTime, u64, Digest)> {
    let meta = std::fs::metadata(path).ok()?;
    let bytes = std::fs::read(path).ok()?;
    Some((meta.modified().ok()?, meta.len(), Digest::of(&bytes)))
}

fn run_once(l: &mut Loaded, args: &RunArgs, registry: &Registry, store: &LocalStore) -> Result<u8> {
    let g = match l.planner.resolved() {
        Ok(g) => g,
        Err(diags) => return Ok(report_diags(l, &diags)),
    };
    let refresh = match refresh_indices(&g, &args.refresh) {
        Ok(r) => r,
        Err(msg) => {
            output::eprint_line(&format!("error: {msg}"));
            return Ok(exit::GRAPH_ERROR);
        }
    };
    let previous: Option<RunRecord> = store.get_run(&g.name)?;
    let opts = ExecOptions {
        jobs: args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())),
        gpu_slots: args.gpu_slots,
        network_slots: args.network_slots,
        keep_going: args.keep_going,
        refresh,
    };
    let (summary, _) = if args.json {
        let sink = output::Json::new();
        execute(registry, store, &g, previous.as_ref(), &opts, &CANCEL, &sink)?
    } else {
        let sink = output::Human::new(g.nodes.len(), args.verbose);
        let r = execute(registry, store, &g, previous.as_ref(), &opts, &CANCEL, &sink as &dyn EventSink);
        sink.finish();
        r?
    };
    if !args.json {
        print_summary(&summary, g.nodes.len(), store);
    }
    Ok(if summary.cancelled {
        exit::INTERRUPTED
    } else if summary.failed > summary.retryable_failures {
        exit::NODE_FAILED
    } else if summary.failed > 0 {
        exit::RETRYABLE
    } else {
        exit::OK
    })
}

fn print_summary(s: &Summary, total: usize, store: &LocalStore) {
    let secs = output::human_ms(s.duration_ms);
    if s.ran == 0 && s.failed == 0 && s.skipped == 0 {
        eprintln!("nothing to do: all {total} nodes cached ({secs})");
    } else if s.ran == s.ran_unchanged && s.failed == 0 && s.skipped == 0 {
        let n = s.ran_unchanged;
        eprintln!(
            "nothing changed: all {total} nodes up to date; {n} volatile node{} re-read unchanged data ({secs})",
            if n == 1 { "" } else { "s" }
        );
    } else {
        eprintln!("ran {}, cached {}, failed {}, skipped {} of {total} nodes in {secs}", s.ran, s.cached, s.failed, s.skipped);
    }
    if s.cancelled {
        eprintln!("interrupted: finished nodes are cached; run again to continue");
    }
    for (node, note) in &s.notes {
        eprintln!("note: {node}: {note}");
    }
    for f in &s.failures {
        eprintln!("error: node `{}` failed: {}", f.node, f.error);
        if let Some(h) = &f.help {
            eprintln!("  help: {h}");
        }
    }
    print_results(s, store);
    if !s.outputs.is_empty() {
        println!("outputs (in the cache at {}; `n2p cache cat DIGEST` prints one):", store.location());
        for (name, digests) in &s.outputs {
            let shown: Vec<String> = digests.iter().map(Digest::hex).collect();
            println!("  {name}: {}", if shown.is_empty() { "(not produced)".to_string() } else { shown.join(" ") });
        }
    }
}

/// The values a user ran the graph for: scalar ranges (a mass with its range, a ground truth) and
/// metrics, read back from the graph's outputs.
fn print_results(s: &Summary, store: &LocalStore) {
    let mut lines = Vec::new();
    for (name, digests) in &s.outputs {
        for d in digests {
            let Ok(Some(bytes)) = store.get_blob(d) else { continue };
            let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes) else { continue };
            let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
            let unit = v.get("unit").and_then(|u| u.as_str()).unwrap_or("");
            let method = v.get("method").and_then(|m| m.as_str()).map(|m| format!("  ({m})")).unwrap_or_default();
            if let (Some(why), Some(_)) = (v.get("absent").and_then(|a| a.as_str()), v.get("property")) {
                lines.push(format!("  {name}: not known ({why})"));
            } else if let (Some(n), Some(_)) = (v.get("count").and_then(serde_json::Value::as_u64), v.get("unmatched")) {
                let pra = num("pra").map_or("-".to_string(), |p| format!("{p:.3}"));
                let mae = num("mean_abs_error").map_or("-".to_string(), sig);
                lines.push(format!("  {name}: PRA {pra}, mean absolute error {mae} {unit} over {n} true points"));
            } else if let (Some(lo), Some(hi), Some(_)) = (num("low"), num("high"), v.get("property")) {
                if (hi - lo).abs() <= 1e-12 * hi.abs().max(1.0) {
                    lines.push(format!("  {name}: {} {unit}{method}", sig(lo)));
                } else {
                    lines.push(format!("  {name}: {} {unit} [{} .. {}]{method}", sig((lo + hi) / 2.0), sig(lo), sig(hi)));
                }
            } else if let (Some(n), Some(_)) = (v.get("count").and_then(serde_json::Value::as_u64), v.get("objects")) {
                let skipped = v.get("skipped").and_then(|s| s.as_array()).map_or(0, Vec::len);
                let without = match skipped {
                    0 => String::new(),
                    1 => " (1 object without ground truth skipped)".to_string(),
                    k => format!(" ({k} objects without ground truth skipped)"),
                };
                if let (Some(ade), Some(alde), Some(ape), Some(mnre), true) = (num("ade"), num("alde"), num("ape"), num("mnre"), n > 0) {
                    let plural = if n == 1 { "" } else { "s" };
                    lines.push(format!(
                        "  {name}: ADE {} {unit}, ALDE {alde:.3}, APE {ape:.3}, MnRE {mnre:.3} over {n} object{plural}{without}",
                        sig(ade)
                    ));
                } else {
                    lines.push(format!("  {name}: nothing evaluated{without}"));
                }
            }
        }
    }
    if !lines.is_empty() {
        println!("results:");
        lines.iter().for_each(|l| println!("{l}"));
    }
}

/// Four significant figures.
fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}

fn nodes_command(cmd: NodesCommand, registry: &Registry) -> Result<u8> {
    match cmd {
        NodesCommand::List => {
            if registry.schemas().next().is_none() {
                println!("no node kinds are registered");
            }
            let width = registry.names().map(str::len).max().unwrap_or(4);
            for s in registry.schemas() {
                let doc = s.doc.lines().next().unwrap_or("");
                println!("{:<width$}  v{:<3} {:<9} {:<8} {doc}", s.kind, s.version, s.determinism.to_string(), s.resource.to_string());
            }
            Ok(exit::OK)
        }
        NodesCommand::Describe { kind, json } => {
            let Some(k) = registry.get(&kind) else {
                let mut msg = format!("error: no node kind `{kind}`");
                if let Some(s) = did_you_mean(&kind, registry.names()) {
                    msg.push_str(&format!(" (did you mean `{s}`?)"));
                }
                output::eprint_line(&msg);
                return Ok(exit::GRAPH_ERROR);
            };
            if json {
                println!("{}", serde_json::to_string_pretty(k.schema())?);
            } else {
                print!("{}", describe_markdown(k.schema()));
            }
            Ok(exit::OK)
        }
        NodesCommand::Docs => {
            println!("# Node kinds\n");
            println!("Generated by `n2p nodes docs`; do not edit by hand.\n");
            if registry.schemas().next().is_none() {
                println!("No node kinds are registered in this build yet.");
            }
            for s in registry.schemas() {
                println!("{}", describe_markdown(s));
            }
            Ok(exit::OK)
        }
    }
}

fn describe_markdown(s: &n2p_engine::NodeSchema) -> String {
    let mut out = format!("## `{}` (version {})\n\n{}\n\n", s.kind, s.version, s.doc);
    out.push_str(&format!("- determinism: `{}`\n- resource: `{}`\n", s.determinism, s.resource));
    if let Some(d) = &s.implementation {
        out.push_str(&format!("- implementation digest: `{d}`\n"));
    }
    if !s.params.is_empty() {
        out.push_str("\n| parameter | type | default | description |\n|---|---|---|---|\n");
        for p in &s.params {
            let ty = match p.ty.range() {
                Some(r) => format!("{} {r}", p.ty.name()),
                None => p.ty.name(),
            };
            let default = p.default.as_ref().map_or("required".to_string(), |d| format!("`{d}`"));
            out.push_str(&format!("| `{}` | {ty} | {default} | {} |\n", p.name, p.doc));
        }
    }
    for (title, ports) in [("input", &s.inputs), ("output", &s.outputs)] {
        if ports.is_empty() {
            continue;
        }
        out.push_str(&format!("\n| {title} | type | description |\n|---|---|---|\n"));
        for p in ports {
            let mut flags = Vec::new();
            if p.many {
                flags.push("many");
            }
            if p.optional {
                flags.push("optional");
            }
            let flags = if flags.is_empty() { String::new() } else { format!(" ({})", flags.join(", ")) };
            out.push_str(&format!("| `{}`{flags} | `{}` | {} |\n", p.name, p.ty, p.doc));
        }
    }
    out
}

fn cache_command(cmd: CacheCommand, cache: Option<PathBuf>) -> Result<u8> {
    match cmd {
        CacheCommand::Stats { json } => {
            let store = open_store(cache, LockMode::Shared)?;
            let s = store.stats()?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                println!("cache:    {}", s.location);
                println!("blobs:    {} ({})", s.blobs, human_bytes(s.blob_bytes));
                println!("actions:  {} ({} recorded)", s.actions, s.recorded_actions);
                println!("runs:     {}", s.runs);
                println!("temp:     {} files ({})", s.temp_files, human_bytes(s.temp_bytes));
            }
            Ok(exit::OK)
        }
        CacheCommand::Gc { max_size } => {
            let max = match parse_size(&max_size) {
                Some(m) => m,
                None => {
                    output::eprint_line(&format!("error: `{max_size}` is not a size; write e.g. 500M, 10G or 1.5GiB"));
                    return Ok(exit::GRAPH_ERROR);
                }
            };
            let store = open_store(cache, LockMode::Exclusive)?;
            let r = store.gc(max)?;
            println!(
                "removed {} blobs, {} actions, {} temp files: {} -> {} ({} protected by the latest runs)",
                r.blobs_removed,
                r.actions_removed,
                r.temp_removed,
                human_bytes(r.bytes_before),
                human_bytes(r.bytes_after),
                human_bytes(r.protected_bytes)
            );
            if r.bytes_after > max {
                println!("note: the latest runs need more than {}; nothing they need was removed", human_bytes(max));
            }
            Ok(exit::OK)
        }
        CacheCommand::Ply { digest, out, by_material } => {
            let (d, bytes) = match load_blob(cache, &digest)? {
                Ok(b) => b,
                Err(code) => return Ok(code),
            };
            // The readers go by the bytes' own format, not the artifact's type.
            let art = n2p_engine::registry::Artifact { ty: n2p_engine::ArtifactType::POINT_CLOUD, digest: d, bytes: bytes.into() };
            let (ply, what) = if let Ok((cloud, space)) = n2p_nodes::artifacts::point_cloud_from_artifact(&art) {
                let mut ply = n2p_nodes::ply::PlyCloud { positions: cloud.positions.clone(), columns: Vec::new() };
                if let Some(c) = &cloud.colors {
                    ply = ply.with_colors(c);
                }
                (ply, format!("{} points ({space:?} space)", cloud.len()))
            } else if let Ok(f) = n2p_nodes::artifacts::Features::from_artifact(&art)
                && let Some((pos, space)) = &f.positions
            {
                let colours = n2p_nodes::colour::pca_colours(&f.vectors, f.dim);
                let ply = n2p_nodes::ply::PlyCloud { positions: pos.clone(), columns: Vec::new() }.with_colors(&colours);
                (ply, format!("{} points ({space:?} space) coloured by the PCA of their {}-d `{}` features", pos.len(), f.dim, f.model))
            } else if let Ok(f) = n2p_nodes::artifacts::PropertyField::from_artifact(&art) {
                let mean = f.centres();
                let (colours, how) = if by_material {
                    let idx = n2p_nodes::regress::material_index(&f);
                    let legend: Vec<String> =
                        f.materials.iter().enumerate().map(|(k, m)| format!("{} {:?}", m.name, n2p_nodes::colour::palette(k))).collect();
                    (idx.iter().map(|&k| n2p_nodes::colour::palette(k)).collect::<Vec<_>>(), format!("by material: {}", legend.join(", ")))
                } else {
                    let (c, lo, hi) = n2p_nodes::colour::by_value(&mean);
                    (c, format!("by {} from {lo} to {hi} {} (viridis)", f.property, f.unit))
                };
                let mut ply = n2p_nodes::ply::PlyCloud { positions: f.positions.clone(), columns: Vec::new() }.with_colors(&colours);
                ply.columns.push((f.property.clone(), n2p_nodes::ply::Column::F32(mean)));
                (ply, format!("{} points coloured {how}", f.positions.len()))
            } else {
                output::eprint_line(&format!("error: artifact {} is not a point cloud, point features or a property field", d.short()));
                return Ok(exit::ERROR);
            };
            let bytes = ply.to_binary().map_err(|e| anyhow::anyhow!("{e}"))?;
            std::fs::write(&out, bytes).with_context(|| format!("writing {}", out.display()))?;
            println!("wrote {what} to {}", out.display());
            Ok(exit::OK)
        }
        CacheCommand::Cat { digest } => {
            let (_, bytes) = match load_blob(cache, &digest)? {
                Ok(b) => b,
                Err(code) => return Ok(code),
            };
            use std::io::Write;
            std::io::stdout().write_all(&bytes)?;
            Ok(exit::OK)
        }
    }
}

/// An artifact's bytes by digest, or the exit code after saying why there are none.
fn load_blob(cache: Option<PathBuf>, digest: &str) -> Result<Result<(Digest, Vec<u8>), u8>> {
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

fn field_command(cmd: FieldCommand, cache: Option<PathBuf>) -> Result<u8> {
    let FieldCommand::Render { digest, view, orbit, size, out } = cmd;
    let (d, bytes) = match load_blob(cache, &digest)? {
        Ok(b) => b,
        Err(code) => return Ok(code),
    };
    let (field, header) = match n2p_nodes::nerf::artifact::from_bytes(&bytes, &format!("artifact {}", d.short())) {
        Ok(f) => f,
        Err(e) => {
            output::eprint_line(&format!("error: {e} (is {} a radiance_field artifact?)", d.short()));
            return Ok(exit::ERROR);
        }
    };
    let Some(first) = header.cameras.first().copied() else {
        output::eprint_line("error: the field has no training cameras to start from");
        return Ok(exit::ERROR);
    };
    let mut camera = match (view, &orbit) {
        (Some(i), _) => match header.cameras.get(i) {
            Some(c) => *c,
            None => {
                output::eprint_line(&format!("error: --view {i}: the field has {} training cameras", header.cameras.len()));
                return Ok(exit::GRAPH_ERROR);
            }
        },
        (None, Some(spec)) => {
            let parts: Vec<f64> = spec.split(',').filter_map(|p| p.trim().parse().ok()).collect();
            let [az, el] = parts[..] else {
                output::eprint_line(&format!("error: --orbit {spec}: write azimuth,elevation in degrees, e.g. 30,20"));
                return Ok(exit::GRAPH_ERROR);
            };
            let target_f = n2p_nodes::look_at_point(&field, &header.cameras);
            let target = field.transform.field_to_world(target_f);
            let radius = header.cameras.iter().map(|c| (c.center() - target).length()).sum::<f64>() / header.cameras.len() as f64;
            let (az, el) = (az.to_radians(), el.to_radians());
            // Orbit in field space (its +Z is the cameras' mean up), then back to world.
            let offset_f = glam::DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let eye = field.transform.field_to_world(target_f + offset_f * field.transform.length_to_field(radius));
            n2p_nodes::scene::Camera::look_at(first.intrinsics, eye, target)
        }
        (None, None) => first,
    };
    if let Some(s) = size {
        let k = &mut camera.intrinsics;
        let (sx, sy) = (s as f64 / k.width as f64, s as f64 / k.height as f64);
        *k = n2p_nodes::scene::Intrinsics {
            fx: k.fx * sx,
            fy: k.fy * sy,
            cx: k.cx * sx,
            cy: k.cy * sy,
            width: s,
            height: s,
            distortion: k.distortion,
        };
    }
    let (color, _, _) = n2p_nodes::nerf::train::render_view(&field, &camera, [1.0; 3]);
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        let c = color[(y * w + x) as usize];
        image::Rgb(c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
    });
    img.save(&out).with_context(|| format!("writing {}", out.display()))?;
    println!("rendered {w}x{h} from the field ({} backend, {} steps) to {}", header.backend, header.steps, out.display());
    Ok(exit::OK)
}

/// A synthetic scene description, or the exit code after printing why it does not load.
fn load_synth_object(desc: &Path) -> std::result::Result<n2p_nodes::synth::Object, u8> {
    n2p_nodes::synth::Object::load(desc).map_err(|e| {
        output::eprint_line(&format!("error: {e}"));
        exit::GRAPH_ERROR
    })
}

fn scene_command(cmd: SceneCommand) -> Result<u8> {
    match cmd {
        SceneCommand::Synth { desc, out, render } => {
            let object = match load_synth_object(&desc) {
                Ok(o) => o,
                Err(code) => return Ok(code),
            };
            let bar = output::stderr_bar(render.views as u64);
            bar.set_message("rendering views");
            let started = std::time::Instant::now();
            let gt = n2p_nodes::synth::write_scene(&object, &out, &render.options(), |done, _| bar.set_position(done as u64))
                .with_context(|| format!("writing the scene to {}", out.display()))?;
            bar.finish_and_clear();
            println!(
                "wrote {} ({} views of {s}x{s}) to {} in {:.1} s: mass {:.4} kg, volume {:.6} m^3",
                gt.name,
                render.views,
                out.display(),
                started.elapsed().as_secs_f64(),
                gt.mass_kg,
                gt.volume_m3,
                s = render.size
            );
            Ok(exit::OK)
        }
        SceneCommand::Dataset { descs, out, split, render } => {
            let mut objects = Vec::with_capacity(descs.len());
            for d in &descs {
                match load_synth_object(d) {
                    Ok(o) => objects.push(o),
                    Err(code) => return Ok(code),
                }
            }
            let bar = output::stderr_bar(objects.len() as u64);
            let started = std::time::Instant::now();
            let written = n2p_nodes::synth::write_dataset(&objects, &out, &render.options(), &split, |i, name| {
                bar.set_position(i as u64);
                bar.set_message(format!("rendering {name}"));
            })
            .with_context(|| format!("writing the dataset to {}", out.display()))?;
            bar.finish_and_clear();
            for w in &written {
                println!("  {}: {} ({:.4} kg)", w.scene, w.truth.description, w.truth.mass_kg);
            }
            println!(
                "wrote {} scenes ({} views of {s}x{s}) in split `{split}` to {} in {:.1} s",
                written.len(),
                render.views,
                out.display(),
                started.elapsed().as_secs_f64(),
                s = render.size
            );
            Ok(exit::OK)
        }
        SceneCommand::Check { dir } => {
            let scene = match n2p_nodes::scene::nerfstudio::load(&dir, &Default::default()) {
                Ok(s) => s,
                Err(e) => {
                    output::eprint_line(&format!("error: {e}"));
                    return Ok(exit::GRAPH_ERROR);
                }
            };
            let h = &scene.header;
            println!("scene `{}`: {} views", h.name, h.views.len());
            if let Some(v) = h.views.first() {
                let k = v.camera.intrinsics;
                println!(
                    "  first view {}: {}x{}, fx {:.1} fy {:.1} cx {:.1} cy {:.1}, mask from {:?}",
                    v.name, k.width, k.height, k.fx, k.fy, k.cx, k.cy, v.mask
                );
            }
            let with_depth = h.views.iter().filter(|v| v.depth.is_some()).count();
            println!("  depth maps: {with_depth} of {}", h.views.len());
            println!("  world to field: scale {:.4} (1 field unit = {:.4} world units)", h.transform.scale, 1.0 / h.transform.scale);
            match &h.ground_truth {
                Some(gt) => {
                    println!("  ground truth: mass {} kg (from {})", gt.mass_kg.map_or("unknown".into(), |m| format!("{m:.4}")), gt.source)
                }
                None => println!("  ground truth: none"),
            }
            if let Some(d) = &h.description {
                println!("  description: {d}");
            }
            Ok(exit::OK)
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

fn human_bytes(b: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u < UNITS.len() - 1 {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 { format!("{b} B") } else { format!("{v:.1} {}", UNITS[u]) }
}

struct FetchBar(indicatif::ProgressBar);

impl n2p_nodes::clip::models::FetchProgress for FetchBar {
    fn progress(&self, file: &str, done: u64, total: u64) {
        if self.0.length() != Some(total) {
            self.0.set_length(total);
        }
        self.0.set_message(file.to_string());
        self.0.set_position(done);
    }
}

fn models_command(cmd: ModelsCommand) -> Result<u8> {
    use n2p_nodes::clip::models::{self, FileState};
    let fail = |e: models::ModelError| {
        output::eprint_line(&format!("error: {e}"));
        Ok(exit::ERROR)
    };
    match cmd {
        ModelsCommand::List => {
            let all = match models::registry() {
                Ok(a) => a,
                Err(e) => return fail(e),
            };
            println!("models in {}", models::store_dir().display());
            for m in &all {
                let size: u64 = m.files.iter().map(|f| f.size).sum();
                let state = if m.files.is_empty() {
                    if models::resolve(&m.name).is_ok() { "exported".to_string() } else { "export only".to_string() }
                } else {
                    let present = m.files.iter().filter(|f| models::model_dir(&m.name).join(&f.file).is_file()).count();
                    if present == m.files.len() { "fetched".into() } else { format!("{present}/{} files", m.files.len()) }
                };
                let size = if size > 0 { format!("{:.0} MB", size as f64 / 1e6) } else { "-".into() };
                println!("  {:<34} {:>4}-d {:>8}  {:<12} {}", m.name, m.embed_dim, size, state, m.description);
            }
            Ok(exit::OK)
        }
        ModelsCommand::Fetch { name } => {
            let spec = match models::find(&name) {
                Ok(s) => s,
                Err(e) => return fail(e),
            };
            let bar = output::stderr_bar(0);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{msg:>12} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            let r = models::fetch(&spec, &FetchBar(bar.clone()));
            bar.finish_and_clear();
            match r {
                Ok(dir) => {
                    println!("{} is in {} (verified)", spec.name, dir.display());
                    Ok(exit::OK)
                }
                Err(e) => fail(e),
            }
        }
        ModelsCommand::Verify { name } => {
            let all = match name.as_deref().map(models::find).transpose() {
                Ok(Some(one)) => vec![one],
                Ok(None) => match models::registry() {
                    Ok(a) => a,
                    Err(e) => return fail(e),
                },
                Err(e) => return fail(e),
            };
            let mut bad = false;
            for m in &all {
                let states = match models::verify(m) {
                    Ok(s) => s,
                    Err(e) => return fail(e),
                };
                for (f, st) in states {
                    let line = match st {
                        FileState::Ok => "ok".to_string(),
                        FileState::Missing => "not fetched".to_string(),
                        FileState::Partial(n) => format!("partial ({n} of {} bytes; `n2p models fetch` resumes)", f.size),
                        FileState::Corrupt(why) => {
                            bad = true;
                            format!("CORRUPT: {why} (delete it and fetch again)")
                        }
                    };
                    println!("{} {}: {line}", m.name, f.file);
                }
            }
            Ok(if bad { exit::ERROR } else { exit::OK })
        }
        ModelsCommand::Path { name } => {
            match models::find(&name) {
                Ok(m) => println!("{}", models::model_dir(&m.name).display()),
                Err(e) => return fail(e),
            }
            Ok(exit::OK)
        }
    }
}

fn describe_plugin(path: &Path) -> std::result::Result<String, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let p = n2p_nodes::plugin_nodes::load_component(&bytes, &path.display().to_string()).map_err(|e| e.to_string())?;
    let m = &p.manifest;
    let caps = |v: &[String]| if v.is_empty() { "none".to_string() } else { v.join(", ") };
    Ok(format!(
        "{} {} ({} plugin, world {}-plugin of {})\n  {}\n  digest {}\n  http: {}\n  secrets: {}",
        m.name,
        m.version,
        p.kind.as_str(),
        p.kind.as_str(),
        n2p_plugin_host::WIT_PACKAGE,
        m.description,
        p.digest,
        caps(&m.http),
        caps(&m.secrets)
    ))
}

fn plugin_command(cmd: PluginCommand) -> Result<u8> {
    match cmd {
        PluginCommand::List => {
            let by_name = n2p_nodes::plugin_nodes::installed_dirs();
            let mut dirs = vec![PathBuf::from("plugins"), PathBuf::from("target/n2p-assets/plugins")];
            dirs.extend(by_name.iter().cloned());
            // One listing per directory, however it was spelled.
            let mut seen = std::collections::BTreeSet::new();
            dirs.retain(|d| seen.insert(d.canonicalize().unwrap_or_else(|_| d.clone())));
            let mut found = 0;
            for d in dirs {
                let Ok(entries) = std::fs::read_dir(&d) else { continue };
                let mut files: Vec<PathBuf> =
                    entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "wasm")).collect();
                files.sort();
                for f in files {
                    found += 1;
                    match describe_plugin(&f) {
                        Ok(text) => println!("{}: {}", f.display(), text.lines().next().unwrap_or("")),
                        Err(e) => println!("{}: BROKEN: {e}", f.display()),
                    }
                }
            }
            if found == 0 {
                println!(
                    "no plugins found (looked in ./plugins, target/n2p-assets/plugins, $N2P_PLUGIN_PATH and the user data directory's n2p/plugins)"
                );
            }
            let shown: Vec<String> = by_name.iter().map(|d| d.display().to_string()).collect();
            println!("graphs find plugins by name (`\"name\": ..` on a `plugin` node) in: {}", shown.join(", "));
            Ok(exit::OK)
        }
        PluginCommand::Install { file, force } => {
            let bytes = std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let plugin = match n2p_nodes::plugin_nodes::load_component(&bytes, &file.display().to_string()) {
                Ok(p) => p,
                Err(e) => {
                    output::eprint_line(&format!("error: {e}"));
                    return Ok(exit::ERROR);
                }
            };
            let Some(dir) = n2p_nodes::plugin_nodes::install_dir() else {
                output::eprint_line("error: no user data directory (set XDG_DATA_HOME or HOME)");
                return Ok(exit::ERROR);
            };
            // The name comes from the plugin itself: only a plain identifier becomes a file name.
            let name = n2p_nodes::plugin_nodes::normalise_name(&plugin.manifest.name);
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_') {
                output::eprint_line(&format!(
                    "error: plugin {} names itself `{}`; an installed plugin's name must be letters, digits, `-` and `_`",
                    file.display(),
                    plugin.manifest.name
                ));
                return Ok(exit::ERROR);
            }
            let to = dir.join(format!("{name}.wasm"));
            if to.exists() && !force {
                output::eprint_line(&format!("error: {} is installed already; --force replaces it", to.display()));
                return Ok(exit::ERROR);
            }
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            // Copy then rename, so a graph never loads a half-written component.
            let tmp = dir.join(format!(".{name}.wasm.partial"));
            std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
            std::fs::rename(&tmp, &to).with_context(|| format!("installing {}", to.display()))?;
            println!(
                "installed `{}` {} ({} plugin) as {}; a graph names it with `\"name\": \"{name}\"` on a `plugin` node",
                plugin.manifest.name,
                plugin.manifest.version,
                plugin.kind.as_str(),
                to.display()
            );
            Ok(exit::OK)
        }
        PluginCommand::Check { file } => match describe_plugin(&file) {
            Ok(text) => {
                println!("ok: {text}");
                Ok(exit::OK)
            }
            Err(e) => {
                output::eprint_line(&format!("error: {e}"));
                Ok(exit::ERROR)
            }
        },
        PluginCommand::New { name, kind, sdk } => {
            let dir = PathBuf::from(&name);
            if dir.exists() {
                bail!("{} exists already", dir.display());
            }
            let crate_name = name.replace('_', "-");
            let ident = name.replace('-', "_");
            let sdk_rel = pathdiff(&sdk, &dir);
            std::fs::create_dir_all(dir.join("src"))?;
            std::fs::write(
                dir.join("Cargo.toml"),
                format!(
                    "[package]\nname = \"{crate_name}\"\nversion = \"0.1.0\"\nedition = \"2024\"\n\n[lib]\ncrate-type = [\"cdylib\"]\n\n[dependencies]\nn2p-plugin-sdk = {{ path = \"{}\", features = [\"{kind}\"] }}\n\n[profile.release]\nopt-level = \"s\"\nlto = true\nstrip = true\npanic = \"abort\"\n\n[workspace]\n",
                    sdk_rel.display()
                ),
            )?;
            std::fs::write(dir.join("src/lib.rs"), plugin_template(&kind, &ident))?;
            println!("wrote {}/ ({kind} plugin); build it with `n2p plugin build {}`", dir.display(), dir.display());
            Ok(exit::OK)
        }
        PluginCommand::Build { dir } => {
            // Cargo names the components it built (wherever CARGO_TARGET_DIR puts them); its
            // diagnostics still go to stderr, rendered.
            let run = std::process::Command::new("cargo")
                .args(["build", "--release", "--target", "wasm32-wasip2", "--message-format=json-render-diagnostics"])
                .current_dir(&dir)
                .stdout(std::process::Stdio::piped())
                .output()
                .context(
                    "running cargo (is a Rust toolchain with the wasm32-wasip2 target installed? `rustup target add wasm32-wasip2`)",
                )?;
            if !run.status.success() {
                output::eprint_line("error: the plugin did not build (see cargo's output above)");
                return Ok(exit::ERROR);
            }
            let components: Vec<PathBuf> = String::from_utf8_lossy(&run.stdout)
                .lines()
                .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .filter(|m| m["reason"] == "compiler-artifact")
                .flat_map(|m| m["filenames"].as_array().cloned().unwrap_or_default())
                .filter_map(|f| f.as_str().map(PathBuf::from))
                .filter(|p| p.extension().is_some_and(|x| x == "wasm"))
                .collect();
            if components.is_empty() {
                output::eprint_line(&format!("error: cargo built no component in {} (is its crate-type cdylib?)", dir.display()));
                return Ok(exit::ERROR);
            }
            for p in components {
                match describe_plugin(&p) {
                    Ok(text) => println!("built {}: {}", p.display(), text.lines().next().unwrap_or("")),
                    Err(e) => {
                        output::eprint_line(&format!("error: {e}"));
                        return Ok(exit::ERROR);
                    }
                }
            }
            Ok(exit::OK)
        }
    }
}

/// `to` relative to `from` when both are relative paths (the scaffold's SDK dependency).
fn pathdiff(to: &Path, from: &Path) -> PathBuf {
    if to.is_absolute() {
        return to.to_path_buf();
    }
    let up = from.components().count();
    let mut p = PathBuf::new();
    for _ in 0..up {
        p.push("..");
    }
    p.join(to)
}

fn plugin_template(kind: &str, name: &str) -> String {
    match kind {
        "property" => format!(
            r#"//! The `{name}` property plugin.

n2p_plugin_sdk::simple_property! {{
    name: "{name}",
    version: "0.1.0",
    description: "what this property is",
    unit: "unit",
    k: 5,
    temperature: 0.1,
    integrated: false,
    system_prompt: "You will be provided with captions that each describe an image of an object. Based on the caption, give me {{k}} materials that the object might be made of, along with the {name} (in unit) of each. Format: (material 1: low-high unit);(material 2: low-high unit)",
    user_message: "Caption: \"{{caption}}\" Materials: \"{{materials}}\"",
}}
"#
        ),
        "prompt" => format!(
            r#"//! The `{name}` prompt plugin.

use n2p_plugin_sdk::prompt::{{Guest, PluginManifest, Message, export_prompt}};

struct Plugin;

impl Guest for Plugin {{
    fn manifest() -> PluginManifest {{
        PluginManifest {{ name: "{name}".into(), version: "0.1.0".into(), description: "what it changes".into(), http: Vec::new(), secrets: Vec::new() }}
    }}
    fn transform(_node_kind: String, messages: Vec<Message>) -> Vec<Message> {{
        messages
    }}
}}

export_prompt!(Plugin);
"#
        ),
        _ => format!(
            r#"//! The `{name}` provider plugin.

use n2p_plugin_sdk::provider::{{Completion, CompletionRequest, Guest, HttpRequest, PluginManifest, ProviderError, Usage, export_provider, send}};

struct Plugin;

impl Guest for Plugin {{
    fn manifest() -> PluginManifest {{
        PluginManifest {{
            name: "{name}".into(),
            version: "0.1.0".into(),
            description: "which API it speaks".into(),
            http: vec!["https://api.example.com/".into()],
            secrets: vec!["EXAMPLE_API_KEY".into()],
        }}
    }}
    fn complete(req: CompletionRequest) -> Result<Completion, ProviderError> {{
        let resp = send(&HttpRequest {{
            method: "POST".into(),
            url: "https://api.example.com/v1/complete".into(),
            headers: vec![("authorization".into(), "Bearer {{{{secret:EXAMPLE_API_KEY}}}}".into())],
            body: req.messages.iter().map(|m| m.content.clone()).collect::<Vec<_>>().join("
").into_bytes(),
        }})
        .map_err(ProviderError::Internal)?;
        Ok(Completion {{ text: String::from_utf8_lossy(&resp.body).into_owned(), usage: Usage {{ prompt_tokens: 0, completion_tokens: 0 }} }})
    }}
}}

export_provider!(Plugin);
"#
        ),
    }
}

/// Where `n2p report` writes a report node's page: `<node>.html`, and for a node of a foreach
/// item (`each/<item>/<node>`) `<item>/<node>.html`, the layout the summary page links to (so an
/// item keeps its name; only what would leave the directory is replaced).
fn report_page_path(out: &Path, node_id: &str) -> PathBuf {
    let safe = |s: &str| -> String {
        let t: String = s.chars().map(|c| if c == '/' || c == '\\' || c.is_control() { '_' } else { c }).collect();
        if t.trim_matches('.').is_empty() { "_".to_string() } else { t }
    };
    match node_id.split('/').collect::<Vec<_>>().as_slice() {
        [_, item, node] => out.join(safe(item)).join(format!("{}.html", safe(node))),
        _ => out.join(format!("{}.html", safe(&node_id.replace('/', "_")))),
    }
}

fn eval_command(cache: Option<PathBuf>, digest: &str, csv: Option<PathBuf>, json: Option<PathBuf>) -> Result<u8> {
    let (d, bytes) = match load_blob(cache, digest)? {
        Ok(b) => b,
        Err(code) => return Ok(code),
    };
    let m: n2p_nodes::Metrics = match serde_json::from_slice(&bytes) {
        Ok(m) => m,
        Err(e) => {
            output::eprint_line(&format!("error: artifact {} is not metrics: {e}", d.short()));
            return Ok(exit::ERROR);
        }
    };
    let names = m.objects.iter().filter_map(|o| o.object.as_ref()).chain(m.skipped.iter().filter_map(|o| o.object.as_ref()));
    let width = names.map(String::len).max().unwrap_or(6).max(6);
    println!(
        "{:<width$}  {:>10}  {:>10}  {:>22}  {:>9}  {:>6}  {:>6}  {:>6}",
        "object", "truth", "predicted", "range", "ADE", "ALDE", "APE", "MnRE"
    );
    for o in &m.objects {
        println!(
            "{:<width$}  {:>10.4}  {:>10.4}  {:>22}  {:>9.4}  {:>6.3}  {:>6.3}  {:>6.3}",
            o.object.as_deref().unwrap_or("-"),
            o.truth,
            o.predicted,
            format!("[{:.4}, {:.4}]", o.low, o.high),
            o.ade,
            o.alde,
            o.ape,
            o.mnre
        );
    }
    // No object evaluated: the means are undefined, shown as `-`.
    let mean = |v: f64, digits: usize| if v.is_finite() { format!("{v:.digits$}") } else { "-".to_string() };
    println!(
        "{:<width$}  {:>10}  {:>10}  {:>22}  {:>9}  {:>6}  {:>6}  {:>6}",
        format!("mean of {}", m.count),
        "",
        "",
        "",
        mean(m.ade, 4),
        mean(m.alde, 3),
        mean(m.ape, 3),
        mean(m.mnre, 3)
    );
    for s in &m.skipped {
        println!("{:<width$}  not evaluated: {}", s.object.as_deref().unwrap_or("-"), s.reason);
    }
    println!("({}; ADE in {})", m.property, m.unit);
    if let Some(p) = csv {
        std::fs::write(&p, n2p_nodes::evaluate::metrics_csv(&m)).with_context(|| format!("writing {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    if let Some(p) = json {
        std::fs::write(&p, &bytes).with_context(|| format!("writing {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(exit::OK)
}

fn report_command(cache: Option<PathBuf>, graph: &str, out: Option<PathBuf>) -> Result<u8> {
    // A file names its graph in `name: "..."`.
    let name = if graph.ends_with(".ron") && Path::new(graph).is_file() {
        let text = std::fs::read_to_string(graph).with_context(|| format!("reading {graph}"))?;
        let Some(n) = text.split("name:").nth(1).and_then(|r| r.split('"').nth(1)) else {
            bail!("{graph} names no graph (`name: \"...\"`)");
        };
        n.to_string()
    } else {
        graph.to_string()
    };
    let store = open_store(cache, LockMode::Shared)?;
    let Some(run) = store.get_run(&name)? else {
        output::eprint_line(&format!("error: graph `{name}` has not run with the cache at {}; run it first", store.location()));
        return Ok(exit::ERROR);
    };
    let out = out.unwrap_or_else(|| PathBuf::from("report").join(&name));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut rows = String::new();
    let mut prov = Vec::new();
    for n in &run.nodes {
        let c = n.components.as_ref();
        let kind = c.map(|c| c.kind.as_str()).unwrap_or("?");
        let params: Vec<String> = c.map(|c| c.params.iter().map(|(k, v)| format!("{k} = {v}")).collect()).unwrap_or_default();
        let outputs: Vec<String> = n.outputs.iter().map(|(k, d)| format!("{k}: {}", d.short())).collect();
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{:?}</td><td><code>{}</code></td><td>{}</td><td><code>{}</code></td></tr>",
            n2p_nodes::report::esc_text(&n.id),
            n2p_nodes::report::esc_text(kind),
            n.status,
            n.key.map(|k| k.short()).unwrap_or_default(),
            n2p_nodes::report::esc_text(&params.join(", ")),
            n2p_nodes::report::esc_text(&outputs.join(" "))
        ));
        prov.push(serde_json::json!({
            "node": n.id, "kind": kind, "status": format!("{:?}", n.status), "key": n.key.map(|k| k.hex()),
            "params": c.map(|c| serde_json::to_value(&c.params).unwrap_or_default()),
            "outputs": n.outputs.iter().map(|(k, d)| (k.clone(), d.hex())).collect::<std::collections::BTreeMap<_, _>>(),
            "reason": n.reason,
        }));
    }
    let cached = run.nodes.iter().filter(|n| n.status == n2p_engine::store::NodeStatus::Cached).count();
    let section = format!(
        "<h2>Run provenance</h2><p>graph <b>{}</b>, n2p {}, finished at unix time {}; {} of {} nodes were cached. Model and plugin digests are the outputs of the <code>clip_model</code>, <code>text_model</code> and <code>plugin</code> nodes.</p><table><tr><th>node</th><th>kind</th><th>status</th><th>key</th><th>parameters</th><th>outputs</th></tr>{rows}</table>",
        n2p_nodes::report::esc_text(&name),
        env!("CARGO_PKG_VERSION"),
        run.finished_unix,
        cached,
        run.nodes.len()
    );
    let mut written = Vec::new();
    for n in &run.nodes {
        if !matches!(n.components.as_ref().map(|c| c.kind.as_str()), Some("report" | "summary_report")) {
            continue;
        }
        let Some(d) = n.outputs.get("html") else { continue };
        let Some(bytes) = store.get_blob(d)? else { continue };
        let page = String::from_utf8_lossy(&bytes);
        let page = match page.rfind("</body>") {
            Some(i) => format!("{}{section}{}", &page[..i], &page[i..]),
            None => format!("{page}{section}"),
        };
        let file = report_page_path(&out, &n.id);
        if let Some(dir) = file.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::write(&file, page).with_context(|| format!("writing {}", file.display()))?;
        written.push(file);
    }
    let json = out.join("provenance.json");
    std::fs::write(
        &json,
        serde_json::to_vec_pretty(&serde_json::json!({ "graph": name, "finished_unix": run.finished_unix, "nodes": prov }))?,
    )
    .with_context(|| format!("writing {}", json.display()))?;
    if written.is_empty() {
        println!("graph `{name}` has no report node in its latest run; wrote {}", json.display());
    } else {
        for w in &written {
            println!("wrote {}", w.display());
        }
        println!("wrote {}", json.display());
    }
    Ok(exit::OK)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_pages_of_foreach_items_go_in_a_folder_per_item() {
        let out = Path::new("/r");
        assert_eq!(report_page_path(out, "report"), PathBuf::from("/r/report.html"));
        assert_eq!(report_page_path(out, "each/MUG SYN/report"), PathBuf::from("/r/MUG SYN/report.html"));
        assert_eq!(report_page_path(out, "each/../report"), PathBuf::from("/r/_/report.html"));
    }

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
