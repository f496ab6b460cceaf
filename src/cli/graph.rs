//! `n2p graph check|plan|run|explain|watch`: loading a graph file, planning it against the
//! cache, running it, and the summary printed after a run.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result};
use n2p_engine::diag::{Diagnostic, SourceFile, did_you_mean};
use n2p_engine::events::EventSink;
use n2p_engine::exec::{ExecOptions, execute};
use n2p_engine::graph::ResolvedGraph;
use n2p_engine::plan::Db as _;
use n2p_engine::plan::{PlanState, Planner, explain};
use n2p_engine::store::{LockMode, RunRecord, Store};
use n2p_engine::{Determinism, Registry};

use super::results::{print_skipped_records, print_summary};
use super::{CANCEL, CacheSpec, exit, install_ctrlc, open_store};
use crate::{output, render};

#[derive(clap::Args, Clone)]
pub(crate) struct GraphArgs {
    /// The graph file (RON).
    file: PathBuf,
    /// Override a graph parameter: --set name=value (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
}

#[derive(clap::Args, Clone)]
pub(crate) struct RunArgs {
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
    /// Run one shard of the foreach items, for a batch split over machines sharing a bucket
    /// cache: I/N (0 <= I < N), or `auto` (Slurm array or Kubernetes Indexed Job variables).
    /// Nodes that gather every item run later, without --shard.
    #[arg(long, value_name = "I/N|auto")]
    shard: Option<String>,
    /// Trust no file fingerprint: hash every file again and run every volatile reader and sink.
    #[arg(long)]
    rehash: bool,
}

#[derive(clap::Subcommand)]
pub(crate) enum GraphCommand {
    /// Report every error in a graph (exit 2 if any).
    Check(GraphArgs),
    /// List the parameters `--set name=..` reaches (the graph's own, those of the files it takes
    /// parameters from, and those of the graphs it uses), with the values they would run with.
    Params(GraphArgs),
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
    let dirs = n2p_engine::graph::PathDirs {
        graph: absolute_parent(&args.file)?,
        cwd: std::env::current_dir().context("reading the current directory")?,
    };
    let planner = Planner::new(registry, source.clone(), dirs, overrides.clone(), refresh);
    Ok(Ok(Loaded { source, overrides, planner }))
}

fn absolute_parent(file: &Path) -> Result<PathBuf> {
    let parent = file.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let cwd = std::env::current_dir().context("reading the current directory")?;
    Ok(cwd.join(parent))
}

fn report_diags(l: &Loaded, diags: &[Diagnostic]) -> u8 {
    render::to_stderr(&l.source, &l.overrides, &l.planner.loaded_files(), diags);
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

pub(crate) fn graph_command(cmd: GraphCommand, cache: CacheSpec, registry: Arc<Registry>) -> Result<u8> {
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
        GraphCommand::Params(args) => {
            let mut l = match load(&args, registry, Vec::new())? {
                Ok(l) => l,
                Err(code) => return Ok(code),
            };
            match l.planner.resolved() {
                Ok(g) => {
                    super::params::print_params(&g);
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
            let plan = match l.planner.plan(&*store)? {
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
            let t = Timings::start();
            let mut l = match load(&args.graph, registry.clone(), args.refresh.clone())? {
                Ok(l) => l,
                Err(code) => return Ok(code),
            };
            t.lap("read the graph file");
            let store = open_store(cache, LockMode::Shared)?;
            t.lap("open the cache");
            run_once(&mut l, &args, &registry, &*store, &t)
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
            let plan = match l.planner.plan(&*store)? {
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
                // What a reader will look for and not find, with the rule that placed it.
                let reads = l.planner.db.registry().get(&n.kind).is_some_and(|k| k.schema().determinism == Determinism::Volatile);
                if reads {
                    for m in n2p_engine::paths::missing_paths(&n.path_origins, &n.params, None) {
                        println!("  warning: {m}");
                    }
                }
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
            loop {
                let _ = run_once(&mut l, &args, &registry, &*store, &Timings::off())?;
                let last_seen = super::watch::watched_stamps(&args.graph.file, &l.planner);
                // --refresh applies to the first run only.
                l.planner.set_refresh(Vec::new());
                output::eprint_line(&format!("watching {} for changes (Ctrl-C to stop)", args.graph.file.display()));
                loop {
                    if CANCEL.load(Ordering::SeqCst) {
                        return Ok(exit::INTERRUPTED);
                    }
                    std::thread::sleep(Duration::from_millis(200));
                    if super::watch::watched_stamps(&args.graph.file, &l.planner) != last_seen {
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

/// `N2P_TIMINGS=1`: where a run's time goes, one `timing:` line per phase on stderr.
struct Timings(Option<std::cell::Cell<std::time::Instant>>);

impl Timings {
    fn start() -> Self {
        Self(std::env::var_os("N2P_TIMINGS").map(|_| std::cell::Cell::new(std::time::Instant::now())))
    }

    fn off() -> Self {
        Self(None)
    }

    fn lap(&self, what: &str) {
        if let Some(c) = &self.0 {
            let now = std::time::Instant::now();
            output::eprint_line(&format!("timing: {what}: {:.1} ms", (now - c.get()).as_secs_f64() * 1000.0));
            c.set(now);
        }
    }
}

fn run_once(l: &mut Loaded, args: &RunArgs, registry: &Registry, store: &dyn Store, t: &Timings) -> Result<u8> {
    let g = match l.planner.resolved() {
        Ok(g) => g,
        Err(diags) => return Ok(report_diags(l, &diags)),
    };
    t.lap("parse, check and resolve the graph");
    let refresh = match refresh_indices(&g, &args.refresh) {
        Ok(r) => r,
        Err(msg) => {
            output::eprint_line(&format!("error: {msg}"));
            return Ok(exit::GRAPH_ERROR);
        }
    };
    let shard = match &args.shard {
        None => None,
        Some(value) => {
            let selection = super::shard::parse_shard(value, &|k| std::env::var(k).ok().filter(|v| !v.is_empty()))
                .and_then(|(i, n)| g.shard(i, n).ok_or_else(|| format!("--shard: graph `{}` has no foreach items to split", g.name)));
            match selection {
                Ok(s) => {
                    output::eprint_line(&format!(
                        "shard {}/{}: {} foreach item{} of this graph",
                        s.index,
                        s.count,
                        s.items.len(),
                        if s.items.len() == 1 { "" } else { "s" }
                    ));
                    Some(s)
                }
                Err(msg) => {
                    output::eprint_line(&format!("error: {msg}"));
                    return Ok(exit::GRAPH_ERROR);
                }
            }
        }
    };
    let previous: Option<RunRecord> = store.get_run(&g.name)?;
    let opts = ExecOptions {
        shard,
        rehash: args.rehash,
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
    t.lap(&format!("schedule, look up and check every node (fingerprint and cache checks {:.1} ms)", summary.check_micros as f64 / 1000.0));
    if !args.json {
        print_summary(&summary, g.nodes.len(), store);
    }
    print_skipped_records(store);
    t.lap("print the summary and results");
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
