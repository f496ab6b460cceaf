//! A graph's effective parameters: its defaults, then the `--set` overrides (RON values, strings
//! unquoted), each path made absolute by its rule (docs/dsl.md) with its origin kept.

use std::collections::BTreeMap;

use crate::diag::{Diagnostic, SourceFile, SourceId, did_you_mean};
use crate::dsl::GraphFile;
use crate::dsl::ast::literal;
use crate::paths::{PathDirs, PathOrigin, PathRule, resolve_path};
use crate::value::{ParamType, Value};

/// Where each path parameter of the graph came from, by name.
pub(crate) type Origins = BTreeMap<String, PathOrigin>;

/// Effective graph parameters: defaults, then `--set` overrides, with their path origins.
pub(crate) fn graph_params(
    file: &GraphFile,
    overrides: &[SourceFile],
    dirs: &PathDirs,
) -> (BTreeMap<String, Value>, Origins, Vec<Diagnostic>) {
    let base_dir = dirs.graph.as_path();
    let mut diags = Vec::new();
    let mut values = BTreeMap::new();
    let mut origins = Origins::new();
    for p in &file.params {
        if let Some(d) = &p.default {
            match literal(&d.value).ok_or_else(|| "a default must be a literal".to_string()).and_then(|v| p.ty.coerce(&v)) {
                Ok(v) => {
                    if let (ParamType::Path, Value::Str(raw)) = (&p.ty, &v) {
                        origins.insert(p.name.value.clone(), PathOrigin::new(raw, PathRule::GraphDir));
                    }
                    values.insert(p.name.value.clone(), resolve_path(v, &p.ty, base_dir));
                }
                Err(e) => diags.push(
                    Diagnostic::error("E0005", format!("default of graph parameter `{}` is invalid: {e}", p.name.value))
                        .at(d.span.clone(), format!("expected {}", p.ty.name())),
                ),
            }
        }
    }
    for (i, o) in overrides.iter().enumerate() {
        let src = SourceId::Override(i);
        let text: &str = &o.text;
        let Some((name, raw)) = text.split_once('=') else {
            diags.push(Diagnostic::error("E0012", format!("`--set {text}` is not of the form name=value")).with_primary(
                src,
                0..text.len(),
                "expected name=value",
            ));
            continue;
        };
        let name_span = 0..name.len();
        let value_span = name.len() + 1..text.len();
        let Some(decl) = file.params.iter().find(|p| p.name.value == name) else {
            let mut diag = Diagnostic::error("E0012", format!("graph `{}` has no parameter `{name}`", file.name.value)).with_primary(
                src,
                name_span,
                "unknown parameter",
            );
            if let Some(s) = did_you_mean(name, file.params.iter().map(|p| p.name.value.as_str())) {
                diag = diag.with_help(format!("did you mean `{s}`?"));
            } else if file.params.is_empty() {
                diag = diag.with_note("this graph declares no parameters");
            } else {
                let names: Vec<&str> = file.params.iter().map(|p| p.name.value.as_str()).collect();
                diag = diag.with_note(format!("its parameters are: {}", names.join(", ")));
            }
            diags.push(diag);
            continue;
        };
        match parse_override(raw, &decl.ty) {
            Ok(v) => {
                if let (ParamType::Path, Value::Str(raw)) = (&decl.ty, &v) {
                    origins.insert(name.to_string(), PathOrigin::new(raw, PathRule::CurrentDir));
                }
                values.insert(name.to_string(), resolve_path(v, &decl.ty, &dirs.cwd));
            }
            Err(e) => diags.push(Diagnostic::error("E0005", format!("`--set {name}`: {e}")).with_primary(
                src,
                value_span,
                format!("expected {}", decl.ty.name()),
            )),
        }
    }
    (values, origins, diags)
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
