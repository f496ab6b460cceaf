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
}
