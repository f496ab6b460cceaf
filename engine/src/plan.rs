//! Incremental planning with salsa. The graph text, the `--set` overrides, the files a graph
//! names and the cache's known action results are inputs; parsing, resolution, key computation
//! and the plan are tracked queries, so `graph watch` re-does only what an edit affects.
//!
//! Planning never does I/O: the driver ([`Planner`]) reads whatever the queries ask for and
//! sets it as input, until the plan needs nothing more.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use salsa::Setter;

use crate::Digest;
use crate::diag::{Diagnostic, SourceFile};
use crate::dsl::{GraphFile, parse_graph};
use crate::graph::{PathDirs, ResolvedGraph, required_files, resolve};
use crate::key::{self, KeyComponents, describe_changes};
use crate::registry::Registry;
use crate::reuse::complete_and_present;
use crate::schema::{Determinism, NodeSchema};
use crate::store::{NodeStatus, RunRecord, Store, StoreError, Tier};

#[salsa::db]
pub trait Db: salsa::Database {
    fn registry(&self) -> &Registry;
}

#[salsa::db]
#[derive(Clone)]
pub struct PlanDb {
    storage: salsa::Storage<Self>,
    registry: Arc<Registry>,
}

#[salsa::db]
impl salsa::Database for PlanDb {}

#[salsa::db]
impl Db for PlanDb {
    fn registry(&self) -> &Registry {
        &self.registry
    }
}

/// Output digests of a cached action and the tier it was found in, as the planner needs them.
pub type KnownOutputs = Option<(BTreeMap<String, Digest>, Tier)>;

#[salsa::input]
pub struct Session {
    #[returns(ref)]
    pub source: SourceFile,
    /// The graph file's folder and the working directory (`--set` paths).
    #[returns(ref)]
    pub dirs: PathDirs,
    #[returns(ref)]
    pub overrides: Vec<SourceFile>,
    /// Text of files the graph names (dataset split lists), or why they could not be read.
    #[returns(ref)]
    pub files: BTreeMap<String, Result<String, String>>,
    /// Action-cache lookups made so far: key to output digests, `None` for a miss.
    #[returns(ref)]
    pub known: BTreeMap<Digest, KnownOutputs>,
    /// Nodes (by user pattern) forced with `--refresh`.
    #[returns(ref)]
    pub refresh: Vec<String>,
}

#[salsa::tracked(returns(ref), no_eq)]
pub fn parsed(db: &dyn Db, s: Session) -> Result<GraphFile, Vec<Diagnostic>> {
    parse_graph(s.source(db))
}

/// Every file resolution reads, given those read so far (a used graph may use another).
#[salsa::tracked(returns(ref))]
pub fn needed_files(db: &dyn Db, s: Session) -> Vec<String> {
    match parsed(db, s) {
        Ok(g) => required_files(g, s.overrides(db), s.dirs(db), db.registry(), s.files(db)),
        Err(_) => Vec::new(),
    }
}

#[salsa::tracked(returns(ref), no_eq)]
pub fn resolved(db: &dyn Db, s: Session) -> Result<ResolvedGraph, Vec<Diagnostic>> {
    let g = parsed(db, s).as_ref().map_err(Clone::clone)?;
    resolve(g, s.overrides(db), s.dirs(db), db.registry(), s.files(db))
}

#[derive(Debug, Clone, PartialEq)]
pub enum PlanState {
    /// Its key is known and the action cache has it.
    Cached { key: Digest, outputs: BTreeMap<String, Digest>, tier: Tier },
    /// It will run. `key` is known when every input is cached.
    Run { key: Option<(Digest, KeyComponents)>, reason: PlanReason },
}

