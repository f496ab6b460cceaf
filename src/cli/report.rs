//! `n2p report`: the report pages of a graph's latest run, each with the run's provenance
//! added, and `provenance.json`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use n2p_engine::diag::SourceFile;
use n2p_engine::store::{LockMode, NodeRunRecord};
use n2p_engine::{Digest, Registry};

use super::{CacheSpec, exit, open_store};
use crate::{output, render};
use n2p_kinds::provenance;

/// The artifact type of a report page: a node whose kind has an output of this type is a
/// report node, whatever its kind is called.
const REPORT_TYPE: n2p_engine::ArtifactType = n2p_kinds::artifacts::types::REPORT;

pub(crate) fn report_command(cache: CacheSpec, graph: &str, out: Option<PathBuf>, registry: &Registry) -> Result<u8> {
    let name = if graph.ends_with(".ron") && Path::new(graph).is_file() {
        match graph_name(graph)? {
            Ok(n) => n,
            Err(code) => return Ok(code),
        }
    } else {
        graph.to_string()
    };
    let store = open_store(cache, LockMode::Shared)?;
    let Some(run) = store.get_run(&name)? else {
        output::eprint_line(&format!("error: graph `{name}` has not run with the cache at {}; run it first", store.location()));
        return Ok(exit::ERROR);
    };
    let out = out.unwrap_or_else(|| PathBuf::from("report").join(&name));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let section = provenance::section(&name, env!("CARGO_PKG_VERSION"), &run);
    let mut written = Vec::new();
    for n in &run.nodes {
        let Some(d) = report_page(registry, n) else { continue };
        let Some(bytes) = store.get_blob(d)? else { continue };
        let page = provenance::add_section(&String::from_utf8_lossy(&bytes), &section);
        let mut file = report_page_path(&out, &n.id, n.group.as_deref());
        if written.contains(&file) {
            // Two report nodes of one item with the same name (in different used graphs).
            file = report_page_path(&out, &n.id.replace('/', "_"), n.group.as_deref());
        }
        if let Some(dir) = file.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::write(&file, page).with_context(|| format!("writing {}", file.display()))?;
        written.push(file);
    }
    let json = out.join("provenance.json");
    let bytes = provenance::json(&name, &run).map_err(anyhow::Error::msg)?;
    std::fs::write(&json, bytes).with_context(|| format!("writing {}", json.display()))?;
    if written.is_empty() {
        println!("graph `{name}` has no report node in its latest run; wrote {}", json.display());
    } else {
        for w in &written {
            println!("wrote {}", w.display());
        }
        println!("wrote {}", json.display());
    }
    Ok(exit::OK)
}

/// The name a graph file gives its graph, or the exit code after showing why the file does
/// not parse.
fn graph_name(file: &str) -> Result<Result<String, u8>> {
    let text = std::fs::read_to_string(file).with_context(|| format!("reading {file}"))?;
    let source = SourceFile::new(file, text);
    match n2p_engine::dsl::parse_graph(&source) {
        Ok(g) => Ok(Ok(g.name.value)),
        Err(diags) => {
            render::to_stderr(&source, &[], &[], &diags);
            let n = diags.len();
            output::eprint_line(&format!("error: cannot tell which graph {file} names: it has {n} error{}", if n == 1 { "" } else { "s" }));
            Ok(Err(exit::GRAPH_ERROR))
        }
    }
}

/// The page a report node of the run made: its output on the first port of its kind's schema
/// with type [`REPORT_TYPE`] that it produced. `None` for every other node, for a node without
/// key components, and for a kind this registry does not have.
fn report_page<'a>(registry: &Registry, node: &'a NodeRunRecord) -> Option<&'a Digest> {
    let kind = node.components.as_ref()?.kind.as_str();
    let schema = registry.get(kind)?.schema();
    schema.outputs.iter().filter(|p| p.ty == REPORT_TYPE).find_map(|p| node.outputs.get(&p.name))
}

