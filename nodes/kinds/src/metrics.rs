//! The paper's metrics (REFERENCE section 5) over predicted and true values, and PRA.
//! ADE = |m - m̂|, ALDE = |ln m - ln m̂|, APE = |m - m̂| / m, MnRE = min(m/m̂, m̂/m), averaged over
//! objects; predictions are the centres of their ranges, clamped (mass: [0.01, 100] kg).

use crate::artifacts::{Geometry, GeometryErrors, GeometrySummary, Metrics, ObjectMetrics, SkippedObject};

use crate::artifacts::ScalarRange;

/// Pairwise relationship accuracy: over all pairs of points whose measured values differ, the
/// fraction whose predicted order agrees (a predicted tie counts as disagreeing). `None` without
/// such pairs.
pub fn pra(predicted: &[f64], measured: &[f64]) -> Option<f64> {
    let (mut pairs, mut right) = (0u64, 0u64);
    for i in 0..measured.len().min(predicted.len()) {
        for j in i + 1..measured.len().min(predicted.len()) {
            let m = measured[i] - measured[j];
            if m == 0.0 {
                continue;
            }
            pairs += 1;
            let p = predicted[i] - predicted[j];
            right += u64::from(p != 0.0 && (p > 0.0) == (m > 0.0));
        }
    }
    (pairs > 0).then(|| right as f64 / pairs as f64)
}

/// Per-object rows, the objects not evaluated (with why, in `note`) and the means as CSV; an
/// undefined mean (no object evaluated) is an empty cell. Geometry columns are empty for
/// objects without a measured geometry and its truth.
pub fn metrics_csv(m: &Metrics) -> String {
    let quote = |t: &str| format!("\"{}\"", t.replace('"', "'"));
    let num = |v: f64| if v.is_finite() { v.to_string() } else { String::new() };
    let mut s = format!(
        "object,truth_{u},predicted_{u},low_{u},high_{u},ade_{u},alde,ape,mnre,covered,log10_width,interval_score,area_error,enclosed_volume_error,material_volume_error,geometry_mass_ratio,note\n",
        u = m.unit.replace('/', "_per_")
    );
    for o in &m.objects {
        let name = quote(o.object.as_deref().unwrap_or_default());
        let g = o.geometry.map_or(",,,".to_string(), |g| {
            format!("{},{},{},{}", g.area_error, g.enclosed_volume_error, g.material_volume_error, g.geometry_mass_ratio)
        });
        s.push_str(&format!(
            "{name},{},{},{},{},{},{},{},{},{},{},{},{g},\n",
            o.truth, o.predicted, o.low, o.high, o.ade, o.alde, o.ape, o.mnre, o.covered, o.log10_width, o.interval_score
        ));
    }
    for o in &m.skipped {
        s.push_str(&format!(
            "{},,,,,,,,,,,,,,,,{}\n",
            quote(o.object.as_deref().unwrap_or_default()),
            quote(&format!("not evaluated: {}", o.reason))
        ));
    }
    let g = m.geometry.map_or(",,,".to_string(), |g| {
        format!(
            "{},{},{},{}",
            num(g.median_abs_area_error),
            num(g.median_abs_enclosed_volume_error),
            num(g.median_abs_material_volume_error),
            num(g.geometry_alde)
        )
    });
    s.push_str(&format!(
        "\"mean ({} objects)\",,,,,{},{},{},{},{},{},{},{g},\"geometry columns: median absolute errors and the geometry's mean |ln| mass ratio\"\n",
        m.count,
        num(m.ade),
        num(m.alde),
        num(m.ape),
        num(m.mnre),
        num(m.coverage),
        num(m.log10_width),
        num(m.interval_score)
    ));
    s
}

/// How predictions are scored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricOptions {
    /// Predictions (and their ranges) are clamped to `[clamp_low, clamp_high]`.
    pub clamp_low: f64,
    pub clamp_high: f64,
    /// The interval score's alpha: ranges are scored as meant to hold the truth with
    /// probability `1 - alpha`.
    pub alpha: f64,
}

/// The interval score's default: ranges meant to hold the truth 80% of the time.
pub const INTERVAL_ALPHA: f64 = 0.2;