#[derive(Debug, Clone, PartialEq)]
pub enum PlanReason {
    Refresh,
    Volatile,
    /// The key is known and not in the cache.
    NotCached,
    /// Inputs come from these nodes, which run first (their output may still match: early cutoff).
    Upstream(Vec<usize>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub states: Vec<PlanState>,
    /// Keys the plan needs looked up before it is final, with their node's index.
    pub unknown: Vec<(Digest, usize)>,
}

#[salsa::tracked(returns(ref), no_eq)]
pub fn plan(db: &dyn Db, s: Session) -> Result<Plan, Vec<Diagnostic>> {
    let graph = resolved(db, s).as_ref().map_err(Clone::clone)?;
    let known = s.known(db);
    let mut refresh = BTreeSet::new();
    for p in s.refresh(db) {
        refresh.extend(graph.matching(p));
    }
    let mut states: Vec<Option<PlanState>> = vec![None; graph.nodes.len()];
    let mut unknown = Vec::new();
    for &i in &graph.order {
        let node = &graph.nodes[i];
        let Some(kind) = db.registry().get(&node.kind) else {
            continue;
        };
        let schema = kind.schema();
        let mut inputs = BTreeMap::new();
        let mut upstream = Vec::new();
        for (port, refs) in &node.inputs {
            let mut ds = Vec::new();
            for r in refs {
                match &states[r.node] {
                    Some(PlanState::Cached { outputs, .. }) => {
                        if let Some(d) = outputs.get(&r.port) {
                            ds.push(*d);
                        }
                    }
                    _ => {
                        if !upstream.contains(&r.node) {
                            upstream.push(r.node);
                        }
                    }
                }
            }
            inputs.insert(port.clone(), ds);
        }
        let state = if !upstream.is_empty() {
            PlanState::Run { key: None, reason: PlanReason::Upstream(upstream) }
        } else {
            let comps = key::for_node(kind.as_ref(), &node.params, inputs);
            let key = comps.key();
            if refresh.contains(&i) {
                PlanState::Run { key: Some((key, comps)), reason: PlanReason::Refresh }
            } else if matches!(schema.determinism, Determinism::Volatile | Determinism::Sink) {
                PlanState::Run { key: Some((key, comps)), reason: PlanReason::Volatile }
            } else {
                match known.get(&key) {
                    Some(Some((outputs, tier))) => PlanState::Cached { key, outputs: outputs.clone(), tier: *tier },
                    Some(None) => PlanState::Run { key: Some((key, comps)), reason: PlanReason::NotCached },
                    None => {
                        unknown.push((key, i));
                        PlanState::Run { key: Some((key, comps)), reason: PlanReason::NotCached }
                    }
                }
            }
        };
        states[i] = Some(state);
    }
    let states = states.into_iter().map(|s| s.unwrap_or(PlanState::Run { key: None, reason: PlanReason::NotCached })).collect();
    Ok(Plan { states, unknown })
}

/// Owns the salsa database and one session; reads what the queries need.
pub struct Planner {
    pub db: PlanDb,
    pub session: Session,
}

impl Planner {
    /// `dirs`: the graph file's folder and the working directory, against which paths written in
    /// the graph and paths given with `--set` resolve.
    pub fn new(registry: Arc<Registry>, source: SourceFile, dirs: PathDirs, overrides: Vec<SourceFile>, refresh: Vec<String>) -> Self {
        let db = PlanDb { storage: salsa::Storage::default(), registry };
        let session = Session::new(&db, source, dirs, overrides, BTreeMap::new(), BTreeMap::new(), refresh);
        Self { db, session }
    }

    /// Replaces the graph text (only if it changed: salsa setters do not compare).
    pub fn set_source(&mut self, source: SourceFile) {
        if *self.session.source(&self.db) != source {
            self.session.set_source(&mut self.db).to(source);
        }
    }

    pub fn set_overrides(&mut self, overrides: Vec<SourceFile>) {
        if *self.session.overrides(&self.db) != overrides {
            self.session.set_overrides(&mut self.db).to(overrides);
        }
    }

    pub fn set_refresh(&mut self, refresh: Vec<String>) {
        if *self.session.refresh(&self.db) != refresh {
            self.session.set_refresh(&mut self.db).to(refresh);
        }
    }

    /// Drops what was learnt of the cache (after a run changed it).
    pub fn forget_cache(&mut self) {
        if !self.session.known(&self.db).is_empty() {
            self.session.set_known(&mut self.db).to(BTreeMap::new());
        }
    }

    /// Reads the files the graph names (re-reading them each call: they may have changed), and
    /// those they name in turn, until resolution asks for nothing new.
    pub fn load_files(&mut self) {
        let mut files: BTreeMap<String, Result<String, String>> = BTreeMap::new();
        loop {
            let wanted = needed_files(&self.db, self.session).clone();
            let new: Vec<String> = wanted.iter().filter(|p| !files.contains_key(*p)).cloned().collect();
            for p in new.iter().cloned() {
                let r = std::fs::read_to_string(&p).map_err(|e| e.to_string());
                files.insert(p, r);
            }
            // Files no longer named are dropped.
            files.retain(|p, _| wanted.contains(p));
            if *self.session.files(&self.db) != files {
                self.session.set_files(&mut self.db).to(files.clone());
            }
            if new.is_empty() {
                return;
            }
        }
    }

