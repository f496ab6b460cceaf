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
    let pct = |v: f64| if v.is_finite() { format!("{:+.1}%", 100.0 * v) } else { "-".to_string() };
    println!(
        "{:<width$}  {:>10}  {:>10}  {:>22}  {:>9}  {:>6}  {:>6}  {:>6}  {:>2}  {:>5}  {:>6}  {:>8}  {:>8}  {:>8}",
        "object", "truth", "predicted", "range", "ADE", "ALDE", "APE", "MnRE", "in", "width", "IS", "area", "enclosed", "geom m"
    );
    for o in &m.objects {
        let (area, enclosed, geometry_mass) = o.geometry.map_or(("-".into(), "-".into(), "-".into()), |g| {
            (pct(g.area_error), pct(g.enclosed_volume_error), format!("{:.3}x", g.geometry_mass_ratio))
        });
        println!(
            "{:<width$}  {:>10.4}  {:>10.4}  {:>22}  {:>9.4}  {:>6.3}  {:>6.3}  {:>6.3}  {:>2}  {:>5.2}  {:>6.2}  {:>8}  {:>8}  {:>8}",
            o.object.as_deref().unwrap_or("-"),
            o.truth,
            o.predicted,
            format!("[{:.4}, {:.4}]", o.low, o.high),
            o.ade,
            o.alde,
            o.ape,
            o.mnre,
            if o.covered { "y" } else { "n" },
            o.log10_width,
            o.interval_score,
            area,
            enclosed,
            geometry_mass
        );
    }
    // No object evaluated: the means are undefined, shown as `-`.
    let mean = |v: f64, digits: usize| if v.is_finite() { format!("{v:.digits$}") } else { "-".to_string() };
    println!(
        "{:<width$}  {:>10}  {:>10}  {:>22}  {:>9}  {:>6}  {:>6}  {:>6}  {:>2}  {:>5}  {:>6}",
        format!("mean of {}", m.count),
        "",
        "",
        "",
        mean(m.ade, 4),
        mean(m.alde, 3),
        mean(m.ape, 3),
        mean(m.mnre, 3),
        "",
        mean(m.log10_width, 2),
        mean(m.interval_score, 2)
    );
    for s in &m.skipped {
        println!("{:<width$}  not evaluated: {}", s.object.as_deref().unwrap_or("-"), s.reason);
    }
    println!(
        "coverage {} (the truth inside the range), mean log10 width {}, interval score {} (log10, alpha {})",
        mean(m.coverage, 3),
        mean(m.log10_width, 3),
        mean(m.interval_score, 3),
        m.interval_alpha
    );
    if let Some(g) = m.geometry {
        println!(
            "geometry over {} objects: median |area error| {}, median |enclosed volume error| {}, median |material volume error| {}; mean |ln geometry mass ratio| {} (the geometry's share of the ALDE {})",
            g.count,
            pct(g.median_abs_area_error),
            pct(g.median_abs_enclosed_volume_error),
            pct(g.median_abs_material_volume_error),
            mean(g.geometry_alde, 3),
            mean(m.alde, 3)
        );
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
