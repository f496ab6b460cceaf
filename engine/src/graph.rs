//! Gives a parsed graph file its meaning: checks it against the node registry, applies `--set`
//! overrides, inlines the graph files it uses, expands `foreach` blocks, wires references, and
//! orders the nodes. Pure: the contents of any file the graph names (a used graph, a dataset's
//! `splits.json`) are passed in.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use petgraph::algo::{tarjan_scc, toposort};
use petgraph::graph::{DiGraph, NodeIndex};

use crate::diag::{Diagnostic, SourceFile, SourceId, did_you_mean};
use crate::dsl::ast::literal;
use crate::dsl::{GraphFile, RonValue, Span, Spanned};
pub use crate::paths::PathDirs;
use crate::paths::{PathOrigin, resolve_path};
use crate::registry::Registry;
use crate::value::{ParamType, Value};

mod binding;
mod files;
mod resolver;
mod wiring;

/// A reference to one output of one node of the resolved graph.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct OutRef {
    pub node: usize,
    pub port: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedNode {
    /// Unique id: `nerf` at top level, `scenes/chair_01/nerf` inside a foreach.
    pub id: String,
    pub kind: String,
    pub params: BTreeMap<String, Value>,
    pub inputs: BTreeMap<String, Vec<OutRef>>,
    /// The foreach instance (`scenes/chair_01`) the node belongs to; failures stay inside it.
    pub group: Option<String>,
    pub decl_span: Span,
    /// Where each path parameter's value came from (for saying why a path does not exist).
    pub path_origins: BTreeMap<String, PathOrigin>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedGraph {
    pub name: String,
    pub nodes: Vec<ResolvedNode>,
    /// Node indices in a topological order.
    pub order: Vec<usize>,
    pub outputs: Vec<(String, Vec<OutRef>)>,
    /// The parameters `--set name=..` reaches: the graph's own and those of the graphs it uses
    /// that take the caller's value by name, with the values this resolution gave them.
    pub params: Vec<ParamInfo>,
    /// The graph arguments of the graph and of the graphs it uses, with the files bound to them.
    pub graph_args: Vec<GraphArgInfo>,
}

/// A graph argument as this resolution bound it, for `n2p graph params`.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphArgInfo {
    /// Use ids from the graph run, then the argument's name (`batch.recon`).
    pub path: String,
    /// The graph file bound to it.
    pub file: String,
    pub doc: String,
    /// The file that declares it (empty: the graph run).
    pub declared_in: String,
}

/// One parameter one can `--set`, for `n2p graph params`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamInfo {
    pub name: String,
    pub ty: String,
    pub value: Value,
    pub doc: String,
    /// The file that declares it (a graph, or a `params_from` file through it).
    pub declared_in: String,
}

impl ResolvedGraph {
    /// Nodes matching a user-given name: an exact id, else the last segments of ids (`nerf`
    /// matches `scenes/a/nerf` and `scenes/b/nerf`), else every node inlined from a used graph
    /// the name ends at (`materials` matches `photos/materials/density` and its siblings).
    pub fn matching(&self, pattern: &str) -> Vec<usize> {
        let find = |keep: &dyn Fn(&str) -> bool| -> Vec<usize> {
            self.nodes.iter().enumerate().filter(|(_, n)| keep(&n.id)).map(|(i, _)| i).collect()
        };
        let exact = find(&|id| id == pattern);
        if !exact.is_empty() {
            return exact;
        }
        let suffix = format!("/{pattern}");
        let by_suffix = find(&|id| id.ends_with(&suffix));
        if !by_suffix.is_empty() {
            return by_suffix;
        }
        let (prefix, inner) = (format!("{pattern}/"), format!("/{pattern}/"));
        find(&|id| id.starts_with(&prefix) || id.contains(&inner))
    }

    /// Direct dependents of every node.
    pub fn dependents(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.nodes.len()];
        for (i, n) in self.nodes.iter().enumerate() {
            for r in n.inputs.values().flatten() {
                if !out[r.node].contains(&i) {
                    out[r.node].push(i);
                }
            }
        }
        out
    }
}

