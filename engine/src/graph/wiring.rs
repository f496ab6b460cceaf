//! References (`"node.port"`, `"foreach.node.port"`, `"use.output"`, `"inputs.name"`) resolved
//! to the outputs of resolved nodes, and every node's inputs wired with them.

use std::collections::BTreeMap;

use super::OutRef;
use super::resolver::{Entry, Resolver};
use crate::diag::{Diagnostic, did_you_mean};
use crate::dsl::{GraphFile, NodeDecl, Spanned};
use crate::schema::ArtifactType;

/// How many graph outputs and inputs one reference may pass through before it is taken for a loop.
const MAX_HOPS: usize = 64;

/// The artifact type a consumer expects, and its port's name (for messages).
type Expected<'e> = Option<(&'e ArtifactType, &'e str)>;

impl<'a> Resolver<'a> {
    fn bad(&mut self, scope: usize, r: &Spanned<String>, msg: String, label: &str, help: Option<String>) -> Option<(Vec<OutRef>, bool)> {
        let mut d = Diagnostic::error("E0007", msg).at(r.span.clone(), label);
        if let Some(h) = help {
            d = d.with_help(h);
        }
        self.report(scope, d);
        None
    }

    /// A name as `scope` sees it: its own, then its enclosing scopes' (a foreach item sees the
    /// graph's nodes).
    fn lookup(&self, mut scope: usize, name: &str) -> Option<Entry> {
        loop {
            let s = &self.scopes[scope];
            if let Some(e) = s.names.get(name) {
                return Some(*e);
            }
            scope = s.parent?;
        }
    }

    fn lookup_foreach(&self, mut scope: usize, name: &str) -> Option<Vec<usize>> {
        loop {
            let s = &self.scopes[scope];
            if let Some(items) = s.foreach.get(name) {
                return Some(items.clone());
            }
            scope = s.parent?;
        }
    }

    /// The graph scope a (foreach item) scope belongs to.
    fn graph_scope(&self, mut scope: usize) -> usize {
        while let Some(p) = self.scopes[scope].parent {
            scope = p;
        }
        scope
    }

