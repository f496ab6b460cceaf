//! A graph's effective parameters: its defaults, then the `--set` overrides (RON values, strings
//! unquoted), each path made absolute by its rule (docs/dsl.md) with its origin kept.
//!
//! `--set name=value` sets the graph's parameter `name`, and a parameter of that name in every
//! graph it uses that takes the caller's value by name; `--set a.b.name=value` sets the parameter
//! of the graph used as `b` inside the graph used as `a` (foreach ids are not part of the path:
//! it applies to every item).

use std::collections::BTreeMap;
use std::path::Path;

use crate::diag::{Diagnostic, SourceFile, SourceId, did_you_mean};
use crate::dsl::ast::literal;
use crate::dsl::{GraphFile, GraphParamDecl};
use crate::paths::{PathOrigin, PathRule, resolve_path};
use crate::value::{ParamType, Value};

/// Where each path parameter of the graph came from, by name.
pub(crate) type Origins = BTreeMap<String, PathOrigin>;

/// A graph file's parameter defaults, paths resolved against `dir` (the file's folder).
pub(crate) fn defaults(file: &GraphFile, dir: &Path) -> (BTreeMap<String, Value>, Origins, Vec<Diagnostic>) {
    param_defaults(&file.params, dir)
}

/// Parameter declarations' defaults, paths resolved against `dir`.
pub(crate) fn param_defaults(params: &[GraphParamDecl], dir: &Path) -> (BTreeMap<String, Value>, Origins, Vec<Diagnostic>) {
    let mut diags = Vec::new();
    let mut values = BTreeMap::new();
    let mut origins = Origins::new();
    for p in params {
        if let Some(d) = &p.default {
            match literal(&d.value).ok_or_else(|| "a default must be a literal".to_string()).and_then(|v| p.ty.coerce(&v)) {
                Ok(v) => {
                    if let (ParamType::Path, Value::Str(raw)) = (&p.ty, &v) {
                        origins.insert(p.name.value.clone(), PathOrigin::new(raw, PathRule::GraphDir));
                    }
                    values.insert(p.name.value.clone(), resolve_path(v, &p.ty, dir));
                }
                Err(e) => diags.push(
                    Diagnostic::error("E0005", format!("default of graph parameter `{}` is invalid: {e}", p.name.value))
                        .at(d.span.clone(), format!("expected {}", p.ty.name())),
                ),
            }
        }
    }
    (values, origins, diags)
}

/// One well-formed `--set`: the use path, the parameter's name, the raw value, and whether any
/// graph took it.
#[derive(Debug)]
struct Override {
    index: usize,
    path: Vec<String>,
    name: String,
    raw: String,
    value_span: std::ops::Range<usize>,
    taken: bool,
}

/// The `--set` overrides of one resolution, taken by the graphs whose parameters they name.
#[derive(Debug)]
pub(crate) struct Overrides {
    items: Vec<Override>,
    texts: Vec<String>,
}

impl Overrides {
    /// Parses every override; a malformed one is an E0012 now, the others wait for a graph.
    pub(crate) fn parse(overrides: &[SourceFile]) -> (Self, Vec<Diagnostic>) {
        let mut items = Vec::new();
        let mut diags = Vec::new();
        for (index, o) in overrides.iter().enumerate() {
            let text: &str = &o.text;
            let Some((full, raw)) = text.split_once('=') else {
                diags.push(Diagnostic::error("E0012", format!("`--set {text}` is not of the form name=value")).with_primary(
                    SourceId::Override(index),
                    0..text.len(),
                    "expected name=value",
                ));
                continue;
            };
            let mut path: Vec<String> = full.split('.').map(str::to_string).collect();
            let name = path.pop().unwrap_or_default();
            items.push(Override { index, path, name, raw: raw.to_string(), value_span: full.len() + 1..text.len(), taken: false });
        }
        let texts = overrides.iter().map(|o| o.text.split_once('=').map_or(o.text.to_string(), |(n, _)| n.to_string())).collect();
        (Self { items, texts }, diags)
    }

    /// The last override of parameter `name` of the graph at use path `path` (empty: the graph
    /// run), as a value of `ty` with paths resolved against `cwd`, marked taken.
    pub(crate) fn take(
        &mut self,
        path: &[String],
        name: &str,
        ty: &ParamType,
        cwd: &Path,
    ) -> Option<Result<(Value, Option<PathOrigin>), Diagnostic>> {
        // The last one wins; earlier ones of the same name are taken with it.
        let mut last = None;
        for (i, o) in self.items.iter_mut().enumerate().filter(|(_, o)| o.path == path && o.name == name) {
            o.taken = true;
            last = Some(i);
        }
        let o = &self.items[last?];
        Some(match parse_override(&o.raw, ty) {
            Ok(v) => {
                let origin = match (ty, &v) {
                    (ParamType::Path, Value::Str(raw)) => Some(PathOrigin::new(raw, PathRule::CurrentDir)),
                    _ => None,
                };
                Ok((resolve_path(v, ty, cwd), origin))
            }
            Err(e) => Err(Diagnostic::error("E0005", format!("`--set {}`: {e}", self.texts[o.index])).with_primary(
                SourceId::Override(o.index),
                o.value_span.clone(),
                format!("expected {}", ty.name()),
            )),
        })
    }

    /// An E0012 for every override no graph took. `known` lists the parameters one can set, as
    /// `--set` spells them, for the suggestion.
    pub(crate) fn untaken(&self, graph: &str, known: &[String]) -> Vec<Diagnostic> {
        let mut diags = Vec::new();
        for o in self.items.iter().filter(|o| !o.taken) {
            let full = &self.texts[o.index];
            let src = SourceId::Override(o.index);
            let mut diag = Diagnostic::error("E0012", format!("graph `{graph}` has no parameter `{full}`")).with_primary(
                src,
                0..full.len(),
                "unknown parameter",
            );
            if let Some(s) = did_you_mean(full, known.iter().map(String::as_str)) {
                diag = diag.with_help(format!("did you mean `{s}`?"));
            } else if known.is_empty() {
                diag = diag.with_note("this graph declares no parameters");
            } else {
                diag = diag.with_note(format!("its parameters are: {}", known.join(", ")));
            }
            if !o.path.is_empty() {
                diag = diag.with_note("`a.b.name` names the parameter `name` of the graph used as `b` inside the graph used as `a`");
            }
            diags.push(diag);
        }
        diags
    }
}

/// An override's text as a value of the declared type; strings may be written without quotes.
fn parse_override(raw: &str, ty: &ParamType) -> Result<Value, String> {
    let parsed = crate::dsl::spanned::parse(raw).ok().and_then(|v| literal(&v.value));
    let stringy = matches!(ty, ParamType::Str | ParamType::Path | ParamType::Choice { .. });
    match parsed {
        Some(Value::Str(s)) if stringy => ty.coerce(&Value::Str(s)),
        _ if stringy => ty.coerce(&Value::Str(raw.to_string())),
        Some(v) => ty.coerce(&v),
        None => Err(format!("`{raw}` is not a valid {}", ty.name())),
    }
}
