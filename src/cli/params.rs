//! `n2p graph params`: the parameters `--set name=..` reaches in a graph, with their values.

use std::path::Path;

use n2p_engine::graph::ResolvedGraph;

/// One line per parameter: name, type, value, where it is declared when not in the graph run,
/// and what it means.
pub(crate) fn print_params(g: &ResolvedGraph) {
    use std::io::Write;
    let cwd = std::env::current_dir().unwrap_or_default();
    let mut out = std::io::stdout().lock();
    let width = g.params.iter().map(|p| p.name.len()).max().unwrap_or(4);
    for p in &g.params {
        let from = if p.declared_in.is_empty() {
            String::new()
        } else {
            let shown = Path::new(&p.declared_in).strip_prefix(&cwd).map_or(p.declared_in.clone(), |r| r.display().to_string());
            format!("  [{shown}]")
        };
        // A closed pipe (`| head`) ends the listing, not the process with a panic.
        if writeln!(out, "{:<width$}  {} = {}{from}", p.name, p.ty, p.value).is_err() {
            return;
        }
        if !p.doc.is_empty() && writeln!(out, "{:<width$}    {}", "", p.doc).is_err() {
            return;
        }
    }
    print_graph_args(g, &cwd, &mut out);
}

/// The graph arguments, after the parameters: the file bound to each, by use path.
fn print_graph_args(g: &ResolvedGraph, cwd: &Path, out: &mut impl std::io::Write) {
    if g.graph_args.is_empty() {
        return;
    }
    let relative = |p: &str| Path::new(p).strip_prefix(cwd).map_or(p.to_string(), |r| r.display().to_string());
    let width = g.graph_args.iter().map(|a| a.path.len()).max().unwrap_or(4);
    if writeln!(out, "\ngraph arguments (bound where the graph is used: `graphs: {{ .. }}`; never by --set):").is_err() {
        return;
    }
    for a in &g.graph_args {
        let from = if a.declared_in.is_empty() { String::new() } else { format!("  [{}]", relative(&a.declared_in)) };
        if writeln!(out, "{:<width$}  graph = {}{from}", a.path, relative(&a.file)).is_err() {
            return;
        }
        if !a.doc.is_empty() && writeln!(out, "{:<width$}    {}", "", a.doc).is_err() {
            return;
        }
    }
}