/// Every file resolving the graph reads (the graph files it uses, dataset split lists), as
/// absolute paths, given the files read so far: the planner reads them and asks again until the
/// list holds nothing it has not read.
pub fn required_files(
    file: &GraphFile,
    overrides: &[SourceFile],
    dirs: &PathDirs,
    registry: &Registry,
    files: &BTreeMap<String, Result<String, String>>,
) -> Vec<String> {
    let used = files::UsedFiles::load(file, dirs, files);
    let mut r = resolver::Resolver::new(registry, dirs, overrides, files, &used);
    r.build(&used.top);
    let mut wanted: Vec<String> = used.read.iter().cloned().collect();
    wanted.extend(r.looked_up.iter().cloned());
    wanted.sort();
    wanted.dedup();
    wanted
}

fn split_file(dataset: &str) -> String {
    Path::new(dataset).join("splits.json").to_string_lossy().into_owned()
}

/// Resolves a parsed graph: the graphs it uses inlined (their nodes' ids prefixed by the use's
/// id), `foreach` blocks expanded, references wired, nodes ordered. `files` holds the text of
/// every path [`required_files`] named, or the reason it could not be read.
pub fn resolve(
    file: &GraphFile,
    overrides: &[SourceFile],
    dirs: &PathDirs,
    registry: &Registry,
    files: &BTreeMap<String, Result<String, String>>,
) -> Result<ResolvedGraph, Vec<Diagnostic>> {
    let used = files::UsedFiles::load(file, dirs, files);
    let mut r = resolver::Resolver::new(registry, dirs, overrides, files, &used);
    let file = &used.top;
    r.build(file);
    r.wire_all();
    let outputs = r.graph_outputs(file);
    let (nodes, params, graph_args, mut diags) = r.finish(file);
    let sites: Vec<(SourceId, Span)> = nodes.iter().map(|(_, site)| site.clone()).collect();
    let nodes: Vec<ResolvedNode> = nodes.into_iter().map(|(n, _)| n).collect();
    // Order, or name the cycles.
    let order = topological_order(&nodes, &sites).unwrap_or_else(|cycles| {
        diags.extend(cycles);
        Vec::new()
    });
    if diags.is_empty() {
        Ok(ResolvedGraph { name: file.name.value.clone(), nodes, order, outputs, params, graph_args })
    } else {
        let mut unique: Vec<Diagnostic> = Vec::new();
        for d in diags {
            if !unique.contains(&d) {
                unique.push(d);
            }
        }
        Err(unique)
    }
}

/// An E0010 for every id declared again among `ids` (`within` says where: "" or " in foreach `f`").
/// Labels point into the graph file; the resolver moves them into a used file.
fn duplicate_ids<'a>(ids: impl Iterator<Item = &'a Spanned<String>>, within: &str) -> Vec<Diagnostic> {
    let mut seen: HashMap<&str, &Span> = HashMap::new();
    let mut diags = Vec::new();
    for id in ids {
        if let Some(first) = seen.get(id.value.as_str()) {
            diags.push(
                Diagnostic::error("E0010", format!("duplicate id `{}`{within}", id.value))
                    .at(id.span.clone(), "declared again here")
                    .with_secondary(SourceId::Graph, (*first).clone(), "first declared here"),
            );
        } else {
            seen.insert(&id.value, &id.span);
        }
    }
    diags
}