    /// The files read for the graph (graph files it uses, split lists), for rendering
    /// diagnostics that point into them and for watching them.
    pub fn loaded_files(&self) -> Vec<SourceFile> {
        self.session.files(&self.db).iter().filter_map(|(p, r)| r.as_ref().ok().map(|t| SourceFile::new(p.clone(), t.as_str()))).collect()
    }

    pub fn resolved(&mut self) -> Result<ResolvedGraph, Vec<Diagnostic>> {
        self.load_files();
        resolved(&self.db, self.session).clone()
    }

    /// The final plan: looks up keys in the store until the plan asks for no more.
    pub fn plan(&mut self, store: &dyn Store) -> Result<Result<Plan, Vec<Diagnostic>>, StoreError> {
        self.load_files();
        loop {
            let p = plan(&self.db, self.session).clone();
            let unknown = match &p {
                Ok(p) if !p.unknown.is_empty() => p.unknown.clone(),
                _ => return Ok(p),
            };
            // A plan with keys resolved its graph: the nodes' schemas say what a hit must hold.
            let schemas: Vec<Option<NodeSchema>> = match resolved(&self.db, self.session) {
                Ok(graph) => {
                    unknown.iter().map(|(_, i)| self.db.registry().get(&graph.nodes[*i].kind).map(|k| k.schema().clone())).collect()
                }
                Err(_) => return Ok(p),
            };
            let mut known = self.session.known(&self.db).clone();
            for ((key, _), schema) in unknown.into_iter().zip(schemas) {
                let outputs = match (store.lookup_action(&key)?, schema) {
                    // The executor's rule (crate::reuse), so "cached" here is a hit there.
                    (Some((rec, tier)), Some(schema)) if complete_and_present(store, &schema, &rec.outputs)? => {
                        Some((rec.outputs.into_iter().map(|(k, o)| (k, o.digest)).collect(), tier))
                    }
                    _ => None,
                };
                known.insert(key, outputs);
            }
            self.session.set_known(&mut self.db).to(known);
        }
    }
}

/// Why a planned node will (or will not) run, against the graph's previous run, in words.
pub fn explain(graph: &ResolvedGraph, plan: &Plan, i: usize, previous: Option<&RunRecord>) -> String {
    let node = &graph.nodes[i];
    let prev = previous.and_then(|p| p.node(&node.id));
    match &plan.states[i] {
        PlanState::Cached { key, tier: Tier::Local, .. } => format!("cached (key {})", key.short()),
        PlanState::Cached { key, tier: Tier::Remote, .. } => format!("cached (remote) (key {})", key.short()),
        PlanState::Run { reason: PlanReason::Refresh, .. } => "will run: forced by --refresh".into(),
        PlanState::Run { reason: PlanReason::Volatile, .. } => {
            "will run unless the files it reads or writes are unchanged since its last run here (its dependents stay cached if its output is unchanged)".into()
        }
        PlanState::Run { reason: PlanReason::Upstream(up), .. } => {
            let names: Vec<String> = up.iter().map(|u| format!("`{}`", graph.nodes[*u].id)).collect();
            let verb = if names.len() == 1 { "reproduces its" } else { "reproduce their" };
            format!("will run unless {} {verb} previous output (early cutoff)", names.join(", "))
        }
        PlanState::Run { key: Some((_, comps)), reason: PlanReason::NotCached } => match prev.and_then(|p| p.components.as_ref()) {
            Some(old) => {
                let changes = comps.changes_since(old);
                if changes.is_empty() {
                    let was = match prev.map(|p| p.status) {
                        Some(NodeStatus::Failed) => "it failed last time",
                        Some(NodeStatus::Skipped) => "it did not run last time",
                        _ => "its cached result is gone (evicted or corrupt)",
                    };
                    format!("will run: key unchanged, but {was}")
                } else {
                    format!("will run: {}", describe_changes(&changes, i, graph))
                }
            }
            None => "will run: no earlier run of this node".into(),
        },
        PlanState::Run { key: None, reason: PlanReason::NotCached } => "will run".into(),
    }
}
