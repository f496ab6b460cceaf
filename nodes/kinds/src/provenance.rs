//! A run's provenance: the HTML section `n2p report` adds to each report page (every node's
//! status, key, parameters and outputs), and the same as `provenance.json`. Plain data in and
//! out, no printing: `n2p report` writes what this returns.

use std::collections::BTreeMap;

use crate::html::esc_text;
use n2p_engine::store::{NodeRunRecord, NodeStatus, RunRecord};

/// The node's kind, `?` for a node without key components (one that never got a key).
fn kind(n: &NodeRunRecord) -> &str {
    n.components.as_ref().map(|c| c.kind.as_str()).unwrap_or("?")
}

/// The `Run provenance` section of `run`, the latest run of `graph`, made by n2p `version`.
pub fn section(graph: &str, version: &str, run: &RunRecord) -> String {
    let mut rows = String::new();
    for n in &run.nodes {
        let params: Vec<String> =
            n.components.as_ref().map(|c| c.params.iter().map(|(k, v)| format!("{k} = {v}")).collect()).unwrap_or_default();
        let outputs: Vec<String> = n.outputs.iter().map(|(k, d)| format!("{k}: {}", d.short())).collect();
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{:?}</td><td><code>{}</code></td><td>{}</td><td><code>{}</code></td></tr>",
            esc_text(&n.id),
            esc_text(kind(n)),
            n.status,
            n.key.map(|k| k.short()).unwrap_or_default(),
            esc_text(&params.join(", ")),
            esc_text(&outputs.join(" "))
        ));
    }
    let cached = run.nodes.iter().filter(|n| n.status == NodeStatus::Cached).count();
    format!(
        "<h2>Run provenance</h2><p>graph <b>{}</b>, n2p {}, finished at unix time {}; {} of {} nodes were cached. Model and plugin digests are the outputs of the <code>clip_model</code>, <code>text_model</code> and <code>plugin</code> nodes.</p><table><tr><th>node</th><th>kind</th><th>status</th><th>key</th><th>parameters</th><th>outputs</th></tr>{rows}</table>",
        esc_text(graph),
        version,
        run.finished_unix,
        cached,
        run.nodes.len()
    )
}

/// `page` with `section` added at the end of its body.
pub fn add_section(page: &str, section: &str) -> String {
    match page.rfind("</body>") {
        Some(i) => format!("{}{section}{}", &page[..i], &page[i..]),
        None => format!("{page}{section}"),
    }
}

/// `provenance.json`: the graph, when the run finished, and each node's kind, status, key,
/// parameters, outputs and why it ran.
pub fn json(graph: &str, run: &RunRecord) -> Result<Vec<u8>, String> {
    let nodes: Vec<serde_json::Value> = run
        .nodes
        .iter()
        .map(|n| {
            serde_json::json!({
                "node": n.id, "kind": kind(n), "status": format!("{:?}", n.status), "key": n.key.map(|k| k.hex()),
                "params": n.components.as_ref().map(|c| serde_json::to_value(&c.params).unwrap_or_default()),
                "outputs": n.outputs.iter().map(|(k, d)| (k.clone(), d.hex())).collect::<BTreeMap<_, _>>(),
                "reason": n.reason,
            })
        })
        .collect();
    serde_json::to_vec_pretty(&serde_json::json!({ "graph": graph, "finished_unix": run.finished_unix, "nodes": nodes }))
        .map_err(|e| format!("writing the provenance of graph `{graph}` as JSON: {e}"))
}
