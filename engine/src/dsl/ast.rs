//! The graph file's structure, decoded from a spanned RON value.
//!
//! ```ron
//! Graph(
//!     name: "demo",
//!     params: { "prompt": Str(default: "a mug", doc: "what to describe") },
//!     nodes: [
//!         Node(id: "a", kind: "some_kind", params: { "text": Param("prompt") }),
//!         Node(id: "b", kind: "other_kind", inputs: { "text": "a.text" }),
//!     ],
//!     outputs: { "result": "b.text" },
//! )
//! ```

use crate::diag::{Diagnostic, did_you_mean};
use crate::dsl::spanned::{RonValue, Span, Spanned};
use crate::value::{ParamType, Value};

#[derive(Debug, Clone, PartialEq)]
pub struct GraphFile {
    pub name: Spanned<String>,
    pub doc: String,
    pub params: Vec<GraphParamDecl>,
    /// Files of shared parameter declarations (`Params(params: { .. })`) whose parameters this
    /// graph declares too; its own declarations win over theirs.
    pub params_from: Vec<Spanned<String>>,
    /// Inputs a graph used by another takes (`Input(artifact: "caption")`), referenced inside it
    /// as `"inputs.<name>"`; a graph that declares any can only be used, not run alone.
    pub inputs: Vec<InputDecl>,
    pub nodes: Vec<NodeDecl>,
    /// Other graph files used as nodes (`Use(id: .., graph: "lib/x.ron")`).
    pub uses: Vec<UseDecl>,
    pub foreach: Vec<ForEachDecl>,
    pub outputs: Vec<OutputDecl>,
    /// Graph arguments (`graphs: { "recon": GraphArg(doc: ..) }`): graph files the file's uses
    /// name as `graph: Arg("recon")`, chosen by whoever uses this file.
    pub graph_args: Vec<GraphArgDecl>,
}

/// A graph file a graph takes as an argument: bound by the using `Use`'s `graphs`, else its
/// default (relative to the declaring file's folder).
#[derive(Debug, Clone, PartialEq)]
pub struct GraphArgDecl {
    pub name: Spanned<String>,
    pub default: Option<Spanned<String>>,
    pub doc: String,
}

/// Which graph file a `Use` inlines: one named (relative to the using file's folder), or a graph
/// argument of the using file.
#[derive(Debug, Clone, PartialEq)]
pub enum GraphRef {
    File(String),
    Arg(String),
}

impl std::fmt::Display for GraphRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GraphRef::File(path) => f.write_str(path),
            GraphRef::Arg(name) => write!(f, "Arg(\"{name}\")"),
        }
    }
}

/// One input of a graph that other graphs use.
#[derive(Debug, Clone, PartialEq)]
pub struct InputDecl {
    pub name: Spanned<String>,
    /// The artifact type it takes (`caption`, `scene`, ..).
    pub artifact: Spanned<String>,
    pub doc: String,
    /// A use may leave it unwired; the node inputs it feeds are then left unwired too.
    pub optional: bool,
}

