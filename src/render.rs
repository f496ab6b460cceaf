//! Renders engine diagnostics like rustc, with codespan-reporting.

use codespan_reporting::diagnostic::{Diagnostic as CsDiagnostic, Label as CsLabel, LabelStyle, Severity as CsSeverity};
use codespan_reporting::files::SimpleFiles;
use codespan_reporting::term::termcolor::{ColorChoice, NoColor, StandardStream, WriteColor};
use codespan_reporting::term::{self, Config};
use n2p_engine::diag::{Diagnostic, Severity, SourceFile, SourceId};

/// Renders to a string without colour (for tests and `--json`).
/// `used`: the graph files the graph uses, named by the path diagnostics give them.
pub fn to_string(graph: &SourceFile, overrides: &[SourceFile], used: &[SourceFile], diags: &[Diagnostic]) -> String {
    let mut w = NoColor::new(Vec::new());
    emit(&mut w, graph, overrides, used, diags);
    String::from_utf8_lossy(&w.into_inner()).into_owned()
}

/// Renders to stderr, coloured when it is a terminal.
pub fn to_stderr(graph: &SourceFile, overrides: &[SourceFile], used: &[SourceFile], diags: &[Diagnostic]) {
    let choice = if std::io::IsTerminal::is_terminal(&std::io::stderr()) && std::env::var_os("NO_COLOR").is_none() {
        ColorChoice::Auto
    } else {
        ColorChoice::Never
    };
    let mut w = StandardStream::stderr(choice);
    emit(&mut w, graph, overrides, used, diags);
}

/// A used graph file's path as the user would write it: relative to the working directory when
/// it lies below it.
fn shown_path(path: &str) -> String {
    let cwd = std::env::current_dir().ok();
    cwd.and_then(|c| std::path::Path::new(path).strip_prefix(c).ok().map(|p| p.display().to_string())).unwrap_or_else(|| path.to_string())
}

fn emit(w: &mut dyn WriteColor, graph: &SourceFile, overrides: &[SourceFile], used: &[SourceFile], diags: &[Diagnostic]) {
    let mut files = SimpleFiles::new();
    let graph_id = files.add(graph.name.clone(), graph.text.to_string());
    let override_ids: Vec<usize> = overrides.iter().map(|o| files.add(o.name.clone(), o.text.to_string())).collect();
    let used_ids: std::collections::HashMap<&str, usize> =
        used.iter().map(|u| (u.name.as_str(), files.add(shown_path(&u.name), u.text.to_string()))).collect();
    let config = Config::default();
    for d in diags {
        let severity = match d.severity {
            Severity::Error => CsSeverity::Error,
            Severity::Warning => CsSeverity::Warning,
        };
        let labels = d
            .labels
            .iter()
            .map(|l| {
                let file = match &l.source {
                    SourceId::Graph => graph_id,
                    SourceId::Override(i) => override_ids.get(*i).copied().unwrap_or(graph_id),
                    SourceId::File(path) => used_ids.get(&**path).copied().unwrap_or(graph_id),
                };
                let style = if l.primary { LabelStyle::Primary } else { LabelStyle::Secondary };
                CsLabel::new(style, file, l.span.clone()).with_message(l.message.clone())
            })
            .collect();
        let mut notes: Vec<String> = d.notes.iter().filter(|n| !n.is_empty()).cloned().collect();
        if let Some(h) = &d.help {
            notes.push(format!("help: {h}"));
        }
        let cs = CsDiagnostic::new(severity).with_code(d.code).with_message(d.message.clone()).with_labels(labels).with_notes(notes);
        // A rendering failure (a span past the end of a file) falls back to the plain message.
        if term::emit(w, &config, &files, &cs).is_err() {
            let _ = writeln!(w, "{d}");
        }
    }
}
