//! `summary_report`: the batch summary page: the metrics table and predicted against true values
//! on log axes.

use std::fmt::Write as _;
use std::path::Path;

use crate::artifacts::types;
use n2p_engine::{Determinism, NodeError, NodeKind, NodeSchema, ParamType, Value, kind_params};
use n2p_engine::{NodeContext, Outputs};

use crate::html::esc;

/// What must be escaped in one segment of a relative URL (an object's name in a link).
const URL_SEGMENT: &percent_encoding::AsciiSet = &percent_encoding::CONTROLS
    .add(b' ')
    .add(b'"')
    .add(b'#')
    .add(b'%')
    .add(b'<')
    .add(b'>')
    .add(b'?')
    .add(b'`')
    .add(b'{')
    .add(b'}')
    .add(b'/')
    .add(b'\\');

/// The batch summary page: the metrics table and predicted against true values on log axes.
/// `link` is a relative address pattern for each object's own page (`{object}/report.html`), or
/// empty for none.
pub fn summary_html(m: &crate::artifacts::Metrics, link: &str) -> String {
    let num = |v: f64, digits: usize| if v.is_finite() { format!("{v:.digits$}") } else { "-".to_string() };
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=utf-8><title>n2p: {p} over {n} objects</title><style>body{{font:14px system-ui,sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}td:first-child{{text-align:left}}</style></head><body><h1>{p}: {n} objects</h1>",
        p = esc(&m.property),
        n = m.count
    );
    let _ = write!(
        h,
        "<table><tr><th>metric</th><th>value</th></tr><tr><td>ADE</td><td>{} {}</td></tr><tr><td>ALDE</td><td>{}</td></tr><tr><td>APE</td><td>{}</td></tr><tr><td>MnRE</td><td>{}</td></tr><tr><td>coverage (truth in range)</td><td>{}</td></tr><tr><td>mean log10 width</td><td>{}</td></tr><tr><td>interval score (log10, alpha {})</td><td>{}</td></tr>",
        num(m.ade, 4),
        esc(&m.unit),
        num(m.alde, 4),
        num(m.ape, 4),
        num(m.mnre, 4),
        num(m.coverage, 3),
        num(m.log10_width, 3),
        m.interval_alpha,
        num(m.interval_score, 3)
    );
    if let Some(g) = m.geometry {
        let _ = write!(
            h,
            "<tr><td>median |area error| ({n} objects)</td><td>{}</td></tr><tr><td>median |enclosed volume error|</td><td>{}</td></tr><tr><td>median |material volume error|</td><td>{}</td></tr><tr><td>geometry's share of the ALDE</td><td>{}</td></tr>",
            num(g.median_abs_area_error, 3),
            num(g.median_abs_enclosed_volume_error, 3),
            num(g.median_abs_material_volume_error, 3),
            num(g.geometry_alde, 4),
            n = g.count
        );
    }
    h.push_str("</table>");
    let object_cell = |o: Option<&str>| match (o, link.is_empty()) {
        (Some(name), false) => {
            let segment = percent_encoding::utf8_percent_encode(name, URL_SEGMENT).to_string();
            format!("<a href=\"{}\">{}</a>", esc(&link.replace("{object}", &segment)), esc(name))
        }
        (o, _) => esc(o.unwrap_or("-")),
    };
    h.push_str(&scatter_svg(m));
    h.push_str("<h2>Objects</h2><table><tr><th>object</th><th>truth</th><th>predicted</th><th>low</th><th>high</th><th>ADE</th><th>ALDE</th><th>APE</th><th>MnRE</th><th>in range</th><th>area error</th><th>enclosed error</th><th>geometry mass ratio</th></tr>");
    for o in &m.objects {
        let g = |f: fn(&crate::artifacts::GeometryErrors) -> f64| o.geometry.map_or("-".to_string(), |g| format!("{:.3}", f(&g)));
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            object_cell(o.object.as_deref()),
            o.truth,
            o.predicted,
            o.low,
            o.high,
            o.ade,
            o.alde,
            o.ape,
            o.mnre,
            if o.covered { "yes" } else { "no" },
            g(|g| g.area_error),
            g(|g| g.enclosed_volume_error),
            g(|g| g.geometry_mass_ratio)
        );
    }
    h.push_str("</table>");
    if !m.skipped.is_empty() {
        h.push_str("<h2>Not evaluated</h2><table><tr><th>object</th><th>why</th></tr>");
        for o in &m.skipped {
            let _ =
                write!(h, "<tr><td>{}</td><td style=\"text-align:left\">{}</td></tr>", object_cell(o.object.as_deref()), esc(&o.reason));
        }
        h.push_str("</table>");
    }
    h.push_str("</body></html>");
    h
}

