//! Gives a parsed graph file its meaning: checks it against the node registry, applies `--set`
//! overrides, expands `foreach` blocks, wires references, and orders the nodes. Pure: the
//! contents of any file the graph names (a dataset's `splits.json`) are passed in.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use petgraph::algo::{tarjan_scc, toposort};
use petgraph::graph::{DiGraph, NodeIndex};

use crate::diag::{Diagnostic, SourceFile, SourceId, did_you_mean};
use crate::dsl::ast::literal;
use crate::dsl::{GraphFile, NodeDecl, Over, RonValue, Span, Spanned};
use crate::overrides::{Origins, graph_params};
pub use crate::paths::PathDirs;
use crate::paths::{PathOrigin, PathRule, resolve_path};
use crate::registry::Registry;
use crate::schema::{ArtifactType, NodeSchema};
use crate::value::{ParamType, Value};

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
}

impl ResolvedGraph {
    /// Nodes matching a user-given name: an exact id, or the last segments of ids (`nerf`
    /// matches `scenes/a/nerf` and `scenes/b/nerf`).
    pub fn matching(&self, pattern: &str) -> Vec<usize> {
        let exact: Vec<usize> = self.nodes.iter().enumerate().filter(|(_, n)| n.id == pattern).map(|(i, _)| i).collect();
        if !exact.is_empty() {
            return exact;
        }
        let suffix = format!("/{pattern}");
        self.nodes.iter().enumerate().filter(|(_, n)| n.id.ends_with(&suffix)).map(|(i, _)| i).collect()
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

/// Files a graph needs read before it can be resolved (dataset split lists), as paths relative
/// to nothing: they are already joined with the graph's folder.
pub fn required_files(file: &GraphFile, overrides: &[SourceFile], dirs: &PathDirs) -> Vec<String> {
    let base_dir = dirs.graph.as_path();
    let (params, _, _) = graph_params(file, overrides, dirs);
    let mut out = Vec::new();
    for f in &file.foreach {
        if let Over::Split { dataset, .. } = &f.over.value
            && let Ok(Value::Str(d)) = eval_expr(dataset, &params, &ParamType::Path, base_dir)
        {
            out.push(split_file(&d));
        }
    }
    out
}

fn split_file(dataset: &str) -> String {
    Path::new(dataset).join("splits.json").to_string_lossy().into_owned()
}

/// Resolves a parsed graph. `files` holds the text of every path [`required_files`] named, or
/// the reason it could not be read.
pub fn resolve(
    file: &GraphFile,
    overrides: &[SourceFile],
    dirs: &PathDirs,
    registry: &Registry,
    files: &BTreeMap<String, Result<String, String>>,
) -> Result<ResolvedGraph, Vec<Diagnostic>> {
    let (params, origins, mut diags) = graph_params(file, overrides, dirs);
    let mut r = Resolver { registry, base_dir: &dirs.graph, origins, diags: Vec::new(), nodes: Vec::new(), decls: Vec::new() };
    r.diags.append(&mut diags);

    // Top-level node ids, then foreach ids, must be unique.
    let scope_ids = file.nodes.iter().map(|n| &n.id).chain(file.foreach.iter().map(|f| &f.id));
    r.diags.extend(duplicate_ids(scope_ids, ""));

    let top: Vec<usize> = file.nodes.iter().map(|d| r.add_node(d, d.id.value.clone(), None, &params)).collect();
    let top_scope: HashMap<&str, usize> = file.nodes.iter().zip(&top).map(|(d, i)| (d.id.value.as_str(), *i)).collect();

    let mut instances: HashMap<&str, Vec<HashMap<&str, usize>>> = HashMap::new();
    // For each node inside a foreach: which foreach and which item's scope it resolves names in.
    let mut scope_of: HashMap<usize, (&str, usize)> = HashMap::new();
    for f in &file.foreach {
        r.diags.extend(duplicate_ids(f.nodes.iter().map(|d| &d.id), &format!(" in foreach `{}`", f.id.value)));
        let items = r.foreach_items(f, &params, files);
        let mut scopes = Vec::new();
        for (item_index, item) in items.iter().enumerate() {
            let group = format!("{}/{}", f.id.value, item);
            let mut scoped = params.clone();
            scoped.insert(f.var.value.clone(), Value::Str(item.clone()));
            let mut scope = HashMap::new();
            for d in &f.nodes {
                let idx = r.add_node(d, format!("{group}/{}", d.id.value), Some(group.clone()), &scoped);
                scope.insert(d.id.value.as_str(), idx);
                scope_of.insert(idx, (f.id.value.as_str(), item_index));
            }
            scopes.push(scope);
        }
        instances.insert(&f.id.value, scopes);
    }

    // Wire inputs now that every node exists.
    for idx in 0..r.nodes.len() {
        let decl = r.decls[idx];
        let local = scope_of.get(&idx).and_then(|(fid, item)| instances.get(fid).and_then(|s| s.get(*item)));
        r.wire(idx, decl, local, &top_scope, &instances);
    }

    // Graph outputs.
    let mut outputs = Vec::new();
    for o in &file.outputs {
        if let Some(refs) = r.reference(&o.reference, None, &top_scope, &instances, None) {
            outputs.push((o.name.value.clone(), refs.0));
        }
    }

    // Order, or name the cycles.
    let order = topological_order(&r.nodes, &r.decls).unwrap_or_else(|cycles| {
        r.diags.extend(cycles);
        Vec::new()
    });

    if r.diags.is_empty() {
        Ok(ResolvedGraph { name: file.name.value.clone(), nodes: r.nodes, order, outputs })
    } else {
        let mut unique: Vec<Diagnostic> = Vec::new();
        for d in r.diags {
            if !unique.contains(&d) {
                unique.push(d);
            }
        }
        Err(unique)
    }
}

/// An E0010 for every id declared again among `ids` (`within` says where: "" or " in foreach `f`").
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
fn topological_order(nodes: &[ResolvedNode], decls: &[&NodeDecl]) -> Result<Vec<usize>, Vec<Diagnostic>> {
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
            let span = decls[*m].id.span.clone();
            diag = if k == 0 {
                diag.at(span, "this node is on the cycle")
            } else {
                diag.with_secondary(SourceId::Graph, span, "and this one")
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

struct Resolver<'a> {
    registry: &'a Registry,
    base_dir: &'a Path,
    origins: Origins,
    diags: Vec<Diagnostic>,
    nodes: Vec<ResolvedNode>,
    decls: Vec<&'a NodeDecl>,
}

impl<'a> Resolver<'a> {
    fn schema(&self, kind: &str) -> Option<&'a NodeSchema> {
        self.registry.get(kind).map(|k| k.schema())
    }

    /// How a node's path parameter expression got its value.
    fn path_origin(&self, expr: &Spanned<RonValue>) -> Option<PathOrigin> {
        match &expr.value {
            RonValue::Tuple(Some(n), args) if n.value == "Param" => match args.first().map(|a| &a.value) {
                Some(RonValue::Str(name)) => self.origins.get(name).cloned(),
                _ => None,
            },
            RonValue::Tuple(Some(n), args) if n.value == "Fmt" => match args.first().map(|a| &a.value) {
                Some(RonValue::Str(t)) => Some(PathOrigin { raw: t.clone(), rule: PathRule::Template }),
                _ => None,
            },
            RonValue::Str(raw) => Some(PathOrigin::new(raw, PathRule::GraphDir)),
            _ => None,
        }
    }

    fn add_node(&mut self, d: &'a NodeDecl, id: String, group: Option<String>, params: &BTreeMap<String, Value>) -> usize {
        let mut values = BTreeMap::new();
        let mut path_origins = BTreeMap::new();
        match self.schema(&d.kind.value) {
            None => {
                let mut diag =
                    Diagnostic::error("E0003", format!("unknown node kind `{}`", d.kind.value)).at(d.kind.span.clone(), "no such kind");
                diag = match did_you_mean(&d.kind.value, self.registry.names()) {
                    Some(s) => diag.with_help(format!("did you mean `{s}`?")),
                    None => diag.with_help("`n2p nodes list` shows every kind"),
                };
                self.diags.push(diag);
            }
            Some(schema) => {
                for (name, expr) in &d.params {
                    let Some(spec) = schema.find_param(&name.value) else {
                        let mut diag = Diagnostic::error("E0004", format!("node kind `{}` has no parameter `{}`", schema.kind, name.value))
                            .at(name.span.clone(), "unknown parameter");
                        diag = match did_you_mean(&name.value, schema.params.iter().map(|p| p.name.as_str())) {
                            Some(s) => diag.with_help(format!("did you mean `{s}`?")),
                            None => diag.with_help(format!("`n2p nodes describe {}` lists its parameters", schema.kind)),
                        };
                        self.diags.push(diag);
                        continue;
                    };
                    match eval_expr(expr, params, &spec.ty, self.base_dir) {
                        Ok(v) => {
                            if spec.ty == ParamType::Path
                                && let Some(o) = self.path_origin(expr)
                            {
                                path_origins.insert(name.value.clone(), o);
                            }
                            values.insert(name.value.clone(), v);
                        }
                        Err(diag) => self.diags.push(diag),
                    }
                }
                for spec in &schema.params {
                    if values.contains_key(&spec.name) || d.params.iter().any(|(n, _)| n.value == spec.name) {
                        continue;
                    }
                    match &spec.default {
                        // A kind's default is used as it is: paths are resolved against a graph's
                        // folder only when a graph writes them, so an empty default path stays
                        // "none given" (`plugin`'s, when the plugin is named instead).
                        Some(v) => {
                            values.insert(spec.name.clone(), v.clone());
                        }
                        None => self.diags.push(
                            Diagnostic::error("E0004", format!("node `{}` is missing the required parameter `{}`", d.id.value, spec.name))
                                .at(d.id.span.clone(), format!("`{}` needs `{}` ({})", schema.kind, spec.name, spec.ty.name()))
                                .with_note(format!("`{}`: {}", spec.name, spec.doc)),
                        ),
                    }
                }
            }
        }
        self.nodes.push(ResolvedNode {
            id,
            kind: d.kind.value.clone(),
            params: values,
            inputs: BTreeMap::new(),
            group,
            decl_span: d.span.clone(),
            path_origins,
        });
        self.decls.push(d);
        self.nodes.len() - 1
    }

    fn foreach_items(
        &mut self,
        f: &crate::dsl::ForEachDecl,
        params: &BTreeMap<String, Value>,
        files: &BTreeMap<String, Result<String, String>>,
    ) -> Vec<String> {
        let items = match &f.over.value {
            Over::Items(items) => items
                .iter()
                .filter_map(|i| match eval_expr(i, params, &ParamType::Str, self.base_dir) {
                    Ok(Value::Str(s)) => Some(s),
                    Ok(_) => None,
                    Err(d) => {
                        self.diags.push(d);
                        None
                    }
                })
                .collect(),
            Over::Split { dataset, split } => {
                let dataset = match eval_expr(dataset, params, &ParamType::Path, self.base_dir) {
                    Ok(Value::Str(s)) => s,
                    Ok(_) => return Vec::new(),
                    Err(d) => {
                        self.diags.push(d);
                        return Vec::new();
                    }
                };
                let split_name = match eval_expr(split, params, &ParamType::Str, self.base_dir) {
                    Ok(Value::Str(s)) => s,
                    Ok(_) => return Vec::new(),
                    Err(d) => {
                        self.diags.push(d);
                        return Vec::new();
                    }
                };
                let path = split_file(&dataset);
                match files.get(&path) {
                    Some(Ok(text)) => match serde_json::from_str::<BTreeMap<String, Vec<String>>>(text) {
                        Ok(splits) => match splits.get(&split_name) {
                            Some(list) => list.clone(),
                            None => {
                                let names: Vec<&str> = splits.keys().map(String::as_str).collect();
                                self.diags.push(
                                    Diagnostic::error("E0013", format!("`{path}` has no split `{split_name}`"))
                                        .at(split.span.clone(), "no such split")
                                        .with_note(format!("its splits are: {}", names.join(", "))),
                                );
                                Vec::new()
                            }
                        },
                        Err(e) => {
                            self.diags.push(
                                Diagnostic::error("E0013", format!("`{path}` is not a split list: {e}"))
                                    .at(f.over.span.clone(), "reading this dataset")
                                    .with_help("splits.json maps split names to lists of scene names: {\"test\": [\"a\", \"b\"]}"),
                            );
                            Vec::new()
                        }
                    },
                    Some(Err(e)) => {
                        self.diags.push(
                            Diagnostic::error("E0013", format!("cannot read `{path}`: {e}"))
                                .at(f.over.span.clone(), "reading this dataset"),
                        );
                        Vec::new()
                    }
                    None => Vec::new(),
                }
            }
        };
        let mut unique: Vec<String> = Vec::new();
        for i in items {
            if unique.contains(&i) {
                self.diags.push(
                    Diagnostic::error("E0010", format!("foreach `{}` lists `{i}` twice", f.id.value))
                        .at(f.over.span.clone(), "in this list"),
                );
            } else if i.is_empty() || i.contains('/') {
                self.diags.push(
                    Diagnostic::error("E0013", format!("foreach item `{i}` must be a non-empty name without `/`"))
                        .at(f.over.span.clone(), "in this list"),
                );
            } else {
                unique.push(i);
            }
        }
        unique
    }

    /// Resolves `"node.port"` (or `"foreach.node.port"` from outside a foreach, which yields every
    /// instance). Returns the references and the artifact type they carry.
    fn reference(
        &mut self,
        r: &Spanned<String>,
        local: Option<&HashMap<&str, usize>>,
        top: &HashMap<&str, usize>,
        instances: &HashMap<&str, Vec<HashMap<&str, usize>>>,
        expected: Option<(&ArtifactType, &str)>,
    ) -> Option<(Vec<OutRef>, bool)> {
        let parts: Vec<&str> = r.value.split('.').collect();
        let bad = |this: &mut Self, msg: String, label: &str, help: Option<String>| {
            let mut d = Diagnostic::error("E0007", msg).at(r.span.clone(), label);
            if let Some(h) = help {
                d = d.with_help(h);
            }
            this.diags.push(d);
            None
        };
        let (targets, port, many): (Vec<usize>, &str, bool) = match parts.as_slice() {
            [node, port] => {
                let found = local.and_then(|l| l.get(node)).or_else(|| top.get(node)).copied();
                match found {
                    Some(i) => (vec![i], port, false),
                    None if instances.contains_key(node) => {
                        return bad(
                            self,
                            format!("`{node}` is a foreach, not a node"),
                            "foreach",
                            Some(format!("name a node inside it: `{node}.<node>.{port}`")),
                        );
                    }
                    None => {
                        let mut names: Vec<&str> = top.keys().copied().collect();
                        if let Some(l) = local {
                            names.extend(l.keys().copied());
                        }
                        let help = did_you_mean(node, names).map(|s| format!("did you mean `{s}`?"));
                        return bad(self, format!("no node `{node}`"), "unknown node", help);
                    }
                }
            }
            [fid, node, port] if instances.contains_key(fid) => {
                let scopes = &instances[fid];
                let mut targets = Vec::new();
                for s in scopes {
                    match s.get(node) {
                        Some(i) => targets.push(*i),
                        None => {
                            return bad(self, format!("foreach `{fid}` has no node `{node}`"), "unknown node", None);
                        }
                    }
                }
                if scopes.is_empty() {
                    return Some((Vec::new(), true));
                }
                (targets, port, true)
            }
            _ => {
                return bad(
                    self,
                    format!("`{}` is not a reference", r.value),
                    "expected `node.output`",
                    Some("write `\"node_id.output_port\"`".into()),
                );
            }
        };
        let first = &self.nodes[targets[0]];
        let schema = self.schema(&first.kind)?;
        let Some(out) = schema.find_output(port) else {
            let help =
                did_you_mean(port, schema.outputs.iter().map(|o| o.name.as_str())).map(|s| format!("did you mean `{s}`?")).or_else(|| {
                    Some(format!(
                        "`{}` has the outputs: {}",
                        schema.kind,
                        schema.outputs.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", ")
                    ))
                });
            return bad(self, format!("node kind `{}` has no output `{port}`", schema.kind), "unknown output", help);
        };
        if let Some((ty, port_name)) = expected
            && &out.ty != ty
        {
            return bad(
                self,
                format!("input `{port_name}` takes `{ty}`, but `{}` is `{}`", r.value, out.ty),
                &format!("this is `{}`", out.ty),
                None,
            );
        }
        Some((targets.into_iter().map(|node| OutRef { node, port: port.to_string() }).collect(), many))
    }

    fn wire(
        &mut self,
        idx: usize,
        d: &'a NodeDecl,
        local: Option<&HashMap<&str, usize>>,
        top: &HashMap<&str, usize>,
        instances: &HashMap<&str, Vec<HashMap<&str, usize>>>,
    ) {
        let Some(schema) = self.schema(&d.kind.value) else {
            return;
        };
        let mut inputs = BTreeMap::new();
        for (port, refs) in &d.inputs {
            let Some(spec) = schema.find_input(&port.value) else {
                let mut diag = Diagnostic::error("E0008", format!("node kind `{}` has no input `{}`", schema.kind, port.value))
                    .at(port.span.clone(), "unknown input");
                if let Some(s) = did_you_mean(&port.value, schema.inputs.iter().map(|p| p.name.as_str())) {
                    diag = diag.with_help(format!("did you mean `{s}`?"));
                }
                self.diags.push(diag);
                continue;
            };
            let mut wired = Vec::new();
            for r in refs {
                if let Some((mut targets, many)) = self.reference(r, local, top, instances, Some((&spec.ty, &spec.name))) {
                    if many && !spec.many {
                        self.diags.push(
                            Diagnostic::error(
                                "E0009",
                                format!("input `{}` takes one artifact, but `{}` names one per foreach item", spec.name, r.value),
                            )
                            .at(r.span.clone(), "many artifacts"),
                        );
                    }
                    wired.append(&mut targets);
                }
            }
            if !spec.many && refs.len() > 1 {
                self.diags.push(
                    Diagnostic::error("E0009", format!("input `{}` takes one artifact, but {} are wired", spec.name, refs.len()))
                        .at(port.span.clone(), "too many"),
                );
            }
            inputs.insert(spec.name.clone(), wired);
        }
        for spec in &schema.inputs {
            if !spec.optional && !inputs.contains_key(&spec.name) {
                self.diags.push(
                    Diagnostic::error("E0008", format!("node `{}` is missing its input `{}`", d.id.value, spec.name))
                        .at(d.id.span.clone(), format!("`{}` needs `{}` ({})", schema.kind, spec.name, spec.ty)),
                );
            }
        }
        self.nodes[idx].inputs = inputs;
    }
}
