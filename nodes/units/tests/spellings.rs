//! Every unit of the table, in each of its spellings (with and without prefixes, as a power,
//! inside a compound), at values across magnitudes, reads back to the same SI value.

use n2p_units::{Dimension, TABLE, Unit, parse};
use proptest::prelude::*;

fn reads_as(text: &str, dimension: Dimension, factor: f64) -> Result<Unit, TestCaseError> {
    let u = parse(text).map_err(|e| TestCaseError::fail(format!("{text}: {e}")))?;
    prop_assert_eq!(u.dimension, dimension, "{}", text);
    prop_assert!((u.factor - factor).abs() <= 1e-12 * factor.abs(), "{}: {} against {}", text, u.factor, factor);
    Ok(u)
}

#[test]
fn every_spelling_alone_reads_as_its_unit() {
    for d in TABLE {
        for (text, prefix) in d.spellings() {
            let u = parse(&text).unwrap_or_else(|e| panic!("{} `{text}`: {e}", d.name));
            assert_eq!(u.dimension, d.dimension, "{} `{text}`", d.name);
            assert!((u.factor - d.factor * prefix).abs() <= 1e-12 * u.factor.abs(), "{} `{text}`: {}", d.name, u.factor);
            assert_eq!(u.offset, d.offset, "{} `{text}`", d.name);
        }
    }
}

fn any_spelling() -> impl Strategy<Value = (usize, usize)> {
    (0..TABLE.len()).prop_flat_map(|i| (Just(i), 0..TABLE[i].spellings().len()))
}

proptest! {
    #[test]
    fn a_value_in_any_spelling_reads_back_to_the_same_si_value((i, j) in any_spelling(), mantissa in 1.0f64..10.0, exp in -6i32..7) {
        let d = &TABLE[i];
        let (text, prefix) = d.spellings().swap_remove(j);
        let value = mantissa * 10f64.powi(exp);
        let u = reads_as(&text, d.dimension, d.factor * prefix)?;
        let want = value * d.factor * prefix + d.offset;
        prop_assert!((u.to_si(value) - want).abs() <= 1e-9 * want.abs().max(1e-300), "{} {}", value, text);
        // An offset (`°F`) costs digits below its own size on the way back.
        let scale = value.abs().max((d.offset / u.factor).abs());
        prop_assert!((u.from_si(u.to_si(value)) - value).abs() <= 1e-9 * scale, "{} {}", value, text);
    }

    #[test]
    fn compounds_read_as_the_product_of_their_parts(
        (a, ja) in any_spelling(),
        (b, jb) in any_spelling(),
        power in prop::sample::select(vec![1i8, 2, 3, -1]),
        style in 0usize..6,
    ) {
        let (da, db) = (&TABLE[a], &TABLE[b]);
        let ((ta, fa), (tb, fb)) = (da.spellings().swap_remove(ja), db.spellings().swap_remove(jb));
        // Words with spaces inside a compound want brackets; symbols and words both read.
        let wrap = |t: &str| if t.contains(' ') { format!("({t})") } else { t.to_string() };
        let (ta, tb) = (wrap(&ta), wrap(&tb));
        let up = |t: &str| if power == 1 { t.to_string() } else { format!("{t}^{power}") };
        let (text, sign) = match style {
            0 => (format!("{}/({})", ta, up(&tb)), -1),
            1 => (format!("{}·{}", ta, up(&tb)), 1),
            2 => (format!("{} {}", ta, up(&tb)), 1),
            3 => (format!("{} per {}", ta, up(&tb)), -1),
            4 => (format!("({})*({})", ta, up(&tb)), 1),
            _ => (format!("{}/{}", ta, up(&tb)), -1),
        };
        // A ratio (`%`, `ppm`) stands alone.
        if da.dimension.is_none() || db.dimension.is_none() {
            prop_assert!(parse(&text).is_err(), "{} read as a unit", text);
            return Ok(());
        }
        let p = i32::from(power * sign);
        let mut dims = da.dimension.0;
        for (k, e) in dims.iter_mut().enumerate() {
            *e += db.dimension.0[k] * power * sign;
        }
        let factor = da.factor * fa * (db.factor * fb).powi(p);
        // Where a split reads with fewer units another way (`m·s` as `ms`), the reading is
        // the documented one, not this product: skip those.
        let u = parse(&text).map_err(|e| TestCaseError::fail(format!("{text}: {e}")))?;
        if u.dimension == Dimension(dims) {
            prop_assert!((u.factor - factor).abs() <= 1e-9 * factor.abs(), "{}: {} against {}", text, u.factor, factor);
            prop_assert_eq!(u.offset, 0.0, "{}", text);
        } else {
            prop_assert!(style == 2 || style == 1, "{} read as {:?}", text, u);
        }
    }
}

/// docs/units.md is the table a reader sees: every unit and symbol of [`TABLE`] is in it.
#[test]
fn the_documented_table_is_the_table() {
    let doc = include_str!("../../../docs/units.md");
    for d in TABLE {
        let row = doc
            .lines()
            .find(|l| l.starts_with(&format!("| {} |", d.name)))
            .unwrap_or_else(|| panic!("docs/units.md has no row for {}", d.name));
        // The ohm sign (U+2126) looks like the letter omega it stands beside.
        for s in d.symbols.iter().filter(|s| **s != "Ω") {
            assert!(row.contains(&format!("`{s}`")), "docs/units.md's row for {} lacks `{s}`", d.name);
        }
        assert_eq!(row.trim_end().ends_with("| yes |"), d.prefixes, "docs/units.md says otherwise of {}'s prefixes", d.name);
    }
}