/// Predicted against true on log-log axes, with the y = x line and each prediction's range.
pub fn scatter_svg(m: &crate::artifacts::Metrics) -> String {
    let (w, hgt, pad) = (420.0, 420.0, 50.0);
    let vals: Vec<f64> =
        m.objects.iter().flat_map(|o| [o.truth, o.predicted, o.low.max(1e-9), o.high.max(1e-9)]).filter(|v| *v > 0.0).collect();
    let (mut lo, mut hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if !(lo.is_finite() && hi.is_finite()) {
        return String::new();
    }
    lo = 10f64.powf(lo.log10().floor());
    hi = 10f64.powf(hi.log10().ceil().max(lo.log10() + 1.0));
    let x = |v: f64| pad + (v.max(lo).log10() - lo.log10()) / (hi.log10() - lo.log10()) * (w - 2.0 * pad);
    let y = |v: f64| hgt - pad - (v.max(lo).log10() - lo.log10()) / (hi.log10() - lo.log10()) * (hgt - 2.0 * pad);
    let mut s = format!(
        "<h2>Predicted against true ({}, log axes)</h2><svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{hgt}\" style=\"border:1px solid #ccc\">",
        esc(&m.unit)
    );
    let _ = write!(s, "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#999\" stroke-dasharray=\"4\"/>", x(lo), y(lo), x(hi), y(hi));
    let mut d = lo;
    while d <= hi * 1.0001 {
        let _ = write!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\" text-anchor=\"middle\">{d}</text><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\" text-anchor=\"end\">{d}</text>",
            x(d),
            hgt - pad + 14.0,
            pad - 4.0,
            y(d) + 3.0
        );
        d *= 10.0;
    }
    let _ = write!(
        s,
        "<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\">true</text><text x=\"14\" y=\"{}\" font-size=\"12\" transform=\"rotate(-90 14 {})\" text-anchor=\"middle\">predicted</text>",
        w / 2.0,
        hgt - 10.0,
        hgt / 2.0,
        hgt / 2.0
    );
    for o in &m.objects {
        let _ = write!(
            s,
            "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"#1f77b4\" stroke-opacity=\"0.4\"/><circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"#1f77b4\"><title>{}: {:.4} vs {:.4}</title></circle>",
            x(o.truth),
            y(o.low.max(lo)),
            x(o.truth),
            y(o.high.max(lo)),
            x(o.truth),
            y(o.predicted),
            esc(o.object.as_deref().unwrap_or("-")),
            o.predicted,
            o.truth
        );
    }
    s.push_str("</svg>");
    s
}

kind_params! {
    pub struct Params {
        /// the directory to write (created)
        dir: String = (ParamType::Path, None),
        /// each object's own page relative to the summary, `{object}` standing for its name (`{object}/report.html`); empty: no links
        links: String = (ParamType::Str, Some(Value::Str(String::new()))),
    }
}

pub struct Summary {
    schema: NodeSchema,
}

impl Summary {
    pub fn new() -> Self {
        let schema = NodeSchema::new(
            "summary_report",
            3,
            "Writes a batch's summary page (HTML): the metrics table, every object's row, and predicted against true values on log axes.",
        )
        .params::<Params>()
        .input("metrics", types::METRICS, "an `evaluate` node's metrics")
        .output("html", types::REPORT, "the summary page")
        .determinism(Determinism::Sink);
        Self { schema }
    }
}

impl Default for Summary {
    fn default() -> Self {
        Self::new()
    }
}

impl NodeKind for Summary {
    fn schema(&self) -> &NodeSchema {
        &self.schema
    }

    fn run(&self, ctx: &NodeContext<'_>) -> Result<Outputs, NodeError> {
        let p: Params = ctx.typed()?;
        let a = ctx.input("metrics")?;
        let m: crate::artifacts::Metrics =
            serde_json::from_slice(&a.bytes).map_err(|e| NodeError::failed(format!("metrics {}: {e}", a.digest.short())))?;
        let dir = Path::new(p.dir.as_str());
        std::fs::create_dir_all(dir).map_err(|e| NodeError::caused_by(format!("creating {}", dir.display()), e))?;
        let h = summary_html(&m, p.links.as_str());
        let path = dir.join("summary.html");
        ctx.write_file(&path, h.as_bytes())?;
        ctx.note(format!("wrote {}", path.display()));
        Ok(Outputs::from([("html".to_string(), h.into_bytes())]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifacts::ScalarRange;

    #[test]
    fn the_summary_plots_every_object_on_log_axes() {
        let r = |o: &str, lo: f64, hi: f64| ScalarRange {
            format: 1,
            property: "mass".into(),
            unit: "kg".into(),
            low: lo,
            high: hi,
            object: Some(o.into()),
            method: None,
            absent: None,
        };
        let pairs = vec![(r("a", 0.5, 1.5), r("a", 2.0, 2.0)), (r("b", 20.0, 40.0), r("b", 25.0, 25.0))];
        let m = crate::metrics::metrics(&pairs, 0.01, 100.0).expect("metrics");
        let h = summary_html(&m, "");
        assert_eq!(h.matches("<circle").count(), 2);
        assert!(h.contains(">0.1<") && h.contains(">100<"), "decades from 0.1 to 100 label the axes");
        assert!(h.contains("<td>a</td>") && h.contains("<td>b</td>"));
        // Links to each object's page, and the objects without ground truth listed.
        let absent = ScalarRange::absent("mass", "kg", Some("c d#1".into()), "scene `c d#1` has no ground-truth mass".into());
        let with_c = [pairs, vec![(r("c d#1", 1.0, 2.0), absent)]].concat();
        let m = crate::metrics::metrics(&with_c, 0.01, 100.0).expect("metrics");
        let h = summary_html(&m, "{object}/report.html");
        assert!(h.contains("<a href=\"a/report.html\">a</a>"), "{h}");
        // A name that is not URL-safe is encoded in the link, and written as-is in the text.
        assert!(h.contains("<a href=\"c%20d%231/report.html\">c d#1</a>"), "{h}");
        assert!(h.contains("Not evaluated") && h.contains("has no ground-truth mass"));
        assert_eq!(h.matches("<circle").count(), 2, "an object without a true value is not plotted");
    }
}
