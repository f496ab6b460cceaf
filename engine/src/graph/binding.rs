//! A `Use`: the used file's scope, its parameters bound by precedence (`--set` by path, the
//! use's `params`, the caller's by name, `--set` by name, its defaults) and its inputs checked.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

use super::eval_expr;
use super::files::{UseFailure, add_default_graph_args, folder_of, joined};
use super::resolver::{MAX_USE_DEPTH, Resolver, Scope, UseSite};
use crate::diag::{Diagnostic, SourceId, did_you_mean};
use crate::dsl::{GraphFile, GraphRef, Spanned, UseDecl};
use crate::graph::ParamInfo;
use crate::overrides::{Origins, defaults};
use crate::paths::PathOrigin;
use crate::value::{ParamType, Value};

impl<'a> Resolver<'a> {
    /// The scope of a `Use`: the used file's parameters bound, its declarations made under the
    /// use's id. `None` when the file cannot be used (the reason is reported).
    pub(super) fn use_scope(&mut self, u: &'a UseDecl, caller: usize) -> Option<usize> {
        let shown = used_name(&self.scopes[caller], u);
        let key = self.graph_key(caller, &u.graph)?;
        let stack = &self.scopes[caller].stack;
        if stack.contains(&key) || stack.len() >= MAX_USE_DEPTH {
            let cwd = &self.dirs.cwd;
            let relative = |k: &String| Path::new(k).strip_prefix(cwd).map_or(k.clone(), |p| p.display().to_string());
            let mut chain: Vec<String> = stack.iter().skip_while(|k| **k != key).map(relative).collect();
            chain.push(relative(&key));
            let d = Diagnostic::error("E0016", format!("graph files use each other in a cycle: {}", chain.join(" -> ")))
                .at(u.graph.span.clone(), "uses a file that is already in use above it")
                .with_help("a graph file cannot use itself, directly or through others: move what both need into a third file");
            self.report(caller, d);
            return None;
        }
        let file = match self.used.parsed.get(&key) {
            Some(Ok(g)) => g,
            Some(Err(UseFailure::Invalid(diags))) => {
                let mut site = Diagnostic::error("E0015", format!("the graph file `{}` has errors", shown));
                site = site.at(u.graph.span.clone(), "used here");
                self.report(caller, site);
                for d in diags.clone() {
                    self.report_in_file(caller, u, &key, d);
                }
                return None;
            }
            failure => {
                let why = match failure {
                    Some(Err(UseFailure::Unreadable(e))) => e.clone(),
                    _ => "not read".to_string(),
                };
                let d = Diagnostic::error("E0015", format!("cannot read the graph file `{}`: {why}", shown))
                    .at(u.graph.span.clone(), "used here")
                    .with_note(format!("resolved against the using file's folder: {key}"));
                self.report(caller, d);
                return None;
            }
        };
        let scope = self.bound_scope(u, caller, key, file);
        Some(self.fill(scope))
    }

    /// The resolved path of a graph file named in `caller`'s file: a file against its folder, an
    /// argument by its binding. `None` (reported) for an argument bound to nothing.
    fn graph_key(&mut self, caller: usize, r: &Spanned<GraphRef>) -> Option<String> {
        let c = &self.scopes[caller];
        match &r.value {
            GraphRef::File(path) => Some(joined(&c.base_dir, path)),
            GraphRef::Arg(name) => {
                if let Some(key) = c.graph_args.get(name) {
                    return Some(key.clone());
                }
                let d = Diagnostic::error("E0017", format!("the graph argument `{name}` is bound to no graph file"))
                    .at(r.span.clone(), "used here")
                    .with_note("it has no default, and the use of this file binds nothing to it")
                    .with_help(format!("bind it where this file is used: `graphs: {{ \"{name}\": \"lib/x.ron\" }}`"));
                self.report(caller, d);
                None
            }
        }
    }

    /// The used file's graph arguments: the use's bindings (files against the caller's folder,
    /// `Arg`s by the caller's own), else the file's defaults (against its folder).
    fn bind_graph_args(&mut self, u: &UseDecl, caller: usize, file: &GraphFile, base_dir: &Path) -> BTreeMap<String, String> {
        let shown = used_name(&self.scopes[caller], u);
        let mut out = BTreeMap::new();
        for (name, r) in &u.graphs {
            if !file.graph_args.iter().any(|a| a.name.value == name.value) {
                let mut d = Diagnostic::error("E0017", format!("the graph `{}` takes no graph argument `{}`", shown, name.value))
                    .at(name.span.clone(), "unknown graph argument");
                d = match did_you_mean(&name.value, file.graph_args.iter().map(|a| a.name.value.as_str())) {
                    Some(x) => d.with_help(format!("did you mean `{x}`?")),
                    None if file.graph_args.is_empty() => d.with_note(format!("`{}` declares no `graphs`", shown)),
                    None => d,
                };
                self.report(caller, d);
                continue;
            }
            if let Some(key) = self.graph_key(caller, r) {
                out.insert(name.value.clone(), key);
            }
        }
        add_default_graph_args(file, base_dir, &mut out);
        out
    }