/// Winkler's interval score of `[low, high]` for a truth `y` at level `1 - alpha` (Gneiting and
/// Raftery 2007, eq. 43): the width plus `2 / alpha` times the distance by which the truth
/// falls outside. Lower is better; a wider range is not free.
pub fn interval_score(low: f64, high: f64, y: f64, alpha: f64) -> f64 {
    let miss = if y < low {
        low - y
    } else if y > high {
        y - high
    } else {
        0.0
    };
    (high - low) + 2.0 / alpha * miss
}

/// Metrics of predictions against truths, pairwise in order. Predictions are clamped to
/// `[clamp_low, clamp_high]`; truths must be positive (ALDE and MnRE need it).
pub fn metrics(pairs: &[(ScalarRange, ScalarRange)], clamp_low: f64, clamp_high: f64) -> Result<Metrics, String> {
    metrics_with(pairs, &[], MetricOptions { clamp_low, clamp_high, alpha: INTERVAL_ALPHA })
}

/// [`metrics`], with the geometry errors where `geometry` holds (measured, true) pairs in the
/// same order as `pairs` (empty: none), and the interval score at `options.alpha`.
pub fn metrics_with(
    pairs: &[(ScalarRange, ScalarRange)],
    geometry: &[(Geometry, Geometry)],
    options: MetricOptions,
) -> Result<Metrics, String> {
    let MetricOptions { clamp_low, clamp_high, alpha } = options;
    if !geometry.is_empty() && geometry.len() != pairs.len() {
        return Err(format!(
            "{} geometry pairs for {} predictions: wire one per prediction, in the same order",
            geometry.len(),
            pairs.len()
        ));
    }
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(format!("the interval score's alpha {alpha} must lie strictly between 0 and 1"));
    }
    let mut objects = Vec::with_capacity(pairs.len());
    let mut skipped = Vec::new();
    for (i, (pred, truth)) in pairs.iter().enumerate() {
        if let Some(reason) = &pred.absent {
            return Err(format!("the prediction for {} has no value: {reason}", pred.object.as_deref().unwrap_or("an object")));
        }
        if let Some(reason) = &truth.absent {
            skipped.push(SkippedObject { object: pred.object.clone().or_else(|| truth.object.clone()), reason: reason.clone() });
            continue;
        }
        let m = truth.point();
        if !(m > 0.0 && m.is_finite()) {
            return Err(format!("true value {m} of {} must be positive and finite", truth.object.as_deref().unwrap_or("an object")));
        }
        let raw = pred.point();
        if !raw.is_finite() {
            return Err(format!("prediction for {} is not finite", pred.object.as_deref().unwrap_or("an object")));
        }
        let p = raw.clamp(clamp_low, clamp_high);
        let (lo, hi) = (pred.low.clamp(clamp_low, clamp_high), pred.high.clamp(clamp_low, clamp_high));
        objects.push(ObjectMetrics {
            object: pred.object.clone().or_else(|| truth.object.clone()),
            truth: m,
            predicted: p,
            low: pred.low,
            high: pred.high,
            ade: (m - p).abs(),
            alde: (m.ln() - p.ln()).abs(),
            ape: (m - p).abs() / m,
            mnre: (m / p).min(p / m),
            covered: lo <= m && m <= hi,
            log10_width: hi.log10() - lo.log10(),
            interval_score: interval_score(lo.log10(), hi.log10(), m.log10(), alpha),
            geometry: geometry.get(i).and_then(|(measured, true_)| geometry_errors(measured, true_, m)),
        });
    }
    let n = objects.len();
    let mean = |f: &dyn Fn(&ObjectMetrics) -> f64| {
        if n == 0 { f64::NAN } else { objects.iter().map(f).sum::<f64>() / n as f64 }
    };
    let (property, unit) = pairs.first().map_or((String::new(), String::new()), |(p, _)| (p.property.clone(), p.unit.clone()));
    let with_geometry: Vec<GeometryErrors> = objects.iter().filter_map(|o| o.geometry).collect();
    let summary = (!with_geometry.is_empty()).then(|| {
        let median_abs = |f: fn(&GeometryErrors) -> f64| median(with_geometry.iter().map(|g| f(g).abs()).collect());
        GeometrySummary {
            count: with_geometry.len(),
            median_abs_area_error: median_abs(|g| g.area_error),
            median_abs_enclosed_volume_error: median_abs(|g| g.enclosed_volume_error),
            median_abs_material_volume_error: median_abs(|g| g.material_volume_error),
            geometry_alde: with_geometry.iter().map(|g| g.geometry_mass_ratio.ln().abs()).sum::<f64>() / with_geometry.len() as f64,
        }
    });
    Ok(Metrics {
        format: 1,
        property,
        unit,
        count: n,
        ade: mean(&|o| o.ade),
        alde: mean(&|o| o.alde),
        ape: mean(&|o| o.ape),
        mnre: mean(&|o| o.mnre),
        coverage: mean(&|o| f64::from(u8::from(o.covered))),
        log10_width: mean(&|o| o.log10_width),
        interval_score: mean(&|o| o.interval_score),
        interval_alpha: alpha,
        geometry: summary,
        objects,
        skipped,
    })
}

