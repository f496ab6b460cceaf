//! The reply grammar: material dictionaries out of what an LLM actually writes. Accepts
//! `(name: 650-900 kg/m^3)` lists separated by `;` or lines, spaces around the dash, en and em
//! dashes, `to`, single values, thousands separators, scientific notation, units with or without
//! `^`, Shore A/D tags, names with punctuation or digits (even `:`), surrounding prose, markdown,
//! and JSON. Values and their units are read by `value`; rejects with the exact offending text
//! and its position.

mod value;

use std::fmt;

use serde::{Deserialize, Serialize};

use super::property::PropertyDef;
use crate::reply_units::{Conv, Conversion};
use value::{bare_unit, parse_value};

/// One material and its value range, in the property's canonical unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    pub name: String,
    pub low: f64,
    pub high: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReplyError {
    pub message: String,
    /// Byte offset of the offending text in the reply.
    pub offset: usize,
    pub text: String,
}

impl fmt::Display for ReplyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (at byte {}: `{}`)", self.message, self.offset, self.text)
    }
}

impl std::error::Error for ReplyError {}

pub(crate) fn err(message: impl Into<String>, offset: usize, text: &str) -> ReplyError {
    let text: String = text.chars().take(80).collect();
    ReplyError { message: message.into(), offset, text }
}

/// A reply's entries, and the unit conversions made reading them (for the node's notes:
/// `reply_units::notes`).
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedReply {
    pub entries: Vec<Entry>,
    pub conversions: Vec<Conversion>,
}

/// Parses a reply into entries, checking the count when `expected` is given.
pub fn parse_reply(reply: &str, prop: &PropertyDef, expected: Option<usize>) -> Result<Vec<Entry>, ReplyError> {
    parse_reply_noted(reply, prop, expected).map(|r| r.entries)
}

/// What makes two names in one reply the same material: case and surrounding space aside.
pub(crate) fn material_identity(name: &str) -> String {
    name.trim().to_lowercase()
}

/// [`parse_reply`], with the conversions from the units the reply wrote.
pub fn parse_reply_noted(reply: &str, prop: &PropertyDef, expected: Option<usize>) -> Result<ParsedReply, ReplyError> {
    let (body, base) = strip_fences(reply);
    let trimmed = body.trim_start();
    let lead = body.len() - trimmed.len();
    let mut conversions = Vec::new();
    let entries = if trimmed.starts_with('[') || trimmed.starts_with('{') {
        match serde_json::from_str::<serde_json::Value>(trimmed.trim_end()) {
            Ok(v) => from_json(&v, prop, base + lead, &mut conversions)?,
            Err(_) => from_text(body, base, prop, &mut conversions)?,
        }
    } else {
        from_text(body, base, prop, &mut conversions)?
    };
    if entries.is_empty() {
        return Err(err(format!("no `(material: value)` pairs found for {}", prop.name), 0, reply.trim()));
    }
    // A material named twice (a constrained decoder's loop) leaves another unnamed.
    let mut seen = std::collections::HashSet::new();
    if let Some(twice) = entries.iter().find(|e| !seen.insert(material_identity(&e.name))) {
        return Err(err(format!("`{}` is named twice: name each material once", twice.name), 0, reply.trim()));
    }
    if let Some(k) = expected
        && entries.len() != k
    {
        return Err(err(format!("expected {k} materials, found {}", entries.len()), 0, reply.trim()));
    }
    if let Some((lo, hi)) = prop.limits
        && let Some(e) = entries.iter().find(|e| e.low < lo || e.high > hi)
    {
        let unit = if prop.unit.is_empty() { String::new() } else { format!(" {}", prop.unit) };
        return Err(err(
            format!("{} {}-{}{unit} for `{}` is outside the plausible {lo}-{hi}{unit}", prop.name, e.low, e.high, e.name),
            0,
            reply.trim(),
        ));
    }
    Ok(ParsedReply { entries, conversions })
}

/// The inside of the first markdown code fence, if any, and its offset.
fn strip_fences(reply: &str) -> (&str, usize) {
    if let Some(start) = reply.find("```") {
        let after = &reply[start + 3..];
        let nl = after.find('\n').map_or(0, |n| n + 1);
        let inner = &after[nl..];
        if let Some(end) = inner.find("```") {
            return (&inner[..end], start + 3 + nl);
        }
    }
    (reply, 0)
}

