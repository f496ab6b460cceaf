//! The resolver's scopes: one per graph file in use (the graph run, and each `Use` of another
//! file, inlined under the use's id) and one per foreach item. A scope holds the parameter values
//! its nodes can name, what it passes by name to the graphs it uses, and the names its
//! references can reach; diagnostics made in it are moved into its file, with a label at each
//! use that led there.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;

use super::files::UsedFiles;
use super::{GraphArgInfo, ParamInfo, ResolvedNode, duplicate_ids, eval_expr, split_file};
use crate::diag::{Diagnostic, SourceFile, SourceId, did_you_mean};
use crate::dsl::{ForEachDecl, GraphFile, NodeDecl, Over, RonValue, Span, Spanned, UseDecl};
use crate::overrides::{Origins, Overrides, defaults};
use crate::paths::{PathDirs, PathOrigin, PathRule};
use crate::registry::Registry;
use crate::schema::NodeSchema;
use crate::value::{ParamType, Value};

/// How deep graph files may use one another; deeper is taken for a cycle the path spelling hid.
pub(super) const MAX_USE_DEPTH: usize = 32;

/// What a name in a scope stands for.
#[derive(Debug, Clone, Copy)]
pub(super) enum Entry {
    Node(usize),
    /// A used graph: its scope.
    Use(usize),
}

/// What a resolution ends with: each node with where it is declared (its id's span in its file),
/// the parameters `--set name=..` reaches, the graph arguments bound, and every diagnostic.
pub(super) type Finished = (Vec<(ResolvedNode, (SourceId, Span))>, Vec<ParamInfo>, Vec<GraphArgInfo>, Vec<Diagnostic>);

/// The use that made a graph scope, for its inputs: the caller's scope and the `Use`.
pub(super) struct UseSite<'a> {
    pub(super) caller: usize,
    pub(super) decl: &'a UseDecl,
}

pub(super) struct Scope<'a> {
    pub(super) file: &'a GraphFile,
    pub(super) source: SourceId,
    pub(super) base_dir: PathBuf,
    /// Prefix of the ids of nodes made here: "", "materials/", "each/chair/".
    pub(super) prefix: String,
    pub(super) group: Option<String>,
    /// The parameters nodes here can name (`Param`, `Fmt`).
    pub(super) values: BTreeMap<String, Value>,
    pub(super) origins: Origins,
    /// What graphs used from here take by name: everything the caller passed, then `values`.
    pub(super) passed: BTreeMap<String, Value>,
    pub(super) passed_origins: Origins,
    pub(super) names: HashMap<&'a str, Entry>,
    /// The enclosing scope of a foreach item, whose names it also sees.
    pub(super) parent: Option<usize>,
    pub(super) foreach: HashMap<&'a str, Vec<usize>>,
    pub(super) used_as: Option<UseSite<'a>>,
    /// Use ids from the graph run to here (foreach ids left out), as `--set` paths spell them.
    pub(super) chain: Vec<String>,
    /// Labels for each use that led here, innermost first.
    pub(super) sites: Vec<(SourceId, Span, String)>,
    /// The files from the graph run to here, to refuse a file that uses itself.
    pub(super) stack: Vec<String>,
    /// The file's graph arguments, bound: by name, the graph file (its resolved path). An
    /// argument with neither a binding nor a default is absent.
    pub(super) graph_args: BTreeMap<String, String>,
}

pub(crate) struct Resolver<'a> {
    pub(super) registry: &'a Registry,
    pub(super) dirs: &'a PathDirs,
    pub(super) overrides: Overrides,
    pub(super) files: &'a BTreeMap<String, Result<String, String>>,
    pub(super) used: &'a UsedFiles,
    pub(super) diags: Vec<Diagnostic>,
    pub(super) nodes: Vec<ResolvedNode>,
    /// Per node: its declaration and the scope it was made in.
    pub(super) decls: Vec<(&'a NodeDecl, usize)>,
    pub(super) scopes: Vec<Scope<'a>>,
    /// Data files (split lists) asked for, read or not.
    pub(crate) looked_up: BTreeSet<String>,
    /// Every parameter one can `--set`, as it is spelt, for suggestions.
    pub(super) settable: BTreeSet<String>,
    /// The parameters `--set name=..` reaches, by name: the first declaration of each.
    pub(super) flat: BTreeMap<String, ParamInfo>,
    /// Every graph argument bound, by its path (a use inside a foreach is listed once).
    pub(super) bound_args: BTreeMap<String, GraphArgInfo>,
}