    /// A diagnostic of a used file's own (a parse error): into that file, with the use's label.
    fn report_in_file(&mut self, caller: usize, u: &UseDecl, key: &str, mut d: Diagnostic) {
        for l in &mut d.labels {
            if l.source == SourceId::Graph {
                l.source = SourceId::File(Arc::from(key));
            }
        }
        let c = &self.scopes[caller];
        let sites = use_sites(c, u);
        for (source, span, message) in sites {
            d = d.with_secondary(source, span, message);
        }
        self.diags.push(d);
    }

    /// The scope of a used file, before its declarations: its parameters bound (see
    /// [`Resolver::bind_param`]), its inputs checked against the use's.
    fn bound_scope(&mut self, u: &'a UseDecl, caller: usize, key: String, file: &'a GraphFile) -> Scope<'a> {
        let shown = used_name(&self.scopes[caller], u);
        let c = &self.scopes[caller];
        let mut chain = c.chain.clone();
        chain.push(u.id.value.clone());
        let sites = use_sites(c, u);
        let mut stack = c.stack.clone();
        stack.push(key.clone());
        let base_dir = folder_of(&key);
        let graph_args = self.bind_graph_args(u, caller, file, &base_dir);
        let c = &self.scopes[caller];
        let mut scope = Scope {
            file,
            source: SourceId::File(Arc::from(key.as_str())),
            base_dir: base_dir.clone(),
            prefix: format!("{}{}/", c.prefix, u.id.value),
            group: c.group.clone(),
            values: BTreeMap::new(),
            origins: Origins::new(),
            passed: c.passed.clone(),
            passed_origins: c.passed_origins.clone(),
            names: HashMap::new(),
            parent: None,
            foreach: HashMap::new(),
            used_as: Some(UseSite { caller, decl: u }),
            chain,
            sites,
            stack,
            graph_args,
        };
        for (name, _) in &u.params {
            if !file.params.iter().any(|p| p.name.value == name.value) {
                let mut d = Diagnostic::error("E0004", format!("the graph `{}` has no parameter `{}`", shown, name.value))
                    .at(name.span.clone(), "unknown parameter");
                if let Some(x) = did_you_mean(&name.value, file.params.iter().map(|p| p.name.value.as_str())) {
                    d = d.with_help(format!("did you mean `{x}`?"));
                }
                self.report(caller, d);
            }
        }
        let (defaults, default_origins, diags) = defaults(file, &base_dir);
        for d in diags {
            self.report_in_file(caller, u, &key, d);
        }
        for p in &file.params {
            let bound = self.bind_param(u, caller, &scope, &p.name.value, &p.ty);
            let value = match bound {
                Some((v, origin)) => Some((v, origin)),
                None => defaults.get(&p.name.value).cloned().map(|v| (v, default_origins.get(&p.name.value).cloned())),
            };
            if let Some((v, _)) = &value
                && self.settable.contains(&p.name.value)
                && !self.flat.contains_key(&p.name.value)
            {
                let info = ParamInfo {
                    name: p.name.value.clone(),
                    ty: p.ty.name(),
                    value: v.clone(),
                    doc: p.doc.clone(),
                    declared_in: key.clone(),
                };
                self.flat.insert(p.name.value.clone(), info);
            }
            if let Some((v, origin)) = value {
                if let Some(o) = origin {
                    scope.origins.insert(p.name.value.clone(), o.clone());
                    scope.passed_origins.insert(p.name.value.clone(), o);
                }
                scope.passed.insert(p.name.value.clone(), v.clone());
                scope.values.insert(p.name.value.clone(), v);
            }
        }
        self.check_use_inputs(u, caller, file);
        self.record_graph_args(&scope, key);
        scope
    }

    /// A used graph's parameter, by precedence: `--set <use path>.<name>`, the use's `params`,
    /// the caller's parameter of the same name (its own or one it was passed), a `--set <name>`
    /// that no graph above declares; `None`: the used file's default.
    fn bind_param(
        &mut self,
        u: &UseDecl,
        caller: usize,
        scope: &Scope<'a>,
        name: &str,
        ty: &ParamType,
    ) -> Option<(Value, Option<PathOrigin>)> {
        let shown = used_name(&self.scopes[caller], u);
        let mut dotted = scope.chain.join(".");
        dotted.push('.');
        dotted.push_str(name);
        self.settable.insert(dotted);
        if let Some(r) = self.overrides.take(&scope.chain, name, ty, &self.dirs.cwd) {
            return self.keep(caller, r);
        }
        let c = &self.scopes[caller];
        if let Some((_, expr)) = u.params.iter().find(|(n, _)| n.value == name) {
            return match eval_expr(expr, &c.values, ty, &c.base_dir) {
                Ok(v) => {
                    let origin = if *ty == ParamType::Path { self.path_origin(caller, expr) } else { None };
                    Some((v, origin))
                }
                Err(d) => {
                    self.report(caller, d);
                    None
                }
            };
        }
        if let Some(v) = c.passed.get(name) {
            let origin = c.passed_origins.get(name).cloned();
            return match ty.coerce(v) {
                Ok(v) => Some((v, origin)),
                Err(e) => {
                    let d = Diagnostic::error(
                        "E0005",
                        format!("`{}` takes the caller's `{name}` by name, and it is invalid there: {e}", shown),
                    )
                    .at(u.id.span.clone(), format!("`{name}` expects {}", ty.name()))
                    .with_help(format!("bind it in the use's `params: {{ \"{name}\": .. }}`"));
                    self.report(caller, d);
                    None
                }
            };
        }
        self.settable.insert(name.to_string());
        let r = self.overrides.take(&[], name, ty, &self.dirs.cwd)?;
        self.keep(caller, r)
    }

    fn keep(&mut self, caller: usize, r: Result<(Value, Option<PathOrigin>), Diagnostic>) -> Option<(Value, Option<PathOrigin>)> {
        match r {
            Ok(v) => Some(v),
            Err(d) => {
                self.report(caller, d);
                None
            }
        }
    }

    /// A use wires exactly the inputs its graph declares.
    fn check_use_inputs(&mut self, u: &UseDecl, caller: usize, file: &GraphFile) {
        let shown = used_name(&self.scopes[caller], u);
        for (port, _) in &u.inputs {
            if !file.inputs.iter().any(|i| i.name.value == port.value) {
                let mut d = Diagnostic::error("E0008", format!("the graph `{}` has no input `{}`", shown, port.value))
                    .at(port.span.clone(), "unknown input");
                d = match did_you_mean(&port.value, file.inputs.iter().map(|i| i.name.value.as_str())) {
                    Some(x) => d.with_help(format!("did you mean `{x}`?")),
                    None if file.inputs.is_empty() => d.with_note(format!("`{}` declares no inputs", shown)),
                    None => d,
                };
                self.report(caller, d);
            }
        }
        for i in file.inputs.iter().filter(|i| !i.optional) {
            if !u.inputs.iter().any(|(p, _)| p.value == i.name.value) {
                let d = Diagnostic::error("E0008", format!("`{}` is missing the input `{}` of `{}`", u.id.value, i.name.value, shown))
                    .at(u.id.span.clone(), format!("needs `{}` ({})", i.name.value, i.artifact.value))
                    .with_note(if i.doc.is_empty() { format!("`{}`", i.name.value) } else { format!("`{}`: {}", i.name.value, i.doc) });
                self.report(caller, d);
            }
        }
    }
}

/// The labels a diagnostic inside the file `u` uses gets: this use, then the uses that led to
/// its caller.
fn use_sites(caller: &Scope<'_>, u: &UseDecl) -> Vec<(SourceId, crate::dsl::Span, String)> {
    let shown = used_name(caller, u);
    let mut sites = vec![(caller.source.clone(), u.span.clone(), format!("`{}` is used here as `{}`", shown, u.id.value))];
    sites.extend(caller.sites.iter().cloned());
    sites
}

/// The used file as messages name it: as written, or for a graph argument the file bound to it
/// (relative to the using file's folder where it lies there; the use's label shows the `Arg`).
fn used_name(caller: &Scope<'_>, u: &UseDecl) -> String {
    match &u.graph.value {
        GraphRef::Arg(name) if let Some(key) = caller.graph_args.get(name) => {
            Path::new(key).strip_prefix(&caller.base_dir).map_or(key.clone(), |p| p.display().to_string())
        }
        written => written.to_string(),
    }
}