/// Where `n2p report` writes a report node's page: `<node>.html`, named by the last segment of
/// its id (a node inlined from a used graph, `mass/report`, is `report.html`), and for a node of a
/// foreach item (`group` `each/<item>`) `<item>/<node>.html`, the layout the summary page links to
/// (so an item keeps its name; only what would leave the directory is replaced).
fn report_page_path(out: &Path, node_id: &str, group: Option<&str>) -> PathBuf {
    let safe = |s: &str| -> String {
        let t: String = s.chars().map(|c| if c == '/' || c == '\\' || c.is_control() { '_' } else { c }).collect();
        if t.trim_matches('.').is_empty() { "_".to_string() } else { t }
    };
    let name = node_id.rsplit('/').next().unwrap_or(node_id);
    match group.and_then(|g| g.rsplit('/').next()) {
        Some(item) => out.join(safe(item)).join(format!("{}.html", safe(name))),
        None => out.join(format!("{}.html", safe(name))),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::sync::Arc;

    use n2p_engine::key::KeyComponents;
    use n2p_engine::store::NodeStatus;
    use n2p_engine::{ArtifactType, NodeContext, NodeError, NodeKind, NodeSchema, Outputs};

    use super::*;

    struct Fake(NodeSchema);

    impl NodeKind for Fake {
        fn schema(&self) -> &NodeSchema {
            &self.0
        }
        fn run(&self, _: &NodeContext<'_>) -> std::result::Result<Outputs, NodeError> {
            Ok(Outputs::new())
        }
    }

    fn node(kind: Option<&str>, outputs: &[(&str, Digest)]) -> NodeRunRecord {
        NodeRunRecord {
            id: "n".into(),
            status: NodeStatus::Ran,
            key: None,
            components: kind.map(|k| KeyComponents::new(&NodeSchema::new(k, 1, ""), &BTreeMap::new(), BTreeMap::new())),
            outputs: outputs.iter().map(|(p, d)| (p.to_string(), *d)).collect(),
            reason: String::new(),
            changes: Vec::new(),
            group: None,
        }
    }

    #[test]
    fn report_nodes_are_chosen_by_the_type_of_their_outputs() {
        let (report, text) = (REPORT_TYPE, ArtifactType::known("text"));
        let mut registry = Registry::new();
        let pages = NodeSchema::new("pages", 1, "").output("data", text.clone(), "").output("page", report, "");
        // Called `report`, but makes no report.
        let misnamed = NodeSchema::new("report", 1, "").output("html", text, "");
        for s in [pages, misnamed] {
            registry.register(Arc::new(Fake(s))).expect("registering a test kind");
        }
        let (a, b) = (Digest::of(b"a"), Digest::of(b"b"));
        assert_eq!(report_page(&registry, &node(Some("pages"), &[("data", a), ("page", b)])), Some(&b));
        assert_eq!(report_page(&registry, &node(Some("pages"), &[("data", a)])), None);
        assert_eq!(report_page(&registry, &node(Some("report"), &[("html", a)])), None);
        assert_eq!(report_page(&registry, &node(Some("summary_report"), &[("html", a)])), None);
        assert_eq!(report_page(&registry, &node(None, &[("page", a)])), None);
    }

    #[test]
    fn report_pages_of_foreach_items_go_in_a_folder_per_item() {
        let out = Path::new("/r");
        assert_eq!(report_page_path(out, "report", None), PathBuf::from("/r/report.html"));
        assert_eq!(report_page_path(out, "mass/report", None), PathBuf::from("/r/report.html"));
        assert_eq!(report_page_path(out, "each/MUG SYN/mass/report", Some("each/MUG SYN")), PathBuf::from("/r/MUG SYN/report.html"));
        assert_eq!(report_page_path(out, "each/../report", Some("each/..")), PathBuf::from("/r/_/report.html"));
    }
}