impl<'a> Resolver<'a> {
    pub(crate) fn new(
        registry: &'a Registry,
        dirs: &'a PathDirs,
        overrides: &[SourceFile],
        files: &'a BTreeMap<String, Result<String, String>>,
        used: &'a UsedFiles,
    ) -> Self {
        let (overrides, diags) = Overrides::parse(overrides);
        Self {
            registry,
            dirs,
            overrides,
            files,
            used,
            diags,
            nodes: Vec::new(),
            decls: Vec::new(),
            scopes: Vec::new(),
            looked_up: BTreeSet::new(),
            settable: BTreeSet::new(),
            flat: BTreeMap::new(),
            bound_args: BTreeMap::new(),
        }
    }

    pub(super) fn schema(&self, kind: &str) -> Option<&'a NodeSchema> {
        self.registry.get(kind).map(|k| k.schema())
    }

    /// Records a diagnostic made in `scope`: labels into the graph file move into the scope's
    /// file, and each use that led there gets a label.
    pub(super) fn report(&mut self, scope: usize, mut d: Diagnostic) {
        let s = &self.scopes[scope];
        if s.source != SourceId::Graph {
            for l in &mut d.labels {
                if l.source == SourceId::Graph {
                    l.source = s.source.clone();
                }
            }
        }
        for (source, span, message) in &s.sites {
            d = d.with_secondary(source.clone(), span.clone(), message.clone());
        }
        self.diags.push(d);
    }

    /// Builds the scope of the graph run and, through it, every scope below.
    pub(crate) fn build(&mut self, file: &'a GraphFile) {
        let (mut values, mut origins, diags) = defaults(file, &self.dirs.graph);
        self.diags.extend(diags);
        for p in &file.params {
            self.settable.insert(p.name.value.clone());
            match self.overrides.take(&[], &p.name.value, &p.ty, &self.dirs.cwd) {
                Some(Ok((v, origin))) => {
                    values.insert(p.name.value.clone(), v);
                    if let Some(o) = origin {
                        origins.insert(p.name.value.clone(), o);
                    }
                }
                Some(Err(d)) => self.diags.push(d),
                None => {}
            }
            if let Some(v) = values.get(&p.name.value) {
                let info = ParamInfo {
                    name: p.name.value.clone(),
                    ty: p.ty.name(),
                    value: v.clone(),
                    doc: p.doc.clone(),
                    declared_in: String::new(),
                };
                self.flat.entry(p.name.value.clone()).or_insert(info);
            }
        }
        if let Some(first) = file.inputs.first() {
            let names: Vec<&str> = file.inputs.iter().map(|i| i.name.value.as_str()).collect();
            self.diags.push(
                Diagnostic::error(
                    "E0015",
                    format!("graph `{}` takes inputs ({}): it is used by other graphs, not run alone", file.name.value, names.join(", ")),
                )
                .at(first.name.span.clone(), "an input")
                .with_help(
                    "run a graph that uses it: `Use(id: .., graph: \"..\", inputs: { .. })` (docs/dsl.md, \"Graphs that use graphs\")",
                ),
            );
        }
        let mut scope = Scope {
            file,
            source: SourceId::Graph,
            base_dir: self.dirs.graph.clone(),
            prefix: String::new(),
            group: None,
            passed: values.clone(),
            passed_origins: origins.clone(),
            values,
            origins,
            names: HashMap::new(),
            parent: None,
            foreach: HashMap::new(),
            used_as: None,
            chain: Vec::new(),
            sites: Vec::new(),
            stack: Vec::new(),
            graph_args: BTreeMap::new(),
        };
        super::files::add_default_graph_args(file, &self.dirs.graph, &mut scope.graph_args);
        self.record_graph_args(&scope, String::new());
        self.fill(scope);
    }

    /// Lists a graph scope's bound arguments for `n2p graph params`.
    pub(super) fn record_graph_args(&mut self, scope: &Scope<'a>, declared_in: String) {
        for a in &scope.file.graph_args {
            let Some(file) = scope.graph_args.get(&a.name.value) else {
                continue;
            };
            let path = scope.chain.iter().chain(std::iter::once(&a.name.value)).cloned().collect::<Vec<_>>().join(".");
            let info = GraphArgInfo { path: path.clone(), file: file.clone(), doc: a.doc.clone(), declared_in: declared_in.clone() };
            self.bound_args.entry(path).or_insert(info);
        }
    }

    /// Adds a graph scope and everything declared in its file.
    pub(super) fn fill(&mut self, scope: Scope<'a>) -> usize {
        let file = scope.file;
        let s = self.scopes.len();
        let key = match &scope.source {
            SourceId::File(k) => Some(k.to_string()),
            _ => None,
        };
        self.scopes.push(scope);
        for d in self.used.include_failures.get(&key).cloned().unwrap_or_default() {
            self.report(s, d);
        }
        let scope_ids = file.nodes.iter().map(|n| &n.id).chain(file.uses.iter().map(|u| &u.id)).chain(file.foreach.iter().map(|f| &f.id));
        for d in duplicate_ids(scope_ids, "") {
            self.report(s, d);
        }
        self.check_reserved(s, file.nodes.iter().map(|n| &n.id).chain(file.uses.iter().map(|u| &u.id)));
        self.declare(s, &file.nodes, &file.uses);
        for f in &file.foreach {
            self.foreach_block(s, f);
        }
        s
    }

    /// `inputs` names a graph's inputs, so no node or use may take it.
    fn check_reserved<'b>(&mut self, s: usize, ids: impl Iterator<Item = &'b Spanned<String>>) {
        for id in ids.filter(|id| id.value == "inputs") {
            let d = Diagnostic::error("E0010", "`inputs` cannot be a node id")
                .at(id.span.clone(), "reserved")
                .with_note("references `\"inputs.<name>\"` name the inputs of a graph used by another");
            self.report(s, d);
        }
    }

    /// The nodes and uses of one scope, made and named there.
    fn declare(&mut self, s: usize, nodes: &'a [NodeDecl], uses: &'a [UseDecl]) {
        for d in nodes {
            let idx = self.add_node(d, s);
            self.scopes[s].names.insert(d.id.value.as_str(), Entry::Node(idx));
        }
        for u in uses {
            if let Some(sub) = self.use_scope(u, s) {
                self.scopes[s].names.insert(u.id.value.as_str(), Entry::Use(sub));
            }
        }
    }

    fn foreach_block(&mut self, s: usize, f: &'a ForEachDecl) {
        let within = format!(" in foreach `{}`", f.id.value);
        for d in duplicate_ids(f.nodes.iter().map(|d| &d.id).chain(f.uses.iter().map(|u| &u.id)), &within) {
            self.report(s, d);
        }
        self.check_reserved(s, f.nodes.iter().map(|n| &n.id).chain(f.uses.iter().map(|u| &u.id)));
        let items = self.foreach_items(f, s);
        let mut scopes = Vec::new();
        for item in items {
            let outer = &self.scopes[s];
            let group = format!("{}{}/{}", outer.prefix, f.id.value, item);
            let mut values = outer.values.clone();
            values.insert(f.var.value.clone(), Value::Str(item.clone()));
            let mut passed = outer.passed.clone();
            passed.insert(f.var.value.clone(), Value::Str(item.clone()));
            let scope = Scope {
                file: outer.file,
                source: outer.source.clone(),
                base_dir: outer.base_dir.clone(),
                prefix: format!("{group}/"),
                group: Some(group),
                values,
                origins: outer.origins.clone(),
                passed,
                passed_origins: outer.passed_origins.clone(),
                names: HashMap::new(),
                parent: Some(s),
                foreach: HashMap::new(),
                used_as: None,
                chain: outer.chain.clone(),
                sites: outer.sites.clone(),
                stack: outer.stack.clone(),
                graph_args: outer.graph_args.clone(),
            };
            let item_scope = self.scopes.len();
            self.scopes.push(scope);
            self.declare(item_scope, &f.nodes, &f.uses);
            scopes.push(item_scope);
        }
        self.scopes[s].foreach.insert(f.id.value.as_str(), scopes);
    }

    /// How a node's path parameter expression got its value.
    pub(super) fn path_origin(&self, s: usize, expr: &Spanned<RonValue>) -> Option<PathOrigin> {
        match &expr.value {
            RonValue::Tuple(Some(n), args) if n.value == "Param" => match args.first().map(|a| &a.value) {
                Some(RonValue::Str(name)) => self.scopes[s].origins.get(name).cloned(),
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

    fn add_node(&mut self, d: &'a NodeDecl, s: usize) -> usize {
        let mut values = BTreeMap::new();
        let mut path_origins = BTreeMap::new();
        match self.schema(&d.kind.value) {
            None => {
                let mut diag =
                    Diagnostic::error("E0003", format!("unknown node kind `{}`", d.kind.value)).at(d.kind.span.clone(), "no such kind");
                diag = match did_you_mean(&d.kind.value, self.registry.names()) {
                    Some(x) => diag.with_help(format!("did you mean `{x}`?")),
                    None => diag.with_help("`n2p nodes list` shows every kind"),
                };
                self.report(s, diag);
            }
            Some(schema) => {
                for (name, expr) in &d.params {
                    let Some(spec) = schema.find_param(&name.value) else {
                        let mut diag = Diagnostic::error("E0004", format!("node kind `{}` has no parameter `{}`", schema.kind, name.value))
                            .at(name.span.clone(), "unknown parameter");
                        diag = match did_you_mean(&name.value, schema.params.iter().map(|p| p.name.as_str())) {
                            Some(x) => diag.with_help(format!("did you mean `{x}`?")),
                            None => diag.with_help(format!("`n2p nodes describe {}` lists its parameters", schema.kind)),
                        };
                        self.report(s, diag);
                        continue;
                    };
                    match eval_expr(expr, &self.scopes[s].values, &spec.ty, &self.scopes[s].base_dir) {
                        Ok(v) => {
                            if spec.ty == ParamType::Path
                                && let Some(o) = self.path_origin(s, expr)
                            {
                                path_origins.insert(name.value.clone(), o);
                            }
                            values.insert(name.value.clone(), v);
                        }
                        Err(diag) => self.report(s, diag),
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
                        None => {
                            let diag = Diagnostic::error(
                                "E0004",
                                format!("node `{}` is missing the required parameter `{}`", d.id.value, spec.name),
                            )
                            .at(d.id.span.clone(), format!("`{}` needs `{}` ({})", schema.kind, spec.name, spec.ty.name()))
                            .with_note(format!("`{}`: {}", spec.name, spec.doc));
                            self.report(s, diag);
                        }
                    }
                }
            }
        }
        let scope = &self.scopes[s];
        self.nodes.push(ResolvedNode {
            id: format!("{}{}", scope.prefix, d.id.value),
            kind: d.kind.value.clone(),
            params: values,
            inputs: BTreeMap::new(),
            group: scope.group.clone(),
            decl_span: d.span.clone(),
            path_origins,
        });
        self.decls.push((d, s));
        self.nodes.len() - 1
    }

    fn foreach_items(&mut self, f: &ForEachDecl, s: usize) -> Vec<String> {
        let (values, base_dir) = (&self.scopes[s].values, self.scopes[s].base_dir.clone());
        let items = match &f.over.value {
            Over::Items(items) => {
                let mut out = Vec::new();
                let evaluated: Vec<_> = items.iter().map(|i| eval_expr(i, values, &ParamType::Str, &base_dir)).collect();
                for e in evaluated {
                    match e {
                        Ok(Value::Str(x)) => out.push(x),
                        Ok(_) => {}
                        Err(d) => self.report(s, d),
                    }
                }
                out
            }
            Over::Split { dataset, split } => self.split_items(f, s, dataset, split),
        };
        let mut unique: Vec<String> = Vec::new();
        for i in items {
            let problem = if unique.contains(&i) {
                Some(Diagnostic::error("E0010", format!("foreach `{}` lists `{i}` twice", f.id.value)))
            } else if i.is_empty() || i.contains('/') {
                Some(Diagnostic::error("E0013", format!("foreach item `{i}` must be a non-empty name without `/`")))
            } else {
                None
            };
            match problem {
                Some(d) => self.report(s, d.at(f.over.span.clone(), "in this list")),
                None => unique.push(i),
            }
        }
        unique
    }

    fn split_items(&mut self, f: &ForEachDecl, s: usize, dataset: &Spanned<RonValue>, split: &Spanned<RonValue>) -> Vec<String> {
        let (values, base_dir) = (&self.scopes[s].values, &self.scopes[s].base_dir);
        let evaluated = (eval_expr(dataset, values, &ParamType::Path, base_dir), eval_expr(split, values, &ParamType::Str, base_dir));
        let (dataset, split_name) = match evaluated {
            (Ok(Value::Str(d)), Ok(Value::Str(x))) => (d, x),
            (a, b) => {
                for d in [a.err(), b.err()].into_iter().flatten() {
                    self.report(s, d);
                }
                return Vec::new();
            }
        };
        let path = split_file(&dataset);
        self.looked_up.insert(path.clone());
        let problem = match self.files.get(&path) {
            Some(Ok(text)) => match serde_json::from_str::<BTreeMap<String, Vec<String>>>(text) {
                Ok(splits) => match splits.get(&split_name) {
                    Some(list) => return list.clone(),
                    None => {
                        let names: Vec<&str> = splits.keys().map(String::as_str).collect();
                        Diagnostic::error("E0013", format!("`{path}` has no split `{split_name}`"))
                            .at(split.span.clone(), "no such split")
                            .with_note(format!("its splits are: {}", names.join(", ")))
                    }
                },
                Err(e) => Diagnostic::error("E0013", format!("`{path}` is not a split list: {e}"))
                    .at(f.over.span.clone(), "reading this dataset")
                    .with_help("splits.json maps split names to lists of scene names: {\"test\": [\"a\", \"b\"]}"),
            },
            Some(Err(e)) => {
                Diagnostic::error("E0013", format!("cannot read `{path}`: {e}")).at(f.over.span.clone(), "reading this dataset")
            }
            // Not read yet: the planner reads it and resolves again.
            None => return Vec::new(),
        };
        self.report(s, problem);
        Vec::new()
    }

    /// The resolved nodes with where each is declared (its id's span in its file), and every
    /// diagnostic, `--set`s no graph took included.
    pub(super) fn finish(mut self, file: &GraphFile) -> Finished {
        let settable: Vec<String> = self.settable.iter().cloned().collect();
        self.diags.extend(self.overrides.untaken(&file.name.value, &settable));
        // The `--set` errors first, in the order they were given, as the command line reads.
        let given = |d: &Diagnostic| {
            d.labels.iter().find(|l| l.primary).and_then(|l| match l.source {
                SourceId::Override(i) => Some(i),
                _ => None,
            })
        };
        self.diags.sort_by_key(|d| given(d).unwrap_or(usize::MAX));
        let sites: Vec<(SourceId, Span)> = self.decls.iter().map(|(d, s)| (self.scopes[*s].source.clone(), d.id.span.clone())).collect();
        let params = self.flat.into_values().collect();
        let graph_args = self.bound_args.into_values().collect();
        (self.nodes.into_iter().zip(sites).collect(), params, graph_args, self.diags)
    }
}