/// Candidate `name: value` items with their offsets, and whether they came from parentheses:
/// top-level parenthesised groups holding a colon, else `;`-separated or line-separated segments
/// holding a colon.
fn items(body: &str) -> (Vec<(usize, &str)>, bool) {
    let mut groups = Vec::new();
    let mut depth = 0usize;
    let mut start = 0;
    for (i, c) in body.char_indices() {
        match c {
            '(' => {
                if depth == 0 {
                    start = i + 1;
                }
                depth += 1;
            }
            ')' if depth > 0 => {
                depth -= 1;
                if depth == 0 && body[start..i].contains(':') {
                    groups.push((start, &body[start..i]));
                }
            }
            _ => {}
        }
    }
    if !groups.is_empty() {
        return (groups, true);
    }
    let mut out = Vec::new();
    let mut offset = 0;
    for line in body.split_inclusive('\n') {
        let mut seg_off = offset;
        for seg in line.split(';') {
            if seg.contains(':') {
                out.push((seg_off, seg.trim_end_matches(['\n', '\r'])));
            }
            seg_off += seg.len() + 1;
        }
        offset += line.len();
    }
    (out, false)
}

fn clean_name(raw: &str) -> String {
    let mut s = raw.trim();
    // Bullets and numbering: "- ", "* ", "• ", "1. ", "2) ".
    loop {
        let before = s;
        s = s.trim_start_matches(['-', '*', '•', '+']).trim_start();
        let digits = s.chars().take_while(char::is_ascii_digit).count();
        if digits > 0 && matches!(s[digits..].chars().next(), Some('.' | ')')) && s[digits + 1..].starts_with(' ') {
            s = s[digits + 1..].trim_start();
        }
        if s == before {
            break;
        }
    }
    s.trim_matches(|c: char| c == '*' || c == '_' || c == '"' || c == '\'' || c == '`' || c.is_whitespace()).to_string()
}

fn from_text(body: &str, base: usize, prop: &PropertyDef, conversions: &mut Vec<Conversion>) -> Result<Vec<Entry>, ReplyError> {
    let mut out = Vec::new();
    let (found, grouped) = items(body);
    for (off, item) in found {
        // Outside parentheses, a line whose value holds no digit is prose ("Here they are:").
        if !grouped && item.rsplit(':').next().is_none_or(|v| !v.chars().any(|c| c.is_ascii_digit())) {
            continue;
        }
        let colons: Vec<usize> = item.match_indices(':').map(|(i, _)| i).collect();
        let mut last_err = None;
        let mut parsed = None;
        // The value follows the last colon that leaves a valid value: names may contain colons.
        for &c in colons.iter().rev() {
            match parse_value(&item[c + 1..], base + off + c + 1, prop) {
                Ok(v) => {
                    parsed = Some((c, v));
                    break;
                }
                Err(e) => {
                    if last_err.is_none() {
                        last_err = Some(e);
                    }
                }
            }
        }
        let Some((c, v)) = parsed else {
            return Err(last_err.unwrap_or_else(|| err("no value after `:`", base + off, item)));
        };
        let name = clean_name(&item[..c]);
        if name.is_empty() {
            return Err(err("a material has no name", base + off, item));
        }
        for (written, conv) in v.written {
            conversions.push(Conversion { material: name.clone(), written, conv });
        }
        out.push(check(Entry { name, low: v.low, high: v.high }, base + off, item)?);
    }
    Ok(out)
}

fn check(e: Entry, offset: usize, text: &str) -> Result<Entry, ReplyError> {
    if !e.low.is_finite() || !e.high.is_finite() {
        return Err(err(format!("`{}` has a non-finite value", e.name), offset, text));
    }
    if e.low < 0.0 || e.high < 0.0 {
        return Err(err(format!("`{}` has a negative value", e.name), offset, text));
    }
    if e.low > e.high {
        return Err(err(format!("`{}`: low {} is above high {} (the lower value comes first)", e.name, e.low, e.high), offset, text));
    }
    Ok(e)
}

fn from_json(
    v: &serde_json::Value,
    prop: &PropertyDef,
    offset: usize,
    conversions: &mut Vec<Conversion>,
) -> Result<Vec<Entry>, ReplyError> {
    use serde_json::Value as J;
    let text = v.to_string();
    let bad = |m: &str| err(m, offset, &text);
    let mut entry = |name: &str, val: &J| -> Result<Entry, ReplyError> {
        let name = name.trim().to_string();
        let (low, high, written) = json_value(&name, val, None, prop, offset, &text)?;
        for (written, conv) in written {
            conversions.push(Conversion { material: name.clone(), written, conv });
        }
        check(Entry { name, low, high }, offset, &text)
    };
    let list = match v {
        // Names as keys: the schema of a proposal whose names are fixed.
        J::Object(o) if o.get("materials").is_some_and(J::is_object) => {
            return o.get("materials").and_then(J::as_object).into_iter().flatten().map(|(name, val)| entry(name, val)).collect();
        }
        J::Object(o) if o.get("materials").is_some_and(J::is_array) => {
            o.get("materials").and_then(J::as_array).cloned().unwrap_or_default()
        }
        J::Array(a) => a.clone(),
        J::Object(o) => return o.iter().map(|(name, val)| entry(name, val)).collect(),
        _ => {
            return Err(bad("a JSON reply is a list of materials or an object of them"));
        }
    };
    let mut out = Vec::new();
    for item in &list {
        let J::Object(o) = item else {
            return Err(bad("each material is an object with a name"));
        };
        let name = o.get("name").or_else(|| o.get("material")).and_then(J::as_str).ok_or_else(|| bad("a material has no `name`"))?;
        out.push(entry(name, item)?);
    }
    Ok(out)
}

