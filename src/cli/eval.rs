//! `n2p eval`: a `metrics` artifact as a table, and as CSV or JSON files.

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::{CacheSpec, exit, load_blob};
use crate::output;

pub(crate) fn eval_command(cache: CacheSpec, digest: &str, csv: Option<PathBuf>, json: Option<PathBuf>) -> Result<u8> {
    let (d, bytes) = match load_blob(cache, digest)? {
        Ok(b) => b,
        Err(code) => return Ok(code),
    };
    let m: n2p_kinds::artifacts::Metrics = match serde_json::from_slice(&bytes) {
        Ok(m) => m,
        Err(e) => {
            output::eprint_line(&format!("error: artifact {} is not metrics: {e}", d.short()));
            return Ok(exit::ERROR);
        }
    };
    let names = m.objects.iter().filter_map(|o| o.object.as_ref()).chain(m.skipped.iter().filter_map(|o| o.object.as_ref()));
    let width = names.map(String::len).max().unwrap_or(6).max(6);
    println!(
        "{:<width$}  {:>10}  {:>10}  {:>22}  {:>9}  {:>6}  {:>6}  {:>6}",
        "object", "truth", "predicted", "range", "ADE", "ALDE", "APE", "MnRE"
    );
    for o in &m.objects {
        println!(
            "{:<width$}  {:>10.4}  {:>10.4}  {:>22}  {:>9.4}  {:>6.3}  {:>6.3}  {:>6.3}",
            o.object.as_deref().unwrap_or("-"),
            o.truth,
            o.predicted,
            format!("[{:.4}, {:.4}]", o.low, o.high),
            o.ade,
            o.alde,
            o.ape,
            o.mnre
        );
    }
    // No object evaluated: the means are undefined, shown as `-`.
    let mean = |v: f64, digits: usize| if v.is_finite() { format!("{v:.digits$}") } else { "-".to_string() };
    println!(
        "{:<width$}  {:>10}  {:>10}  {:>22}  {:>9}  {:>6}  {:>6}  {:>6}",
        format!("mean of {}", m.count),
        "",
        "",
        "",
        mean(m.ade, 4),
        mean(m.alde, 3),
        mean(m.ape, 3),
        mean(m.mnre, 3)
    );
    for s in &m.skipped {
        println!("{:<width$}  not evaluated: {}", s.object.as_deref().unwrap_or("-"), s.reason);
    }
    println!("({}; ADE in {})", m.property, m.unit);
    if let Some(p) = csv {
        std::fs::write(&p, n2p_kinds::metrics::metrics_csv(&m)).with_context(|| format!("writing {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    if let Some(p) = json {
        std::fs::write(&p, &bytes).with_context(|| format!("writing {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(exit::OK)
}
