//! The paper's metrics (REFERENCE section 5) over predicted and true values, and PRA.
//! ADE = |m - m̂|, ALDE = |ln m - ln m̂|, APE = |m - m̂| / m, MnRE = min(m/m̂, m̂/m), averaged over
//! objects; predictions are the centres of their ranges, clamped (mass: [0.01, 100] kg).

use crate::artifacts::{Metrics, ObjectMetrics, SkippedObject};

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
/// undefined mean (no object evaluated) is an empty cell.
pub fn metrics_csv(m: &Metrics) -> String {
    let quote = |t: &str| format!("\"{}\"", t.replace('"', "'"));
    let num = |v: f64| if v.is_finite() { v.to_string() } else { String::new() };
    let mut s = format!("object,truth_{u},predicted_{u},low_{u},high_{u},ade_{u},alde,ape,mnre,note\n", u = m.unit.replace('/', "_per_"));
    for o in &m.objects {
        let name = quote(o.object.as_deref().unwrap_or_default());
        s.push_str(&format!("{name},{},{},{},{},{},{},{},{},\n", o.truth, o.predicted, o.low, o.high, o.ade, o.alde, o.ape, o.mnre));
    }
    for o in &m.skipped {
        s.push_str(&format!(
            "{},,,,,,,,,{}\n",
            quote(o.object.as_deref().unwrap_or_default()),
            quote(&format!("not evaluated: {}", o.reason))
        ));
    }
    s.push_str(&format!("\"mean ({} objects)\",,,,,{},{},{},{},\n", m.count, num(m.ade), num(m.alde), num(m.ape), num(m.mnre)));
    s
}

/// Metrics of predictions against truths, pairwise in order. Predictions are clamped to
/// `[clamp_low, clamp_high]`; truths must be positive (ALDE and MnRE need it).
pub fn metrics(pairs: &[(ScalarRange, ScalarRange)], clamp_low: f64, clamp_high: f64) -> Result<Metrics, String> {
    let mut objects = Vec::with_capacity(pairs.len());
    let mut skipped = Vec::new();
    for (pred, truth) in pairs {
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
        });
    }
    let n = objects.len();
    let mean = |f: fn(&ObjectMetrics) -> f64| {
        if n == 0 { f64::NAN } else { objects.iter().map(f).sum::<f64>() / n as f64 }
    };
    let (property, unit) = pairs.first().map_or((String::new(), String::new()), |(p, _)| (p.property.clone(), p.unit.clone()));
    Ok(Metrics {
        format: 1,
        property,
        unit,
        count: n,
        ade: mean(|o| o.ade),
        alde: mean(|o| o.alde),
        ape: mean(|o| o.ape),
        mnre: mean(|o| o.mnre),
        objects,
        skipped,
    })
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