/// A range in the property's unit, and the units written.
type JsonRange = (f64, f64, Vec<(String, Conv)>);

/// A JSON value as a range: a number, a string such as `"650-900 kg/m^3"`, `[low, high]`, or an
/// object with `low`/`high` (or `min`/`max`) or `value`/`range`, and an optional `unit`.
fn json_value(
    name: &str,
    v: &serde_json::Value,
    unit: Option<&str>,
    prop: &PropertyDef,
    offset: usize,
    text: &str,
) -> Result<JsonRange, ReplyError> {
    use serde_json::Value as J;
    let range = |l: f64, h: f64, unit: Option<&str>| -> Result<JsonRange, ReplyError> {
        match unit {
            Some(u) => {
                let c = crate::reply_units::resolve(prop, u).map_err(|m| err(format!("`{name}`: {m}"), offset, text))?;
                Ok((c.apply(l), c.apply(h), vec![(u.to_string(), c)]))
            }
            None => {
                let c = bare_unit(prop).map_err(|m| err(format!("`{name}`: {m}"), offset, text))?;
                Ok((c.apply(l), c.apply(h), Vec::new()))
            }
        }
    };
    match v {
        J::Number(n) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            range(x, x, unit)
        }
        J::String(s) => {
            let v = match unit {
                Some(u) => parse_value(&format!("{s} {u}"), offset, prop)?,
                None => parse_value(s, offset, prop)?,
            };
            Ok((v.low, v.high, v.written))
        }
        J::Array(a) if a.len() == 2 => match (a[0].as_f64(), a[1].as_f64()) {
            (Some(l), Some(h)) => range(l, h, unit),
            _ => Err(err(format!("`{name}`: a range is two numbers"), offset, text)),
        },
        J::Object(o) => {
            let unit = o.get("unit").and_then(J::as_str).or(unit);
            let lo = o.get("low").or_else(|| o.get("min")).and_then(J::as_f64);
            let hi = o.get("high").or_else(|| o.get("max")).and_then(J::as_f64);
            if let (Some(l), Some(h)) = (lo, hi) {
                return range(l, h, unit);
            }
            match o.get("value").or_else(|| o.get("range")) {
                Some(inner) if !inner.is_object() => json_value(name, inner, unit, prop, offset, text),
                _ => Err(err(format!("`{name}` has no value (low and high, or value)"), offset, text)),
            }
        }
        _ => Err(err(format!("`{name}` has no value"), offset, text)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::properties::testing::{density, friction, hardness, thickness};

    fn names_and_ranges(r: &[Entry]) -> Vec<(String, f64, f64)> {
        r.iter().map(|e| (e.name.clone(), e.low, e.high)).collect()
    }

    #[test]
    fn values_outside_a_propertys_limits_are_refused_naming_the_material() {
        // A density read as kg/m^3 from a reply that meant g/cm^3 times a thousand twice over.
        let e =
            parse_reply("(oak: 600-900 kg/m^3);(lead: 11000000 kg/m^3);(glass: 2500 kg/m^3)", &density(), Some(3)).expect_err("refused");
        assert!(e.to_string().contains("`lead` is outside the plausible 0-25000 kg/m^3"), "{e}");
        assert!(parse_reply("(rubber: 0.8);(ice: 7)", &friction(), Some(2)).is_err());
        assert!(parse_reply("(rubber: 0.8);(ice: 0.05)", &friction(), Some(2)).is_ok());
    }

    #[test]
    fn the_papers_format_parses() {
        let r =
            parse_reply("(oak wood: 600-900 kg/m^3);(steel: 7850 kg/m^3);(fabric: 100-300 kg/m^3)", &density(), Some(3)).expect("parses");
        assert_eq!(
            names_and_ranges(&r),
            vec![("oak wood".into(), 600.0, 900.0), ("steel".into(), 7850.0, 7850.0), ("fabric".into(), 100.0, 300.0)]
        );
    }

    #[test]
    fn the_reference_codes_failure_modes_parse_correctly() {
        // Spaces around the dash (the reference reads [650, 650]), an en dash (it fails), a name
        // with a colon (it fails).
        let r =
            parse_reply("(oak: 650 - 900 kg/m^3);(pine: 400–600 kg/m³);(ratio 2:1 composite: 1,200 to 1,500 kg/m3)", &density(), Some(3))
                .expect("parses");
        assert_eq!(
            names_and_ranges(&r),
            vec![("oak".into(), 650.0, 900.0), ("pine".into(), 400.0, 600.0), ("ratio 2:1 composite".into(), 1200.0, 1500.0)]
        );
    }

    #[test]
    fn prose_markdown_lists_and_units_are_handled() {
        let reply = "Sure! Here are the materials:\n\n1. **Aluminum (6061)**: 2.7 g/cm^3\n2. **ABS plastic**: 1,020—1,080 kg/m^3\n3. Glass: 2.4e3 - 2.8e3 kg / m3\n\nLet me know if you need more.";
        let r = parse_reply(reply, &density(), Some(3)).expect("parses");
        assert_eq!(
            names_and_ranges(&r),
            vec![("Aluminum (6061)".into(), 2700.0, 2700.0), ("ABS plastic".into(), 1020.0, 1080.0), ("Glass".into(), 2400.0, 2800.0)]
        );
    }

    #[test]
    fn hardness_needs_and_maps_shore_scales() {
        let r = parse_reply("(rubber: 60-80, Shore A);(ABS: 70-80, Shore D);(steel: Shore D 90)", &hardness(), Some(3)).expect("parses");
        assert_eq!(names_and_ranges(&r), vec![("rubber".into(), 60.0, 80.0), ("ABS".into(), 170.0, 180.0), ("steel".into(), 190.0, 190.0)]);
        let e = parse_reply("(rubber: 60-80)", &hardness(), None).expect_err("no scale");
        assert!(e.message.contains("needs one of"), "{e}");
    }

    #[test]
    fn thickness_converts_to_metres_and_friction_is_unitless() {
        let r = parse_reply("(wood: 2.0-4.0 cm);(steel: 1.5 mm);(foam: 0.1 m)", &thickness(), Some(3)).expect("parses");
        assert_eq!(names_and_ranges(&r)[0], ("wood".into(), 0.02, 0.04));
        assert!((r[1].low - 0.0015).abs() < 1e-12);
        let f = parse_reply("(wood: 0.3-0.5);(rubber: 0.8);(plastic: 0.2 to 0.3)", &friction(), Some(3)).expect("parses");
        assert_eq!(names_and_ranges(&f)[2], ("plastic".into(), 0.2, 0.3));
    }

    #[test]
    fn json_replies_parse() {
        let j = r#"```json
[{"name": "oak", "low": 600, "high": 900}, {"material": "steel", "value": "7850 kg/m^3"}, {"name": "glass", "min": 2.4, "max": 2.8, "unit": "g/cm^3"}]
```"#;
        let r = parse_reply(j, &density(), Some(3)).expect("parses");
        assert_eq!(
            names_and_ranges(&r),
            vec![("oak".into(), 600.0, 900.0), ("steel".into(), 7850.0, 7850.0), ("glass".into(), 2400.0, 2800.0)]
        );
        let o = parse_reply(r#"{"oak": [600, 900], "steel": 7850}"#, &density(), None).expect("parses");
        assert_eq!(o.len(), 2);
    }

    #[test]
    fn bad_replies_are_rejected_with_the_offending_text() {
        let d = density();
        let e = parse_reply("(oak: 600-900 kg/m^3);(steel: 7850 kg/m^3)", &d, Some(5)).expect_err("count");
        assert!(e.message.contains("expected 5 materials, found 2"), "{e}");
        let e = parse_reply("(oak: 900-600 kg/m^3)", &d, None).expect_err("low > high");
        assert!(e.message.contains("low 900 is above high 600"), "{e}");
        let e = parse_reply("(oak: heavy)", &d, None).expect_err("no value");
        assert!(e.message.contains("missing value"), "{e}");
        let reply = "(oak: 600-900 kg/m^3);(lead: 11 stone/ft^3)";
        let e = parse_reply(reply, &d, None).expect_err("unit");
        assert!(e.message.contains("unknown unit `stone/ft^3`"), "{e}");
        assert_eq!(&reply[e.offset..e.offset + e.text.len()], "stone/ft^3", "the offset points at the unit");
        let e = parse_reply("(oak: 600 N/m^3)", &d, None).expect_err("dimension");
        assert!(e.message.contains("`N/m^3` is a quantity in kg/(m^2·s^2), not a density like kg/m^3"), "{e}");
        let e = parse_reply("(Oak: 600 kg/m^3);(steel: 7850 kg/m^3);(oak: 700 kg/m^3)", &d, Some(3)).expect_err("twice");
        assert!(e.message.contains("`oak` is named twice: name each material once"), "{e}");
        let e = parse_reply("(oak: -5 kg/m^3)", &d, None).expect_err("negative");
        assert!(e.message.contains("negative"), "{e}");
        let e = parse_reply("I cannot answer that.", &d, None).expect_err("nothing");
        assert!(e.message.contains("no `(material: value)` pairs"), "{e}");
        let e = parse_reply("(oak: 600-)", &d, None).expect_err("half range");
        assert!(e.message.contains("upper value"), "{e}");
        let e = parse_reply("(oak: Shore A 60-70, Shore D)", &hardness(), None).expect_err("mixed");
        assert!(e.message.contains("different units"), "{e}");
        // Each end in its own unit is no ambiguity.
        let r = parse_reply("(oak: 600 kg/m^3 - 0.9 g/cm^3)", &d, None).expect("each end converts");
        assert_eq!((r[0].low, r[0].high), (600.0, 900.0));
    }
}

#[cfg(test)]
mod roundtrip {
    use proptest::prelude::*;

    use super::*;
    use crate::properties::testing::density;

    /// A name with letters, digits, spaces and punctuation (colons too), as LLMs write them; a
    /// colon is never followed by a space (that would end the name). Mapped, not filtered: a
    /// filter's rejects abort a long run (PROPTEST_CASES=1000000 hit proptest's 65536 limit).
    fn name() -> impl Strategy<Value = String> {
        "[A-Za-z][A-Za-z0-9 ,.'&/:-]{0,20}[A-Za-z0-9]".prop_map(|mut s| {
            while s.contains(": ") {
                s = s.replace(": ", ":");
            }
            s
        })
    }

    fn any_spelling() -> impl Strategy<Value = (usize, usize)> {
        (0..n2p_units::TABLE.len()).prop_flat_map(|i| (Just(i), 0..n2p_units::TABLE[i].spellings().len()))
    }

    /// Materials named once each, as the parser tells names apart (a reply naming one twice is
    /// refused): a later entry with an earlier one's name is dropped, so none is filtered out.
    fn dictionary() -> impl Strategy<Value = Vec<(String, f64, f64)>> {
        prop::collection::vec((name(), 1u32..20000, 0u32..5000), 1..6).prop_map(|v| {
            let mut seen = std::collections::HashSet::new();
            v.into_iter()
                .filter(|(n, _, _)| seen.insert(material_identity(n)))
                .map(|(n, lo, w)| (n, lo as f64 / 4.0, (lo + w) as f64 / 4.0))
                .collect()
        })
    }

    fn render(d: &[(String, f64, f64)], style: u8) -> String {
        let one = |(n, lo, hi): &(String, f64, f64)| -> String {
            let range = |sep: &str| {
                if lo == hi { format!("{lo}") } else { format!("{lo}{sep}{hi}") }
            };
            match style % 6 {
                0 => format!("({n}: {} kg/m^3)", range("-")),
                1 => format!("({n}: {} kg/m³)", range(" – ")),
                2 => format!("- **{n}**: {} kg/m3", range(" to ")),
                3 => format!(
                    "({n}: {} g/cm^3)",
                    if lo == hi { format!("{}", lo / 1000.0) } else { format!("{}-{}", lo / 1000.0, hi / 1000.0) }
                ),
                4 => format!("({n}: {})", range("—")),
                _ => format!("({n}: {} kg / m^3)", range(" - ")),
            }
        };
        let sep = match style % 3 {
            0 => ";",
            1 => ";\n",
            _ => "\n",
        };
        let body: Vec<String> = d.iter().map(one).collect();
        // Style 2 (markdown bullets) needs lines; wrap the others in prose sometimes.
        if style % 6 == 2 {
            body.join("\n")
        } else if style.is_multiple_of(2) {
            format!("Here you go:\n{}\nHope this helps.", body.join(sep))
        } else {
            body.join(sep)
        }
    }

    proptest! {
        #[test]
        fn rendered_dictionaries_parse_back(d in dictionary(), style in 0u8..36) {
            let text = render(&d, style);
            let parsed = parse_reply(&text, &density(), Some(d.len())).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
            for ((n, lo, hi), e) in d.iter().zip(&parsed) {
                prop_assert_eq!(n, &e.name, "{}", text);
                prop_assert!((e.low - lo).abs() <= 1e-9 * lo.max(1.0) && (e.high - hi).abs() <= 1e-9 * hi.max(1.0), "{} -> {:?}", text, e);
            }
        }

        #[test]
        fn json_dictionaries_parse_back(d in dictionary()) {
            let v: Vec<serde_json::Value> = d.iter().map(|(n, lo, hi)| serde_json::json!({"name": n, "low": lo, "high": hi})).collect();
            let text = serde_json::to_string(&v).expect("json");
            let parsed = parse_reply(&text, &density(), Some(d.len())).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
            prop_assert_eq!(parsed.iter().map(|e| e.name.clone()).collect::<Vec<_>>(), d.iter().map(|x| x.0.clone()).collect::<Vec<_>>());
        }

        /// Every unit of the table in each of its spellings, inside a reply, at values across
        /// magnitudes, reads back to the same SI value (the property's unit is the SI one).
        #[test]
        fn every_unit_spelling_in_a_reply_reads_back_in_si((i, j) in any_spelling(), mantissa in 1.0f64..10.0, exp in -6i32..7, sci in any::<bool>()) {
            let d = &n2p_units::TABLE[i];
            let (spelling, prefix) = d.spellings().swap_remove(j);
            let value = mantissa * 10f64.powi(exp);
            let written = if sci { format!("{value:e}") } else { format!("{value}") };
            let prop = PropertyDef { unit: d.dimension.si_unit(), name: "p".into(), limits: None, bare_unit: String::new(), ..density() };
            let text = format!("(sample: {written} {spelling})");
            let parsed = parse_reply(&text, &prop, Some(1)).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
            let want = value * d.factor * prefix + d.offset;
            prop_assert!((parsed[0].low - want).abs() <= 1e-9 * want.abs(), "{} -> {} against {}", text, parsed[0].low, want);
        }

        #[test]
        fn arbitrary_text_never_panics(s in "\\PC{0,200}") {
            let _ = parse_reply(&s, &density(), None);
        }
    }
}

#[cfg(test)]
mod corpus {
    use super::*;
    use crate::properties::testing::{density, friction, hardness};

    /// Replies as LLMs write them, and what they must parse to (density in kg/m^3).
    type Expected = &'static [(&'static str, f64, f64)];
    const DENSITY: &[(&str, Expected)] = &[
        ("(Oak Wood: 650-900 kg/m^3);(Aluminum: 2700 kg/m^3)", &[("Oak Wood", 650.0, 900.0), ("Aluminum", 2700.0, 2700.0)]),
        ("Oak Wood: 650-900 kg/m³; Aluminum: 2700 kg/m³", &[("Oak Wood", 650.0, 900.0), ("Aluminum", 2700.0, 2700.0)]),
        ("(oak: 650 - 900 kg/m^3)", &[("oak", 650.0, 900.0)]),
        ("(oak: 650–900 kg/m^3)", &[("oak", 650.0, 900.0)]),
        ("(oak: 650—900kg/m^3)", &[("oak", 650.0, 900.0)]),
        ("(material: oak: 650-900 kg/m^3)", &[("material: oak", 650.0, 900.0)]),
        ("(steel (AISI 304): 7,900 - 8,000 kg/m^3)", &[("steel (AISI 304)", 7900.0, 8000.0)]),
        ("(foam: approximately 30 kg/m3)", &[("foam", 30.0, 30.0)]),
        ("(glass: 2.4-2.8 g/cm³)", &[("glass", 2400.0, 2800.0)]),
        ("(tungsten: 1.93e4 kg/m^3)", &[("tungsten", 19300.0, 19300.0)]),
        ("Answer:\n(pine: 400-600 kg/m^3);\n(MDF: 600 to 800 kg/m^3).", &[("pine", 400.0, 600.0), ("MDF", 600.0, 800.0)]),
        ("* **Cotton fabric** – 1500 kg/m^3\n* **Polyester**: 1380 kg/m^3", &[("Polyester", 1380.0, 1380.0)]),
    ];

    #[test]
    fn the_density_corpus_parses() {
        for (reply, want) in DENSITY {
            let got = parse_reply(reply, &density(), Some(want.len())).unwrap_or_else(|e| panic!("{reply:?}: {e}"));
            let got: Vec<(String, f64, f64)> = got.into_iter().map(|e| (e.name, e.low, e.high)).collect();
            let want: Vec<(String, f64, f64)> = want.iter().map(|(n, l, h)| (n.to_string(), *l, *h)).collect();
            assert_eq!(got, want, "{reply:?}");
        }
    }

    #[test]
    fn hardness_and_friction_corpus_parses() {
        let h = parse_reply("(Natural rubber: 40-60, Shore A);(Nylon: 80 Shore D);(Glass: 100, Shore D)", &hardness(), Some(3))
            .expect("parses");
        assert_eq!(h.iter().map(|e| (e.low, e.high)).collect::<Vec<_>>(), vec![(40.0, 60.0), (180.0, 180.0), (200.0, 200.0)]);
        let f = parse_reply("(wood: 0.25-0.5);(metal: ~0.2);(fabric: 0.5 to 0.7)", &friction(), Some(3)).expect("parses");
        assert_eq!(f.iter().map(|e| (e.low, e.high)).collect::<Vec<_>>(), vec![(0.25, 0.5), (0.2, 0.2), (0.5, 0.7)]);
        let e = parse_reply("(wood: 0.3 N)", &friction(), None).expect_err("unit on a unitless property");
        assert!(e.message.contains("takes no unit"), "{e}");
        let e = parse_reply("(steel: 5.5 Mohs)", &hardness(), None).expect_err("Mohs");
        assert!(e.message.contains("unknown unit `Mohs`"), "{e}");
    }
}

#[cfg(test)]
mod units {
    use super::*;
    use crate::properties::testing::{density, friction};
    use crate::reply_units::notes;

    /// A plugin's property: only its unit matters here.
    fn declared(unit: &str) -> PropertyDef {
        PropertyDef { unit: unit.into(), name: "p".into(), units: Vec::new(), bare_unit: String::new(), limits: None, ..friction() }
    }

    fn values(reply: &str, prop: &PropertyDef) -> Vec<(f64, f64)> {
        let r = parse_reply(reply, prop, None).unwrap_or_else(|e| panic!("{reply}: {e}"));
        r.iter().map(|e| (e.low, e.high)).collect()
    }

    fn near(got: &[(f64, f64)], want: &[(f64, f64)]) -> bool {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-12);
        got.len() == want.len() && got.iter().zip(want).all(|(g, w)| close(g.0, w.0) && close(g.1, w.1))
    }

    #[test]
    fn a_percent_property_reads_percent_signs_and_words() {
        let p = declared("%");
        let got = values("(terracotta: 20-30%);(glaze: 1-2 %);(clay: 25 ± 5 %);(slip: 250 ‰);(grog: 2000 ppm);(fill: 12 percent)", &p);
        assert!(near(&got, &[(20.0, 30.0), (1.0, 2.0), (20.0, 30.0), (25.0, 25.0), (0.2, 0.2), (12.0, 12.0)]), "{got:?}");
    }

    #[test]
    fn a_gpa_property_reads_every_pressure_unit_and_minds_case() {
        let p = declared("GPa");
        let got = values("(steel: 190-210 GPa);(oak: 11,000 MPa);(ABS: 300 ksi);(glass: 7e10 Pa);(gel: 200 mPa);(nylon: 400,000 psi)", &p);
        let psi = 6_894.757_293_168_361e-9;
        assert!(
            near(&got, &[(190.0, 210.0), (11.0, 11.0), (300e3 * psi, 300e3 * psi), (70.0, 70.0), (2e-10, 2e-10), (4e5 * psi, 4e5 * psi)]),
            "{got:?}"
        );
    }

    #[test]
    fn thermal_conductivity_in_datasheet_spellings() {
        let p = declared("W/(m·K)");
        let got =
            values("(steel: 16 W/m-K);(oak: 0.17 W/mK);(glass: 1.0 W m^-1 K^-1);(air: 0.024 W/(m·°C));(brick: 5 BTU·in/(hr·ft²·°F))", &p);
        let btu = 0.144_227_889_9;
        assert!((got[4].0 - 5.0 * btu).abs() < 1e-6, "{got:?}");
        assert!(near(&got[..4], &[(16.0, 16.0), (0.17, 0.17), (1.0, 1.0), (0.024, 0.024)]), "{got:?}");
    }

    #[test]
    fn temperatures_convert_with_their_offsets() {
        let p = declared("°C");
        let got = values("(steel: 1700 K);(water: 212 °F);(wax: 25 ± 5 °C);(tin: 449.47 degrees Fahrenheit)", &p);
        assert!(
            near(&got, &[(1426.85, 1426.85), (100.0, 100.0), (20.0, 30.0), ((449.47 - 32.0) * 5.0 / 9.0, (449.47 - 32.0) * 5.0 / 9.0)]),
            "{got:?}"
        );
    }

    #[test]
    fn densities_in_imperial_units_and_powers_of_ten() {
        let got = values(
            "(lead: 708 lb/ft³);(ABS: 1.2 × 10^3 kg/m^3);(PVC: 1.4 x 10^3 kg/m³);(steel: 7.85×10³ kg/m³);(aluminium: 2700 ± 5%);(foam: 3 × 10^1)",
            &density(),
        );
        let lb_ft3 = 16.018_463_373_960_14;
        assert!(
            near(
                &got,
                &[(708.0 * lb_ft3, 708.0 * lb_ft3), (1200.0, 1200.0), (1400.0, 1400.0), (7850.0, 7850.0), (2565.0, 2835.0), (30.0, 30.0)]
            ),
            "{got:?}"
        );
    }

    #[test]
    fn a_unitless_property_reads_percentages_and_relative_spreads() {
        let got = values("(rubber: 0.5 ± 10%);(felt: 30%);(wood: 0.3 +/- 0.05)", &friction());
        assert!(near(&got, &[(0.45, 0.55), (0.3, 0.3), (0.25, 0.35)]), "{got:?}");
    }

    #[test]
    fn an_opaque_unit_is_matched_as_written_and_nothing_else_passes() {
        let p = declared("Mohs");
        assert!(near(&values("(quartz: 7 Mohs);(talc: 1)", &p), &[(7.0, 7.0), (1.0, 1.0)]));
        let e = parse_reply("(quartz: 7 GPa)", &p, None).expect_err("GPa is not Mohs");
        assert!(e.message.contains("unknown unit `GPa` for p (expected Mohs)"), "{e}");
    }

    #[test]
    fn near_misses_are_refused_with_a_did_you_mean() {
        let e = parse_reply("(steel: 200 GPaa)", &declared("GPa"), None).expect_err("typo");
        assert!(e.message.contains("did you mean `GPa`?"), "{e}");
        // Case folded, `Gpa` can only be a gigapascal.
        assert!(near(&values("(steel: 200 Gpa)", &declared("GPa")), &[(200.0, 200.0)]));
    }

    #[test]
    fn range_ends_split_where_a_unit_ends() {
        let p = declared("kg");
        assert!(near(&values("(block: 5 kg-6 kg);(brick: 2kg-3kg)", &p), &[(5.0, 6.0), (2.0, 3.0)]));
        assert!(near(&values("(board: 20 mm - 3 cm);(sheet: 0.5 in)", &declared("mm")), &[(20.0, 30.0), (12.7, 12.7)]));
    }

    /// Regressions from review: each of these once read as a wrong number, or not at all.
    #[test]
    fn ratios_spreads_and_powers_of_ten_read_as_meant() {
        let p = declared("%");
        assert!(near(&values("(clay: 20%-30%);(glaze: 5 ppm-10 ppm)", &p), &[(20.0, 30.0), (5e-4, 1e-3)]));
        let got = values("(steel: 2700 ± 5 % kg/m³);(ABS: 1.2-1.5 × 10³ kg/m³);(oak: **700 kg/m^3**)", &density());
        assert!(near(&got, &[(2565.0, 2835.0), (1200.0, 1500.0), (700.0, 700.0)]), "{got:?}");
        // A power on the low end is that end's alone.
        let e = parse_reply("(x: 1.2 × 10^3-1.5 kg/m^3)", &density(), None).expect_err("1200 to 1.5");
        assert!(e.message.contains("low 1200 is above high 1.5"), "{e}");
        let expansion = declared("1/K");
        assert!(near(
            &values("(steel: 12e-6 /K);(glass: 9e-6 1/K);(oak: 5e-6 per K)", &expansion),
            &[(12e-6, 12e-6), (9e-6, 9e-6), (5e-6, 5e-6)]
        ));
    }

    #[test]
    fn capitals_are_read_where_they_can_mean_one_thing_only() {
        assert!(near(&values("(oak: 700 Kg/m³);(pine: 500 KG/M3)", &density()), &[(700.0, 700.0), (500.0, 500.0)]));
        let t = crate::properties::testing::thickness();
        assert!(near(&values("(wood: 2 CM)", &t), &[(0.02, 0.02)]));
        let e = parse_reply("(steel: 200 MPA)", &declared("GPa"), None).expect_err("mega or milli");
        assert!(e.message.contains("did you mean `MPa` or `mPa`?"), "{e}");
    }

    #[test]
    fn conversions_are_noted_once_per_unit() {
        let r = parse_reply_noted("(glass: 2.4-2.8 g/cm³);(steel: 7.85 g/cm^3);(oak: 700 kg/m^3);(lead: 708 lb/ft3)", &density(), None)
            .expect("parses");
        let n = notes(&density(), &r.conversions);
        assert_eq!(
            n,
            vec![
                "density: `g/cm³`, `g/cm^3` converted to kg/m^3 (× 1000) for glass, steel".to_string(),
                "density: `lb/ft3` converted to kg/m^3 (× 16.0185) for lead".to_string(),
            ]
        );
        let c = parse_reply_noted("(steel: 1700 K)", &declared("°C"), None).expect("parses");
        assert_eq!(notes(&declared("°C"), &c.conversions), vec!["p: `K` converted to °C (× 1, -273.15) for steel".to_string()]);
    }
}