/// Another graph file used as one node: its parameters bound from `params` (the rest from the
/// caller's parameters of the same name, else its own defaults), its inputs wired from `inputs`,
/// its outputs referenced as `"<id>.<output>"`.
#[derive(Debug, Clone, PartialEq)]
pub struct UseDecl {
    pub id: Spanned<String>,
    /// The graph file, relative to the using file's folder, or a graph argument.
    pub graph: Spanned<GraphRef>,
    /// The used file's graph arguments, bound: a file (relative to the using file's folder) or
    /// one of the using file's own arguments, passed on.
    pub graphs: Vec<(Spanned<String>, Spanned<GraphRef>)>,
    pub params: Vec<(Spanned<String>, Spanned<RonValue>)>,
    pub inputs: Vec<(Spanned<String>, Vec<Spanned<String>>)>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraphParamDecl {
    pub name: Spanned<String>,
    pub ty: ParamType,
    pub ty_span: Span,
    pub default: Option<Spanned<RonValue>>,
    pub doc: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct NodeDecl {
    pub id: Spanned<String>,
    pub kind: Spanned<String>,
    pub params: Vec<(Spanned<String>, Spanned<RonValue>)>,
    /// Port name and the references wired to it (one, or a list for `many` ports).
    pub inputs: Vec<(Spanned<String>, Vec<Spanned<String>>)>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Over {
    /// A literal list of items.
    Items(Vec<Spanned<RonValue>>),
    /// A split of an ABO-style dataset: `<dataset>/splits.json`, key `split`.
    Split { dataset: Spanned<RonValue>, split: Spanned<RonValue> },
}

#[derive(Debug, Clone, PartialEq)]
pub struct ForEachDecl {
    pub id: Spanned<String>,
    pub over: Spanned<Over>,
    /// The name nodes inside use (`Param("scene")`) for the current item.
    pub var: Spanned<String>,
    pub nodes: Vec<NodeDecl>,
    pub uses: Vec<UseDecl>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OutputDecl {
    pub name: Spanned<String>,
    pub reference: Spanned<String>,
}

/// A node's (or a use's) parameter expressions, by name, in file order.
pub type ParamBindings = Vec<(Spanned<String>, Spanned<RonValue>)>;
/// A node's (or a use's) input ports and the references wired to each.
pub type InputWiring = Vec<(Spanned<String>, Vec<Spanned<String>>)>;

/// A file of shared parameter declarations: `Params(doc: "..", params: { .. })`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsFile {
    pub doc: String,
    pub params: Vec<GraphParamDecl>,
}

/// Decodes a `Params(..)` file, collecting every error.
pub fn decode_params(v: &Spanned<RonValue>) -> Result<ParamsFile, Vec<Diagnostic>> {
    let mut d = Decoder { diags: Vec::new() };
    let file = d.fields(v, "Params", &["doc", "params"]).map(|fields| {
        let doc = Decoder::field(fields, "doc").and_then(|x| d.string(x, "`doc`")).map(|s| s.value).unwrap_or_default();
        let params = Decoder::field(fields, "params").map(|p| d.graph_params(p)).unwrap_or_default();
        ParamsFile { doc, params }
    });
    match file {
        Some(f) if d.diags.is_empty() => Ok(f),
        _ => Err(d.diags),
    }
}

/// Decodes the top-level `Graph(..)` value, collecting every error.
pub fn decode(v: &Spanned<RonValue>) -> Result<GraphFile, Vec<Diagnostic>> {
    let mut d = Decoder { diags: Vec::new() };
    let g = d.graph(v);
    if d.diags.is_empty() { g.ok_or_else(Vec::new) } else { Err(d.diags) }
}

struct Decoder {
    diags: Vec<Diagnostic>,
}

type Fields<'a> = &'a [(Spanned<String>, Spanned<RonValue>)];

impl Decoder {
    fn err(&mut self, span: &Span, message: impl Into<String>, label: impl Into<String>) {
        self.diags.push(Diagnostic::error("E0002", message).at(span.clone(), label));
    }

    /// A struct with an expected name; reports unknown and duplicate fields.
    fn fields<'a>(&mut self, v: &'a Spanned<RonValue>, name: &str, allowed: &[&str]) -> Option<Fields<'a>> {
        match &v.value {
            RonValue::Struct(n, fields) => {
                if let Some(n) = n
                    && n.value != name
                {
                    self.err(&n.span, format!("expected `{name}(..)`, found `{}(..)`", n.value), "wrong name");
                }
                let mut seen: Vec<&str> = Vec::new();
                for (k, _) in fields.iter() {
                    if !allowed.contains(&k.value.as_str()) {
                        let mut diag = Diagnostic::error("E0002", format!("unknown field `{}` in `{name}`", k.value))
                            .at(k.span.clone(), "unknown field")
                            .with_note(format!("`{name}` has the fields: {}", allowed.join(", ")));
                        if let Some(s) = did_you_mean(&k.value, allowed.iter().copied()) {
                            diag = diag.with_help(format!("did you mean `{s}`?"));
                        }
                        self.diags.push(diag);
                    } else if seen.contains(&k.value.as_str()) {
                        self.err(&k.span, format!("field `{}` is given twice", k.value), "duplicate field");
                    }
                    seen.push(&k.value);
                }
                Some(fields)
            }
            RonValue::Tuple(_, items) if items.is_empty() => Some(&[]),
            other => {
                self.err(&v.span, format!("expected `{name}(..)`, found {}", other.describe()), "expected a struct");
                None
            }
        }
    }

    fn field<'a>(fields: Fields<'a>, key: &str) -> Option<&'a Spanned<RonValue>> {
        fields.iter().find(|(k, _)| k.value == key).map(|(_, v)| v)
    }

    fn required<'a>(&mut self, fields: Fields<'a>, key: &str, owner: &Span, what: &str) -> Option<&'a Spanned<RonValue>> {
        let f = Self::field(fields, key);
        if f.is_none() {
            self.err(owner, format!("{what} is missing the field `{key}`"), format!("`{key}` is required"));
        }
        f
    }

    fn string(&mut self, v: &Spanned<RonValue>, what: &str) -> Option<Spanned<String>> {
        match &v.value {
            RonValue::Str(s) => Some(Spanned::new(s.clone(), v.span.clone())),
            other => {
                self.err(&v.span, format!("{what} must be a string, found {}", other.describe()), "expected a string");
                None
            }
        }
    }

    fn graph(&mut self, v: &Spanned<RonValue>) -> Option<GraphFile> {
        let fields =
            self.fields(v, "Graph", &["name", "doc", "params", "params_from", "inputs", "graphs", "nodes", "foreach", "outputs"])?;
        let name = self.required(fields, "name", &v.span, "the graph").and_then(|n| self.string(n, "the graph name"));
        let doc = Self::field(fields, "doc").and_then(|d| self.string(d, "`doc`")).map(|s| s.value);
        let params = Self::field(fields, "params").map(|p| self.graph_params(p)).unwrap_or_default();
        let params_from = match Self::field(fields, "params_from") {
            Some(Spanned { value: RonValue::List(items), .. }) => items.iter().filter_map(|i| self.string(i, "a parameter file")).collect(),
            Some(other) => {
                self.err(&other.span, "`params_from` must be a list of files: `[\"lib/llm.ron\"]`", "expected a list");
                Vec::new()
            }
            None => Vec::new(),
        };
        let inputs = Self::field(fields, "inputs").map(|i| self.graph_inputs(i)).unwrap_or_default();
        let (nodes, uses) = Self::field(fields, "nodes").map(|n| self.nodes(n)).unwrap_or_default();
        let foreach = match Self::field(fields, "foreach") {
            Some(Spanned { value: RonValue::List(items), .. }) => items.iter().filter_map(|f| self.foreach(f)).collect(),
            Some(other) => {
                self.err(&other.span, "`foreach` must be a list of `ForEach(..)`", "expected a list");
                Vec::new()
            }
            None => Vec::new(),
        };
        let outputs = Self::field(fields, "outputs").map(|o| self.outputs(o)).unwrap_or_default();
        let graph_args = Self::field(fields, "graphs").map(|g| self.graph_args(g)).unwrap_or_default();
        let g =
            GraphFile { name: name?, doc: doc.unwrap_or_default(), params, params_from, inputs, nodes, uses, foreach, outputs, graph_args };
        self.check_arg_references(&g);
        Some(g)
    }

    fn graph_args(&mut self, v: &Spanned<RonValue>) -> Vec<GraphArgDecl> {
        let mut out: Vec<GraphArgDecl> = Vec::new();
        for (k, val) in self.map_entries(v, "`graphs`") {
            let Some(name) = self.string(k, "a graph argument's name") else {
                continue;
            };
            if out.iter().any(|a| a.name.value == name.value) {
                self.err(&name.span, format!("graph argument `{}` is declared twice", name.value), "duplicate");
                continue;
            }
            let Some(fields) = self.fields(val, "GraphArg", &["doc", "default"]) else {
                continue;
            };
            let doc = Self::field(fields, "doc").and_then(|d| self.string(d, "`doc`")).map(|s| s.value).unwrap_or_default();
            let default = Self::field(fields, "default").and_then(|d| self.string(d, "a graph file"));
            out.push(GraphArgDecl { name, default, doc });
        }
        out
    }

    /// A graph file named in a `Use`: `"lib/x.ron"`, or `Arg("name")`, a graph argument.
    fn graph_ref(&mut self, v: &Spanned<RonValue>) -> Option<Spanned<GraphRef>> {
        let r = match &v.value {
            RonValue::Str(path) => GraphRef::File(path.clone()),
            RonValue::Tuple(Some(n), args) if n.value == "Arg" && args.len() == 1 => {
                GraphRef::Arg(self.string(&args[0], "a graph argument's name")?.value)
            }
            other => {
                self.err(
                    &v.span,
                    format!("a used graph is a file `\"lib/x.ron\"` or a graph argument `Arg(\"name\")`, found {}", other.describe()),
                    "expected a file or `Arg(..)`",
                );
                return None;
            }
        };
        Some(Spanned::new(r, v.span.clone()))
    }

    /// Every `Arg("name")` in the file names one of its declared graph arguments.
    fn check_arg_references(&mut self, g: &GraphFile) {
        let uses = g.uses.iter().chain(g.foreach.iter().flat_map(|f| f.uses.iter()));
        let refs = uses.flat_map(|u| std::iter::once(&u.graph).chain(u.graphs.iter().map(|(_, r)| r)));
        for r in refs {
            let GraphRef::Arg(name) = &r.value else {
                continue;
            };
            if g.graph_args.iter().any(|a| &a.name.value == name) {
                continue;
            }
            let mut d = Diagnostic::error("E0017", format!("`{name}` is not a graph argument of this file"))
                .at(r.span.clone(), "not declared")
                .with_help(format!("declare it: `graphs: {{ \"{name}\": GraphArg(doc: \"..\") }}`"));
            if let Some(x) = did_you_mean(name, g.graph_args.iter().map(|a| a.name.value.as_str())) {
                d = d.with_help(format!("did you mean `{x}`?"));
            }
            self.diags.push(d);
        }
    }

    fn map_entries<'a>(&mut self, v: &'a Spanned<RonValue>, what: &str) -> &'a [(Spanned<RonValue>, Spanned<RonValue>)] {
        match &v.value {
            RonValue::Map(entries) => entries,
            other => {
                self.err(&v.span, format!("{what} must be a map `{{ \"name\": .. }}`, found {}", other.describe()), "expected a map");
                &[]
            }
        }
    }

    fn graph_params(&mut self, v: &Spanned<RonValue>) -> Vec<GraphParamDecl> {
        let mut out: Vec<GraphParamDecl> = Vec::new();
        for (k, val) in self.map_entries(v, "`params`") {
            let Some(name) = self.string(k, "a parameter name") else {
                continue;
            };
            if out.iter().any(|p| p.name.value == name.value) {
                self.err(&name.span, format!("graph parameter `{}` is declared twice", name.value), "duplicate");
                continue;
            }
            if let Some(p) = self.graph_param(name, val) {
                out.push(p);
            }
        }
        out
    }

    fn graph_param(&mut self, name: Spanned<String>, v: &Spanned<RonValue>) -> Option<GraphParamDecl> {
        const TYPES: [&str; 7] = ["Bool", "Int", "Float", "Str", "Choice", "Path", "List"];
        let (ty_name, fields): (&Spanned<String>, Fields<'_>) = match &v.value {
            RonValue::Struct(Some(n), f) => (n, f.as_slice()),
            RonValue::Tuple(Some(n), items) if items.is_empty() => (n, &[]),
            RonValue::Ident(_) => {
                self.err(&v.span, "a graph parameter needs a default: write e.g. `Int(default: 1)`", "no default");
                return None;
            }
            other => {
                self.err(
                    &v.span,
                    format!("expected a typed parameter such as `Float(default: 0.5)`, found {}", other.describe()),
                    "expected `Type(default: ..)`",
                );
                return None;
            }
        };
        let allowed: &[&str] = match ty_name.value.as_str() {
            "Int" | "Float" => &["default", "doc", "min", "max"],
            "Choice" => &["default", "doc", "options"],
            "List" => &["default", "doc", "item"],
            _ => &["default", "doc"],
        };
        self.fields(v, &ty_name.value, allowed);
        let num = |d: &mut Self, key: &str| -> Option<f64> {
            let f = Self::field(fields, key)?;
            match f.value {
                RonValue::Int(i) => Some(i as f64),
                RonValue::Float(x) => Some(x),
                _ => {
                    d.err(&f.span, format!("`{key}` must be a number"), "expected a number");
                    None
                }
            }
        };
        let ty = match ty_name.value.as_str() {
            "Bool" => ParamType::Bool,
            "Int" => ParamType::Int { min: num(self, "min").map(|x| x as i64), max: num(self, "max").map(|x| x as i64) },
            "Float" => ParamType::Float { min: num(self, "min"), max: num(self, "max") },
            "Str" => ParamType::Str,
            "Path" => ParamType::Path,
            "Choice" => {
                let options = match Self::field(fields, "options") {
                    Some(Spanned { value: RonValue::List(items), .. }) => {
                        items.iter().filter_map(|i| self.string(i, "a choice").map(|s| s.value)).collect()
                    }
                    _ => {
                        self.err(&v.span, "`Choice` needs `options: [\"a\", \"b\"]`", "no options");
                        Vec::new()
                    }
                };
                ParamType::Choice { options }
            }
            "List" => {
                let item = match Self::field(fields, "item") {
                    Some(Spanned { value: RonValue::Ident(t), span }) => match t.as_str() {
                        "Bool" => ParamType::Bool,
                        "Int" => ParamType::int(),
                        "Float" => ParamType::float(),
                        "Str" => ParamType::Str,
                        "Path" => ParamType::Path,
                        _ => {
                            self.err(span, format!("unknown list item type `{t}`"), "expected Bool, Int, Float, Str or Path");
                            ParamType::Str
                        }
                    },
                    _ => ParamType::Str,
                };
                ParamType::List { item: Box::new(item) }
            }
            other => {
                let mut diag = Diagnostic::error("E0002", format!("unknown parameter type `{other}`"))
                    .at(ty_name.span.clone(), "unknown type")
                    .with_note(format!("the types are: {}", TYPES.join(", ")));
                if let Some(s) = did_you_mean(other, TYPES) {
                    diag = diag.with_help(format!("did you mean `{s}`?"));
                }
                self.diags.push(diag);
                return None;
            }
        };
        let default = Self::field(fields, "default").cloned();
        if default.is_none() {
            self.err(&v.span, format!("graph parameter `{}` has no default", name.value), "add `default: ..`");
        }
        let doc = Self::field(fields, "doc").and_then(|d| self.string(d, "`doc`")).map(|s| s.value).unwrap_or_default();
        Some(GraphParamDecl { name, ty, ty_span: ty_name.span.clone(), default, doc })
    }

    /// The `nodes` list: `Node(..)`s, and `Use(..)`s of other graph files.
    fn nodes(&mut self, v: &Spanned<RonValue>) -> (Vec<NodeDecl>, Vec<UseDecl>) {
        let (mut nodes, mut uses) = (Vec::new(), Vec::new());
        let RonValue::List(items) = &v.value else {
            self.err(
                &v.span,
                format!("`nodes` must be a list of `Node(..)` and `Use(..)`, found {}", v.value.describe()),
                "expected a list",
            );
            return (nodes, uses);
        };
        for item in items {
            match &item.value {
                RonValue::Struct(Some(n), _) if n.value == "Use" => uses.extend(self.use_decl(item)),
                _ => nodes.extend(self.node(item)),
            }
        }
        (nodes, uses)
    }

    /// A node's (or a use's) `params` and `inputs` maps.
    fn params_and_inputs(&mut self, fields: Fields<'_>) -> (ParamBindings, InputWiring) {
        let mut params = Vec::new();
        if let Some(p) = Self::field(fields, "params") {
            for (k, val) in self.map_entries(p, "`params`") {
                if let Some(name) = self.string(k, "a parameter name") {
                    params.push((name, val.clone()));
                }
            }
        }
        let mut inputs = Vec::new();
        if let Some(i) = Self::field(fields, "inputs") {
            for (k, val) in self.map_entries(i, "`inputs`") {
                let Some(port) = self.string(k, "an input port name") else {
                    continue;
                };
                let refs = match &val.value {
                    RonValue::Str(s) => vec![Spanned::new(s.clone(), val.span.clone())],
                    RonValue::List(items) => items.iter().filter_map(|r| self.string(r, "a reference")).collect(),
                    other => {
                        self.err(
                            &val.span,
                            format!("an input is a reference `\"node.output\"` or a list of them, found {}", other.describe()),
                            "expected a reference",
                        );
                        continue;
                    }
                };
                inputs.push((port, refs));
            }
        }
        (params, inputs)
    }

    /// An id's characters (a node's, a use's): `/` and `.` would be taken for paths and ports.
    fn check_id(&mut self, id: &Option<Spanned<String>>) {
        if let Some(id) = id
            && (id.value.is_empty() || !id.value.chars().all(|c| c.is_alphanumeric() || c == '_' || c == '-'))
        {
            self.err(&id.span, format!("node id `{}` may only hold letters, digits, `_` and `-`", id.value), "invalid id");
        }
    }

    fn node(&mut self, v: &Spanned<RonValue>) -> Option<NodeDecl> {
        let fields = self.fields(v, "Node", &["id", "kind", "params", "inputs"])?;
        let id = self.required(fields, "id", &v.span, "a node").and_then(|i| self.string(i, "a node id"));
        let kind = self.required(fields, "kind", &v.span, "a node").and_then(|k| self.string(k, "a node kind"));
        let (params, inputs) = self.params_and_inputs(fields);
        self.check_id(&id);
        Some(NodeDecl { id: id?, kind: kind?, params, inputs, span: v.span.clone() })
    }

    fn use_decl(&mut self, v: &Spanned<RonValue>) -> Option<UseDecl> {
        let fields = self.fields(v, "Use", &["id", "graph", "graphs", "params", "inputs"])?;
        let id = self.required(fields, "id", &v.span, "a use").and_then(|i| self.string(i, "a use id"));
        let graph = self.required(fields, "graph", &v.span, "a use").and_then(|g| self.graph_ref(g));
        let mut graphs: Vec<(Spanned<String>, Spanned<GraphRef>)> = Vec::new();
        if let Some(g) = Self::field(fields, "graphs") {
            for (k, val) in self.map_entries(g, "`graphs`") {
                let (Some(name), Some(r)) = (self.string(k, "a graph argument's name"), self.graph_ref(val)) else {
                    continue;
                };
                if graphs.iter().any(|(n, _)| n.value == name.value) {
                    self.err(&name.span, format!("graph argument `{}` is bound twice", name.value), "duplicate");
                    continue;
                }
                graphs.push((name, r));
            }
        }
        let (params, inputs) = self.params_and_inputs(fields);
        self.check_id(&id);
        Some(UseDecl { id: id?, graph: graph?, graphs, params, inputs, span: v.span.clone() })
    }

    fn graph_inputs(&mut self, v: &Spanned<RonValue>) -> Vec<InputDecl> {
        let mut out: Vec<InputDecl> = Vec::new();
        for (k, val) in self.map_entries(v, "`inputs`") {
            let Some(name) = self.string(k, "an input name") else {
                continue;
            };
            if out.iter().any(|i| i.name.value == name.value) {
                self.err(&name.span, format!("graph input `{}` is declared twice", name.value), "duplicate");
                continue;
            }
            let Some(fields) = self.fields(val, "Input", &["artifact", "doc", "optional"]) else {
                continue;
            };
            let artifact = self.required(fields, "artifact", &val.span, "an input").and_then(|a| self.string(a, "an artifact type"));
            let doc = Self::field(fields, "doc").and_then(|d| self.string(d, "`doc`")).map(|s| s.value).unwrap_or_default();
            let optional = match Self::field(fields, "optional").map(|o| &o.value) {
                None => false,
                Some(RonValue::Bool(b)) => *b,
                Some(_) => {
                    self.err(&val.span, "`optional` is `true` or `false`", "expected a boolean");
                    false
                }
            };
            if let Some(artifact) = artifact {
                out.push(InputDecl { name, artifact, doc, optional });
            }
        }
        out
    }

    fn foreach(&mut self, v: &Spanned<RonValue>) -> Option<ForEachDecl> {
        let fields = self.fields(v, "ForEach", &["id", "over", "var", "nodes"])?;
        let id = self.required(fields, "id", &v.span, "a foreach").and_then(|i| self.string(i, "a foreach id"));
        let var = self.required(fields, "var", &v.span, "a foreach").and_then(|i| self.string(i, "`var`"));
        let over = self.required(fields, "over", &v.span, "a foreach").and_then(|o| self.over(o));
        let (nodes, uses) = Self::field(fields, "nodes").map(|n| self.nodes(n)).unwrap_or_default();
        Some(ForEachDecl { id: id?, over: over?, var: var?, nodes, uses, span: v.span.clone() })
    }

    fn over(&mut self, v: &Spanned<RonValue>) -> Option<Spanned<Over>> {
        let over = match &v.value {
            RonValue::Tuple(Some(n), items) if n.value == "Items" && items.len() == 1 => match &items[0].value {
                RonValue::List(list) => Over::Items(list.clone()),
                _ => {
                    self.err(&items[0].span, "`Items` takes a list", "expected a list");
                    return None;
                }
            },
            RonValue::Struct(Some(n), _) if n.value == "Split" => {
                let fields = self.fields(v, "Split", &["dataset", "split"])?;
                let dataset = self.required(fields, "dataset", &v.span, "`Split`")?.clone();
                let split = self.required(fields, "split", &v.span, "`Split`")?.clone();
                Over::Split { dataset, split }
            }
            _ => {
                self.err(&v.span, "`over` is `Items([..])` or `Split(dataset: .., split: ..)`", "expected Items or Split");
                return None;
            }
        };
        Some(Spanned::new(over, v.span.clone()))
    }

    fn outputs(&mut self, v: &Spanned<RonValue>) -> Vec<OutputDecl> {
        let mut out = Vec::new();
        for (k, val) in self.map_entries(v, "`outputs`") {
            if let (Some(name), Some(reference)) = (self.string(k, "an output name"), self.string(val, "an output reference")) {
                out.push(OutputDecl { name, reference });
            }
        }
        out
    }
}

/// A literal RON value as a plain [`Value`] (no parameter references), if it is one.
pub fn literal(v: &RonValue) -> Option<Value> {
    Some(match v {
        RonValue::Bool(b) => Value::Bool(*b),
        RonValue::Int(i) => Value::Int(i64::try_from(*i).ok()?),
        RonValue::Float(f) => Value::Float(*f),
        RonValue::Str(s) => Value::Str(s.clone()),
        RonValue::Char(c) => Value::Str(c.to_string()),
        RonValue::List(items) => Value::List(items.iter().map(|i| literal(&i.value)).collect::<Option<_>>()?),
        _ => return None,
    })
}