    fn visible_names(&self, mut scope: usize) -> Vec<&'a str> {
        let mut names = Vec::new();
        loop {
            let s = &self.scopes[scope];
            names.extend(s.names.keys().copied());
            match s.parent {
                Some(p) => scope = p,
                None => return names,
            }
        }
    }

    /// Resolves a reference made in `scope`. Returns the references and whether they fan in
    /// from several artifacts (a foreach's items, an input wired with a list).
    pub(super) fn reference(
        &mut self,
        r: &Spanned<String>,
        scope: usize,
        expected: Expected<'_>,
        hops: usize,
    ) -> Option<(Vec<OutRef>, bool)> {
        if hops > MAX_HOPS {
            let msg = format!("`{}` goes round through graph outputs and inputs", r.value);
            return self.bad(
                scope,
                r,
                msg,
                "this reference",
                Some("an output of a used graph cannot be wired back into its own inputs".into()),
            );
        }
        let parts: Vec<&str> = r.value.split('.').collect();
        match parts.as_slice() {
            ["inputs", name] if self.scopes[self.graph_scope(scope)].used_as.is_some() => self.input_ref(r, scope, name, expected, hops),
            [node, port] => match self.lookup(scope, node) {
                Some(entry) => self.entry_output(entry, port, r, scope, expected, hops),
                None if self.lookup_foreach(scope, node).is_some() => self.bad(
                    scope,
                    r,
                    format!("`{node}` is a foreach, not a node"),
                    "foreach",
                    Some(format!("name a node inside it: `{node}.<node>.{port}`")),
                ),
                None => {
                    let help = did_you_mean(node, self.visible_names(scope)).map(|s| format!("did you mean `{s}`?"));
                    let help = help.or_else(|| {
                        (*node == "inputs")
                            .then(|| "`inputs.<name>` names an input of a graph used by another; this graph is run, not used".to_string())
                    });
                    self.bad(scope, r, format!("no node `{node}`"), "unknown node", help)
                }
            },
            [fid, node, port] if let Some(items) = self.lookup_foreach(scope, fid) => {
                let mut targets = Vec::new();
                for item in items {
                    let Some(entry) = self.scopes[item].names.get(node).copied() else {
                        return self.bad(scope, r, format!("foreach `{fid}` has no node `{node}`"), "unknown node", None);
                    };
                    targets.extend(self.entry_output(entry, port, r, scope, expected, hops)?.0);
                }
                Some((targets, true))
            }
            _ => self.bad(
                scope,
                r,
                format!("`{}` is not a reference", r.value),
                "expected `node.output`",
                Some("write `\"node_id.output_port\"`".into()),
            ),
        }
    }

    /// The output `port` of a node, or of a used graph, checked against what the consumer expects.
    fn entry_output(
        &mut self,
        entry: Entry,
        port: &str,
        r: &Spanned<String>,
        scope: usize,
        expected: Expected<'_>,
        hops: usize,
    ) -> Option<(Vec<OutRef>, bool)> {
        let (refs, many) = match entry {
            Entry::Node(i) => {
                let schema = self.schema(&self.nodes[i].kind)?;
                if schema.find_output(port).is_none() {
                    let outputs: Vec<&str> = schema.outputs.iter().map(|o| o.name.as_str()).collect();
                    let help = did_you_mean(port, outputs.iter().copied())
                        .map(|s| format!("did you mean `{s}`?"))
                        .unwrap_or_else(|| format!("`{}` has the outputs: {}", schema.kind, outputs.join(", ")));
                    return self.bad(scope, r, format!("node kind `{}` has no output `{port}`", schema.kind), "unknown output", Some(help));
                }
                (vec![OutRef { node: i, port: port.to_string() }], false)
            }
            Entry::Use(sub) => {
                let file: &'a GraphFile = self.scopes[sub].file;
                let Some(o) = file.outputs.iter().find(|o| o.name.value == port) else {
                    let outputs: Vec<&str> = file.outputs.iter().map(|o| o.name.value.as_str()).collect();
                    let help = did_you_mean(port, outputs.iter().copied())
                        .map(|s| format!("did you mean `{s}`?"))
                        .unwrap_or_else(|| format!("graph `{}` has the outputs: {}", file.name.value, outputs.join(", ")));
                    return self.bad(scope, r, format!("graph `{}` has no output `{port}`", file.name.value), "unknown output", Some(help));
                };
                self.reference(&o.reference, sub, None, hops + 1)?
            }
        };
        if let (Some((ty, port_name)), Some(first)) = (expected, refs.first()) {
            let actual = self.out_type(first)?;
            if &actual != ty {
                return self.bad(
                    scope,
                    r,
                    format!("input `{port_name}` takes `{ty}`, but `{}` is `{actual}`", r.value),
                    &format!("this is `{actual}`"),
                    None,
                );
            }
        }
        Some((refs, many))
    }

    fn out_type(&self, o: &OutRef) -> Option<ArtifactType> {
        self.schema(&self.nodes[o.node].kind)?.find_output(&o.port).map(|out| out.ty.clone())
    }

    /// Whether `r`, made in `scope`, names an optional input of its graph that its use leaves
    /// unwired (or wires only with such inputs of the caller's own): it stands for nothing.
    pub(super) fn is_absent(&self, r: &Spanned<String>, scope: usize) -> bool {
        let Some(name) = r.value.strip_prefix("inputs.") else {
            return false;
        };
        let g = self.graph_scope(scope);
        let Some(site) = &self.scopes[g].used_as else {
            return false;
        };
        let declared = self.scopes[g].file.inputs.iter().find(|i| i.name.value == name);
        if !declared.is_some_and(|i| i.optional) {
            return false;
        }
        match site.decl.inputs.iter().find(|(p, _)| p.value == name) {
            None => true,
            Some((_, refs)) => refs.iter().all(|b| self.is_absent(b, site.caller)),
        }
    }

    /// `"inputs.<name>"` inside a used graph: what its use wires there, resolved in the caller.
    fn input_ref(
        &mut self,
        r: &Spanned<String>,
        scope: usize,
        name: &str,
        expected: Expected<'_>,
        hops: usize,
    ) -> Option<(Vec<OutRef>, bool)> {
        let g = self.graph_scope(scope);
        let file: &'a GraphFile = self.scopes[g].file;
        let Some(decl) = file.inputs.iter().find(|i| i.name.value == name) else {
            let help = did_you_mean(name, file.inputs.iter().map(|i| i.name.value.as_str())).map(|s| format!("did you mean `{s}`?"));
            return self.bad(scope, r, format!("graph `{}` declares no input `{name}`", file.name.value), "unknown input", help);
        };
        let declared = ArtifactType(decl.artifact.value.clone().into());
        if let Some((ty, port_name)) = expected
            && &declared != ty
        {
            let msg = format!("input `{port_name}` takes `{ty}`, but the graph input `{name}` is `{declared}`");
            return self.bad(scope, r, msg, &format!("this is `{declared}`"), None);
        }
        let site = self.scopes[g].used_as.as_ref()?;
        let (caller, use_decl) = (site.caller, site.decl);
        let bound = use_decl.inputs.iter().find(|(p, _)| p.value == name)?;
        let mut refs = Vec::new();
        let mut many = bound.1.len() > 1;
        let present: Vec<&Spanned<String>> = bound.1.iter().filter(|b| !self.is_absent(b, caller)).collect();
        for b in present {
            let (mut got, m) = self.reference(b, caller, Some((&declared, name)), hops + 1)?;
            many |= m;
            refs.append(&mut got);
        }
        Some((refs, many))
    }

    /// Wires every node, checks what each use wires into its graph, and each used graph's
    /// outputs.
    pub(crate) fn wire_all(&mut self) {
        for idx in 0..self.nodes.len() {
            let (decl, scope) = self.decls[idx];
            self.wire(idx, decl, scope);
        }
        for s in 0..self.scopes.len() {
            let Some(site) = &self.scopes[s].used_as else {
                continue;
            };
            let (caller, decl, file) = (site.caller, site.decl, self.scopes[s].file);
            for (port, refs) in &decl.inputs {
                let Some(i) = file.inputs.iter().find(|i| i.name.value == port.value) else {
                    continue;
                };
                let ty = ArtifactType(i.artifact.value.clone().into());
                for r in refs {
                    self.reference(r, caller, Some((&ty, &port.value)), 0);
                }
            }
            for o in &file.outputs {
                self.reference(&o.reference, s, None, 0);
            }
        }
    }

    /// The graph's outputs, resolved in its own scope.
    pub(crate) fn graph_outputs(&mut self, file: &GraphFile) -> Vec<(String, Vec<OutRef>)> {
        let mut outputs = Vec::new();
        if self.scopes.is_empty() {
            return outputs;
        }
        for o in &file.outputs {
            if let Some((refs, _)) = self.reference(&o.reference, 0, None, 0) {
                outputs.push((o.name.value.clone(), refs));
            }
        }
        outputs
    }

    fn wire(&mut self, idx: usize, d: &'a NodeDecl, scope: usize) {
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
                self.report(scope, diag);
                continue;
            };
            let present: Vec<&Spanned<String>> = refs.iter().filter(|r| !self.is_absent(r, scope)).collect();
            if present.is_empty() && !refs.is_empty() {
                // Fed only by optional inputs left unwired: the port is left unwired too.
                continue;
            }
            let mut wired = Vec::new();
            for r in present.iter().copied() {
                if let Some((mut targets, many)) = self.reference(r, scope, Some((&spec.ty, &spec.name)), 0) {
                    if many && !spec.many {
                        let diag = Diagnostic::error(
                            "E0009",
                            format!("input `{}` takes one artifact, but `{}` names one per foreach item", spec.name, r.value),
                        )
                        .at(r.span.clone(), "many artifacts");
                        self.report(scope, diag);
                    }
                    wired.append(&mut targets);
                }
            }
            if !spec.many && present.len() > 1 {
                let diag = Diagnostic::error("E0009", format!("input `{}` takes one artifact, but {} are wired", spec.name, present.len()))
                    .at(port.span.clone(), "too many");
                self.report(scope, diag);
            }
            inputs.insert(spec.name.clone(), wired);
        }
        for spec in &schema.inputs {
            if !spec.optional && !inputs.contains_key(&spec.name) {
                let diag = Diagnostic::error("E0008", format!("node `{}` is missing its input `{}`", d.id.value, spec.name))
                    .at(d.id.span.clone(), format!("`{}` needs `{}` ({})", schema.kind, spec.name, spec.ty));
                self.report(scope, diag);
            }
        }
        self.nodes[idx].inputs = inputs;
    }
}
