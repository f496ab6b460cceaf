//! The files a graph reads before it can be resolved: the graph files it uses, transitively,
//! each with the parameters of its `params_from` files included, parsed once per resolution.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

use crate::diag::{Diagnostic, SourceFile, SourceId};
use crate::dsl::{GraphFile, GraphRef, RonValue, UseDecl, parse_graph, parse_params};
use crate::overrides::param_defaults;
use crate::paths::PathDirs;
use crate::value::ParamType;

/// The graph files the graph uses, transitively, parsed: by absolute path, the file or why it
/// cannot be used (unreadable, or its own errors). Each graph's parameters include those of its
/// `params_from` files. `read` lists every path looked up.
pub(crate) struct UsedFiles {
    /// The graph run, with its `params_from` parameters.
    pub(crate) top: GraphFile,
    pub(crate) parsed: BTreeMap<String, Result<GraphFile, UseFailure>>,
    /// Per graph file (`None`: the graph run), what is wrong with its `params_from` files.
    pub(crate) include_failures: BTreeMap<Option<String>, Vec<Diagnostic>>,
    pub(crate) read: BTreeSet<String>,
}

pub(crate) enum UseFailure {
    /// Not among the files read yet (the planner reads it next).
    NotRead,
    Unreadable(String),
    Invalid(Vec<Diagnostic>),
}

/// `dir.join(rel)` with `.` and `..` taken out, without touching the file system.
pub(crate) fn joined(dir: &Path, rel: &str) -> String {
    let mut out = PathBuf::new();
    for c in dir.join(rel).components() {
        match c {
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            Component::CurDir => {}
            other => out.push(other.as_os_str()),
        }
    }
    out.to_string_lossy().into_owned()
}

pub(super) fn folder_of(key: &str) -> PathBuf {
    Path::new(key).parent().map(Path::to_path_buf).unwrap_or_default()
}

fn uses_of(file: &GraphFile) -> impl Iterator<Item = &UseDecl> {
    file.uses.iter().chain(file.foreach.iter().flat_map(|f| f.uses.iter()))
}

/// The graph files a file names, resolved against its folder: those its uses name, those they
/// bind as graph arguments, and its own arguments' defaults. (An `Arg` names none: the caller's
/// binding is among the caller's.)
pub(super) fn files_named(file: &GraphFile, dir: &Path) -> Vec<String> {
    let named = uses_of(file).flat_map(|u| std::iter::once(&u.graph.value).chain(u.graphs.iter().map(|(_, r)| &r.value)));
    let mut out: Vec<String> = named
        .filter_map(|r| match r {
            GraphRef::File(path) => Some(joined(dir, path)),
            GraphRef::Arg(_) => None,
        })
        .collect();
    out.extend(file.graph_args.iter().filter_map(|a| a.default.as_ref()).map(|d| joined(dir, &d.value)));
    out
}

/// Binds each of `file`'s graph arguments that `bound` lacks to its default, if it has one,
/// resolved against `dir`, the declaring file's folder.
pub(super) fn add_default_graph_args(file: &GraphFile, dir: &Path, bound: &mut BTreeMap<String, String>) {
    for a in &file.graph_args {
        if let (false, Some(default)) = (bound.contains_key(&a.name.value), &a.default) {
            bound.insert(a.name.value.clone(), joined(dir, &default.value));
        }
    }
}

/// Adds to `g` the parameters of its `params_from` files that it does not declare itself (the
/// first file declaring a name wins); returns what could not be included, labelled in `g`'s file
/// (the resolver moves them) or in the parameter file.
fn include_params(
    g: &mut GraphFile,
    dir: &Path,
    files: &BTreeMap<String, Result<String, String>>,
    read: &mut BTreeSet<String>,
) -> Vec<Diagnostic> {
    let mut diags = Vec::new();
    for from in g.params_from.clone() {
        let key = joined(dir, &from.value);
        read.insert(key.clone());
        let text = match files.get(&key) {
            Some(Ok(t)) => t,
            other => {
                let why = match other {
                    Some(Err(e)) => e.clone(),
                    _ => "not read".to_string(),
                };
                diags.push(
                    Diagnostic::error("E0015", format!("cannot read the parameter file `{}`: {why}", from.value))
                        .at(from.span.clone(), "named here")
                        .with_note(format!("resolved against this file's folder: {key}")),
                );
                continue;
            }
        };
        let source = SourceId::File(Arc::from(key.as_str()));
        let in_file = |mut d: Diagnostic| {
            for l in &mut d.labels {
                if l.source == SourceId::Graph {
                    l.source = source.clone();
                }
            }
            d.with_secondary(SourceId::Graph, from.span.clone(), "its parameters are included here")
        };
        let params = match parse_params(&SourceFile::new(key.clone(), text.as_str())) {
            Ok(p) => p.params,
            Err(errors) => {
                diags.extend(errors.into_iter().map(in_file));
                continue;
            }
        };
        let own_dir = folder_of(&key);
        let (_, _, invalid) = param_defaults(&params, &own_dir);
        diags.extend(invalid.into_iter().map(in_file));
        for mut p in params {
            if g.params.iter().any(|q| q.name.value == p.name.value) {
                continue;
            }
            // A path default is relative to the parameter file's folder, not the includer's.
            if p.ty == ParamType::Path
                && let Some(d) = &mut p.default
                && let RonValue::Str(raw) = &d.value
            {
                d.value = RonValue::Str(joined(&own_dir, raw));
            }
            g.params.push(p);
        }
    }
    diags
}

impl UsedFiles {
    pub(crate) fn load(top: &GraphFile, dirs: &PathDirs, files: &BTreeMap<String, Result<String, String>>) -> Self {
        let mut parsed = BTreeMap::new();
        let mut read = BTreeSet::new();
        let mut include_failures = BTreeMap::new();
        let mut top = top.clone();
        include_failures.insert(None, include_params(&mut top, &dirs.graph, files, &mut read));
        let mut work: Vec<String> = files_named(&top, &dirs.graph);
        while let Some(key) = work.pop() {
            if !read.insert(key.clone()) {
                continue;
            }
            let mut entry = match files.get(&key) {
                None => Err(UseFailure::NotRead),
                Some(Err(e)) => Err(UseFailure::Unreadable(e.clone())),
                Some(Ok(text)) => parse_graph(&SourceFile::new(key.clone(), text.as_str())).map_err(UseFailure::Invalid),
            };
            if let Ok(g) = &mut entry {
                let dir = folder_of(&key);
                include_failures.insert(Some(key.clone()), include_params(g, &dir, files, &mut read));
                work.extend(files_named(g, &dir));
            }
            parsed.insert(key, entry);
        }
        Self { top, parsed, include_failures, read }
    }
}
