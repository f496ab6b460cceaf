//! What a finished run prints: the summary line of counts and the results block (scalar
//! ranges with their units, metrics).

use n2p_engine::Digest;
use n2p_engine::events::Summary;

use crate::output;
use n2p_engine::store::Store;
use n2p_kinds::artifacts::types;

pub(crate) fn print_summary(s: &Summary, total: usize, store: &dyn Store) {
    let secs = output::human_ms(s.duration_ms);
    let remote = if s.cached_remote > 0 { format!(" ({} remote)", s.cached_remote) } else { String::new() };
    if s.ran == 0 && s.failed == 0 && s.skipped == 0 {
        eprintln!("nothing to do: all {total} nodes cached{remote} ({secs})");
    } else if s.ran == s.ran_unchanged && s.failed == 0 && s.skipped == 0 {
        let n = s.ran_unchanged;
        eprintln!(
            "nothing changed: all {total} nodes up to date; {n} volatile node{} re-read unchanged data ({secs})",
            if n == 1 { "" } else { "s" }
        );
    } else {
        eprintln!("ran {}, cached {}{remote}, failed {}, skipped {} of {total} nodes in {secs}", s.ran, s.cached, s.failed, s.skipped);
    }
    if s.left_out > 0 {
        eprintln!("left out {} nodes of other shards' foreach items", s.left_out);
    }
    if s.cancelled {
        eprintln!("interrupted: finished nodes are cached; run again to continue");
    }
    for (node, note) in &s.notes {
        eprintln!("note: {node}: {note}");
    }
    for f in &s.failures {
        eprintln!("error: node `{}` failed: {}", f.node, f.error);
        if let Some(h) = &f.help {
            eprintln!("  help: {h}");
        }
    }
    print_results(s, store);
    if !s.outputs.is_empty() {
        println!("outputs (in the cache at {}; `n2p cache cat DIGEST` prints one):", store.location());
        for (name, digests) in &s.outputs {
            let shown: Vec<String> = digests.iter().map(Digest::hex).collect();
            println!("  {name}: {}", if shown.is_empty() { "(not produced)".to_string() } else { shown.join(" ") });
        }
    }
    if let Some(t) = store.transfer() {
        let mean = if t.requests > 0 { t.request_micros as f64 / t.requests as f64 / 1000.0 } else { 0.0 };
        eprintln!(
            "remote cache {}: downloaded {} objects ({}), uploaded {} objects ({}), {} lookups, {} requests, mean {mean:.1} ms",
            t.location,
            t.downloaded_objects,
            super::human_bytes(t.downloaded_bytes),
            t.uploaded_objects,
            super::human_bytes(t.uploaded_bytes),
            t.lookups,
            t.requests
        );
    }
}

/// Records in the bucket this build could not use, in either output mode (stderr is not the
/// NDJSON stream): the user learns that another version shares the bucket, or that records go unsigned.
pub(crate) fn print_skipped_records(store: &dyn Store) {
    if let Some(t) = store.transfer()
        && t.skipped_records > 0
    {
        eprintln!(
            "remote cache {}: {} action records skipped, kept in place: written by another n2p version, or not signed with N2P_CACHE_SECRET (their nodes ran here)",
            t.location, t.skipped_records
        );
    }
}

/// The values a user ran the graph for: scalar ranges (a mass with its range, a ground truth) and
/// metrics, read back from the graph's outputs.
fn print_results(s: &Summary, store: &dyn Store) {
    // Only values are shown; a field or a point cloud is not read back (nor fetched from a bucket).
    let shown = [types::SCALAR_RANGE, types::METRICS, types::POINT_METRICS];
    let mut lines = Vec::new();
    for (name, digests) in &s.outputs {
        if !s.output_types.get(name).is_some_and(|t| shown.contains(t)) {
            continue;
        }
        for d in digests {
            let Ok(Some(bytes)) = store.get_blob(d) else { continue };
            let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes) else { continue };
            let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
            let unit = v.get("unit").and_then(|u| u.as_str()).unwrap_or("");
            let method = v.get("method").and_then(|m| m.as_str()).map(|m| format!("  ({m})")).unwrap_or_default();
            if let (Some(why), Some(_)) = (v.get("absent").and_then(|a| a.as_str()), v.get("property")) {
                lines.push(format!("  {name}: not known ({why})"));
            } else if let (Some(n), Some(_)) = (v.get("count").and_then(serde_json::Value::as_u64), v.get("unmatched")) {
                let pra = num("pra").map_or("-".to_string(), |p| format!("{p:.3}"));
                let mae = num("mean_abs_error").map_or("-".to_string(), sig);
                lines.push(format!("  {name}: PRA {pra}, mean absolute error {mae} {unit} over {n} true points"));
            } else if let (Some(lo), Some(hi), Some(_)) = (num("low"), num("high"), v.get("property")) {
                if (hi - lo).abs() <= 1e-12 * hi.abs().max(1.0) {
                    lines.push(format!("  {name}: {} {unit}{method}", sig(lo)));
                } else {
                    lines.push(format!("  {name}: {} {unit} [{} .. {}]{method}", sig((lo + hi) / 2.0), sig(lo), sig(hi)));
                }
            } else if let (Some(n), Some(_)) = (v.get("count").and_then(serde_json::Value::as_u64), v.get("objects")) {
                let skipped = v.get("skipped").and_then(|s| s.as_array()).map_or(0, Vec::len);
                let without = match skipped {
                    0 => String::new(),
                    1 => " (1 object without ground truth skipped)".to_string(),
                    k => format!(" ({k} objects without ground truth skipped)"),
                };
                if let (Some(ade), Some(alde), Some(ape), Some(mnre), true) = (num("ade"), num("alde"), num("ape"), num("mnre"), n > 0) {
                    let plural = if n == 1 { "" } else { "s" };
                    lines.push(format!(
                        "  {name}: ADE {} {unit}, ALDE {alde:.3}, APE {ape:.3}, MnRE {mnre:.3} over {n} object{plural}{without}",
                        sig(ade)
                    ));
                } else {
                    lines.push(format!("  {name}: nothing evaluated{without}"));
                }
            }
        }
    }
    if !lines.is_empty() {
        println!("results:");
        lines.iter().for_each(|l| println!("{l}"));
    }
}

/// Four significant figures.
fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}