/// The nodes in an order where every producer comes before its consumers, or an E0011 naming
/// the nodes of each cycle.
fn topological_order(nodes: &[ResolvedNode], ids: &[(SourceId, Span)]) -> Result<Vec<usize>, Vec<Diagnostic>> {
    let mut g: DiGraph<usize, ()> = DiGraph::new();
    let ix: Vec<NodeIndex> = (0..nodes.len()).map(|i| g.add_node(i)).collect();
    for (i, n) in nodes.iter().enumerate() {
        for rf in n.inputs.values().flatten() {
            g.update_edge(ix[rf.node], ix[i], ());
        }
    }
    if let Ok(order) = toposort(&g, None) {
        return Ok(order.into_iter().map(|n| g[n]).collect());
    }
    let mut diags = Vec::new();
    for scc in tarjan_scc(&g) {
        let self_loop = scc.len() == 1 && g.contains_edge(scc[0], scc[0]);
        if scc.len() < 2 && !self_loop {
            continue;
        }
        let mut members: Vec<usize> = scc.iter().map(|n| g[*n]).collect();
        members.sort_unstable();
        let names: Vec<&str> = members.iter().map(|m| nodes[*m].id.as_str()).collect();
        let mut diag = Diagnostic::error("E0011", format!("the graph has a cycle through {}", names.join(", ")))
            .with_help("a graph must be acyclic: remove one of the inputs on the cycle");
        for (k, m) in members.iter().enumerate() {
            let (source, span) = ids[*m].clone();
            diag = if k == 0 {
                diag.with_primary(source, span, "this node is on the cycle")
            } else {
                diag.with_secondary(source, span, "and this one")
            };
        }
        diags.push(diag);
    }
    Err(diags)
}

/// Evaluates a parameter expression: a literal, `Param("name")`, or `Fmt("{a}/{b}")`.
fn eval_expr(v: &Spanned<RonValue>, params: &BTreeMap<String, Value>, ty: &ParamType, base_dir: &Path) -> Result<Value, Diagnostic> {
    let value = match &v.value {
        RonValue::Tuple(Some(n), args) if n.value == "Param" => {
            let Some(RonValue::Str(name)) = args.first().map(|a| &a.value) else {
                return Err(Diagnostic::error("E0006", "`Param` takes the parameter's name as a string")
                    .at(v.span.clone(), "expected `Param(\"name\")`"));
            };
            match params.get(name) {
                // Graph parameters of type Path are already resolved.
                Some(p) => return ty.coerce(p).map_err(|e| type_error(v, ty, &e)),
                None => {
                    let mut diag = Diagnostic::error("E0006", format!("unknown graph parameter `{name}`"))
                        .at(v.span.clone(), "not declared in `params`");
                    if let Some(s) = did_you_mean(name, params.keys().map(String::as_str)) {
                        diag = diag.with_help(format!("did you mean `{s}`?"));
                    }
                    return Err(diag);
                }
            }
        }
        RonValue::Tuple(Some(n), args) if n.value == "Fmt" => {
            let Some(RonValue::Str(template)) = args.first().map(|a| &a.value) else {
                return Err(Diagnostic::error("E0006", "`Fmt` takes a template string").at(v.span.clone(), "expected `Fmt(\"{a}/{b}\")`"));
            };
            Value::Str(format_template(template, params).map_err(|name| {
                let mut diag =
                    Diagnostic::error("E0006", format!("`Fmt` names unknown parameter `{name}`")).at(v.span.clone(), "in this template");
                if let Some(s) = did_you_mean(&name, params.keys().map(String::as_str)) {
                    diag = diag.with_help(format!("did you mean `{s}`?"));
                }
                diag
            })?)
        }
        other => literal(other).ok_or_else(|| {
            Diagnostic::error("E0005", format!("expected {}, found {}", ty.name(), other.describe()))
                .at(v.span.clone(), "not a value")
                .with_help("a parameter is a literal, `Param(\"name\")` or `Fmt(\"{name}/..\")`")
        })?,
    };
    let coerced = ty.coerce(&value).map_err(|e| type_error(v, ty, &e))?;
    Ok(resolve_path(coerced, ty, base_dir))
}

fn type_error(v: &Spanned<RonValue>, ty: &ParamType, e: &str) -> Diagnostic {
    Diagnostic::error("E0005", format!("invalid parameter value: {e}")).at(v.span.clone(), format!("expected {}", ty.name()))
}

fn format_template(template: &str, params: &BTreeMap<String, Value>) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        let Some(close) = after.find('}') else {
            out.push_str(&rest[open..]);
            return Ok(out);
        };
        let name = &after[..close];
        match params.get(name) {
            Some(Value::Str(s)) => out.push_str(s),
            Some(v) => out.push_str(&v.to_string()),
            None => return Err(name.to_string()),
        }
        rest = &after[close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}