/// The geometry errors of one object, when both sides have values and the truth is positive.
/// The geometry mass: each true shell's mass times the measured over the true area, each solid's
/// times the measured over the true enclosed volume.
fn geometry_errors(measured: &Geometry, truth: &Geometry, true_mass: f64) -> Option<GeometryErrors> {
    if measured.absent.is_some() || truth.absent.is_some() {
        return None;
    }
    let (a, v, mv) = (truth.surface_area_m2, truth.enclosed_volume_m3, truth.material_volume_m3);
    if !(a > 0.0 && v > 0.0 && mv > 0.0) {
        return None;
    }
    let (area_ratio, volume_ratio) = (measured.surface_area_m2 / a, measured.enclosed_volume_m3 / v);
    let (shell, solid) = (truth.shell_mass_kg.unwrap_or(0.0), truth.solid_mass_kg.unwrap_or(true_mass));
    let geometry_mass = shell * area_ratio + solid * volume_ratio;
    Some(GeometryErrors {
        area_error: area_ratio - 1.0,
        enclosed_volume_error: volume_ratio - 1.0,
        material_volume_error: measured.material_volume_m3 / mv - 1.0,
        // Floored so a geometry that measured nothing still has a finite log.
        geometry_mass_ratio: (geometry_mass / (shell + solid).max(f64::MIN_POSITIVE)).max(1e-6),
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

#[cfg(test)]
mod tests {
    /// The same formulas in NumPy (scripts/metrics_reference.py) on the same numbers.
    #[test]
    fn metrics_match_numpy() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/metrics_reference.json")).expect("fixture");
        let f: serde_json::Value = serde_json::from_str(&text).expect("json");
        let v = |k: &str| -> Vec<f64> { f[k].as_array().expect(k).iter().map(|x| x.as_f64().expect("number")).collect() };
        let r = |lo: f64, hi: f64| super::ScalarRange {
            format: 1,
            property: "mass".into(),
            unit: "kg".into(),
            low: lo,
            high: hi,
            object: None,
            method: None,
            absent: None,
        };
        let pairs: Vec<_> = v("truth").iter().zip(v("low")).zip(v("high")).map(|((t, lo), hi)| (r(lo, hi), r(*t, *t))).collect();
        let m = super::metrics(&pairs, 0.01, 100.0).expect("metrics");
        for (got, key) in [(m.ade, "ade"), (m.alde, "alde"), (m.ape, "ape"), (m.mnre, "mnre")] {
            let want = f[key].as_f64().expect(key);
            assert!((got - want).abs() < 1e-12 * want.abs().max(1.0), "{key}: {got} vs NumPy's {want}");
        }
        for (o, want) in m.objects.iter().zip(v("per_object_ade")) {
            assert!((o.ade - want).abs() < 1e-12);
        }
        let pra = super::pra(&v("predicted"), &v("measured")).expect("pairs");
        assert!((pra - f["pra"].as_f64().expect("pra")).abs() < 1e-12, "PRA {pra}");
    }

    #[test]
    fn pra_counts_agreeing_pairs() {
        // Pairs (0,1) agree, (0,2) agree, (1,2) disagree; (2,3) has equal measurements and is skipped
        // (but (0,3) and (1,3) count: agree and tie-disagree).
        let measured = [1.0, 2.0, 3.0, 3.0];
        let predicted = [0.1, 0.5, 0.4, 0.5];
        // (0,1) +, (0,2) +, (0,3) +, (1,2) -, (1,3) tie -, (2,3) skipped: 3 of 5.
        assert_eq!(super::pra(&predicted, &measured), Some(0.6));
        assert_eq!(super::pra(&[1.0, 2.0], &[5.0, 5.0]), None);
    }

    use super::*;

    fn r(v: f64) -> ScalarRange {
        ScalarRange { format: 1, property: "mass".into(), unit: "kg".into(), low: v, high: v, object: None, method: None, absent: None }
    }

    #[test]
    fn metrics_match_hand_computed_values() {
        // truth 2 kg, prediction range [1, 3] -> centre 2: perfect.
        let mut p = r(0.0);
        p.low = 1.0;
        p.high = 3.0;
        let m = metrics(&[(p, r(2.0)), (r(4.0), r(1.0))], 0.01, 100.0).expect("metrics");
        assert_eq!(m.count, 2);
        assert!((m.ade - 1.5).abs() < 1e-12); // (0 + 3) / 2
        assert!((m.alde - 0.5 * 4f64.ln()).abs() < 1e-12);
        assert!((m.ape - 1.5).abs() < 1e-12); // (0 + 3) / 2
        assert!((m.mnre - 0.625).abs() < 1e-12); // (1 + 0.25) / 2
    }

    #[test]
    fn coverage_width_and_interval_score_match_hand_computed_values() {
        let range = |lo: f64, hi: f64| {
            let mut p = r(0.0);
            p.low = lo;
            p.high = hi;
            p
        };
        // [1, 10] holds 2: width 1 decade, score 1. [1, 2] misses 8 by log10(4) decades above:
        // width log10(2), score log10(2) + (2 / 0.2) log10(4). [0.001, 0.1] is clamped to
        // [0.01, 0.1] and misses 0.005 below by log10(2): width 1, score 1 + 10 log10(2).
        let m =
            metrics(&[(range(1.0, 10.0), r(2.0)), (range(1.0, 2.0), r(8.0)), (range(0.001, 0.1), r(0.005))], 0.01, 100.0).expect("metrics");
        let covered: Vec<bool> = m.objects.iter().map(|o| o.covered).collect();
        assert_eq!(covered, [true, false, false]);
        assert!((m.coverage - 1.0 / 3.0).abs() < 1e-12);
        let l2 = 2f64.log10();
        let widths = [1.0, l2, 1.0];
        let scores = [1.0, l2 + 10.0 * 4f64.log10(), 1.0 + 10.0 * l2];
        for (o, (w, s)) in m.objects.iter().zip(widths.iter().zip(scores)) {
            assert!((o.log10_width - w).abs() < 1e-12, "{o:?}");
            assert!((o.interval_score - s).abs() < 1e-12, "{o:?}: {s}");
        }
        assert!((m.log10_width - (2.0 + l2) / 3.0).abs() < 1e-12);
        assert!((m.interval_score - scores.iter().sum::<f64>() / 3.0).abs() < 1e-12);
        assert_eq!(m.interval_alpha, INTERVAL_ALPHA);
        assert_eq!(interval_score(0.0, 1.0, 1.5, 0.5), 1.0 + 4.0 * 0.5);
    }

    fn geometry(area: f64, enclosed: f64, material: f64, shell: Option<f64>, solid: Option<f64>) -> Geometry {
        Geometry {
            format: Geometry::FORMAT,
            object: None,
            source: "test".into(),
            enclosed_volume_m3: enclosed,
            surface_area_m2: area,
            material_volume_m3: material,
            materials: Vec::new(),
            shell_mass_kg: shell,
            solid_mass_kg: solid,
            absent: None,
        }
    }

    #[test]
    fn geometry_errors_separate_the_geometrys_share_of_the_mass_error() {
        // A 2 kg object, 1.5 kg of it a shell, 0.5 kg solid. Measured: 20% too much area and
        // 10% too little enclosed volume, so the geometry alone gives 1.5 * 1.2 + 0.5 * 0.9.
        let truth = geometry(1.0, 0.01, 0.002, Some(1.5), Some(0.5));
        let measured = geometry(1.2, 0.009, 0.003, None, None);
        let absent = Geometry::absent(None, "no truth".into());
        let m = metrics_with(
            &[(r(3.0), r(2.0)), (r(1.0), r(1.0))],
            &[(measured, truth), (geometry(1.0, 1.0, 1.0, None, None), absent)],
            MetricOptions { clamp_low: 0.01, clamp_high: 100.0, alpha: 0.2 },
        )
        .expect("metrics");
        let g = m.objects[0].geometry.expect("errors");
        assert!((g.area_error - 0.2).abs() < 1e-12 && (g.enclosed_volume_error + 0.1).abs() < 1e-12);
        assert!((g.material_volume_error - 0.5).abs() < 1e-12);
        assert!((g.geometry_mass_ratio - (1.5 * 1.2 + 0.5 * 0.9) / 2.0).abs() < 1e-12);
        assert!(m.objects[1].geometry.is_none());
        let s = m.geometry.expect("summary");
        assert_eq!(s.count, 1);
        assert!((s.geometry_alde - (2.25f64 / 2.0).ln()).abs() < 1e-12);
        assert!((s.median_abs_area_error - 0.2).abs() < 1e-12);
        let csv = metrics_csv(&m);
        assert!(csv.lines().next().is_some_and(|h| h.contains("geometry_mass_ratio")), "{csv}");
        // Geometry pairs that do not match the predictions are refused.
        let one = [(geometry(1.0, 1.0, 1.0, None, None), geometry(1.0, 1.0, 1.0, None, None))];
        let opts = MetricOptions { clamp_low: 0.01, clamp_high: 100.0, alpha: 0.2 };
        assert!(metrics_with(&[(r(1.0), r(1.0)), (r(1.0), r(1.0))], &one, opts).is_err());
    }

    #[test]
    fn predictions_are_clamped() {
        let m = metrics(&[(r(1000.0), r(50.0)), (r(0.0), r(0.02))], 0.01, 100.0).expect("metrics");
        assert_eq!(m.objects[0].predicted, 100.0);
        assert_eq!(m.objects[1].predicted, 0.01);
        assert!((m.objects[1].mnre - 0.5).abs() < 1e-12);
    }

    #[test]
    fn absent_truths_are_skipped_and_listed() {
        let absent = ScalarRange::absent("mass", "kg", Some("x".into()), "scene `x` has no ground-truth mass".into());
        let m = metrics(&[(r(2.0), r(1.0)), (r(3.0), absent.clone())], 0.01, 100.0).expect("metrics");
        assert_eq!(m.count, 1);
        assert_eq!(m.skipped, vec![SkippedObject { object: Some("x".into()), reason: "scene `x` has no ground-truth mass".into() }]);
        assert!((m.mnre - 0.5).abs() < 1e-12);
        // Nothing to evaluate: NaN means, written as null and read back.
        let none = metrics(&[(r(2.0), absent)], 0.01, 100.0).expect("metrics");
        assert_eq!(none.count, 0);
        let text = serde_json::to_string(&none).expect("json");
        assert!(text.contains("\"ade\":null"), "{text}");
        let back: Metrics = serde_json::from_str(&text).expect("reads back");
        assert!(back.ade.is_nan() && back.skipped.len() == 1);
        // An absent prediction is an error, not a skip.
        let pred = ScalarRange::absent("mass", "kg", None, "no value".into());
        assert!(metrics(&[(pred, r(1.0))], 0.01, 100.0).is_err());
    }

    #[test]
    fn non_positive_truth_is_an_error() {
        assert!(metrics(&[(r(1.0), r(0.0))], 0.01, 100.0).is_err());
    }
}
