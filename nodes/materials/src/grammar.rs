//! The reply grammar: material dictionaries out of what an LLM actually writes. Accepts
//! `(name: 650-900 kg/m^3)` lists separated by `;` or lines, spaces around the dash, en and em
//! dashes, `to`, single values, thousands separators, scientific notation, units with or without
//! `^`, Shore A/D tags, names with punctuation or digits (even `:`), surrounding prose, markdown,
//! and JSON. Rejects with the exact offending text and its position.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::property::{PropertyDef, UnitSpec};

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

fn err(message: impl Into<String>, offset: usize, text: &str) -> ReplyError {
    let text: String = text.chars().take(80).collect();
    ReplyError { message: message.into(), offset, text }
}

/// Parses a reply into entries, checking the count when `expected` is given.
pub fn parse_reply(reply: &str, prop: &PropertyDef, expected: Option<usize>) -> Result<Vec<Entry>, ReplyError> {
    let (body, base) = strip_fences(reply);
    let trimmed = body.trim_start();
    let lead = body.len() - trimmed.len();
    let entries = if trimmed.starts_with('[') || trimmed.starts_with('{') {
        match serde_json::from_str::<serde_json::Value>(trimmed.trim_end()) {
            Ok(v) => from_json(&v, prop, base + lead)?,
            Err(_) => from_text(body, base, prop)?,
        }
    } else {
        from_text(body, base, prop)?
    };
    if entries.is_empty() {
        return Err(err(format!("no `(material: value)` pairs found for {}", prop.name), 0, reply.trim()));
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
    Ok(entries)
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

fn from_text(body: &str, base: usize, prop: &PropertyDef) -> Result<Vec<Entry>, ReplyError> {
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
        let Some((c, (low, high))) = parsed else {
            return Err(last_err.unwrap_or_else(|| err("no value after `:`", base + off, item)));
        };
        let name = clean_name(&item[..c]);
        if name.is_empty() {
            return Err(err("a material has no name", base + off, item));
        }
        out.push(check(Entry { name, low, high }, base + off, item)?);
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
        return Err(err(format!("`{}`: low {} is above high {}", e.name, e.low, e.high), offset, text));
    }
    Ok(e)
}

fn from_json(v: &serde_json::Value, prop: &PropertyDef, offset: usize) -> Result<Vec<Entry>, ReplyError> {
    use serde_json::Value as J;
    let text = v.to_string();
    let bad = |m: &str| err(m, offset, &text);
    let list = match v {
        J::Object(o) if o.get("materials").is_some_and(J::is_array) => {
            o.get("materials").and_then(J::as_array).cloned().unwrap_or_default()
        }
        J::Array(a) => a.clone(),
        J::Object(o) => {
            let mut out = Vec::new();
            for (name, val) in o {
                let (low, high) = json_value(name, val, None, prop, offset, &text)?;
                out.push(check(Entry { name: name.trim().to_string(), low, high }, offset, &text)?);
            }
            return Ok(out);
        }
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
        let (low, high) = json_value(name, item, None, prop, offset, &text)?;
        out.push(check(Entry { name: name.trim().to_string(), low, high }, offset, &text)?);
    }
    Ok(out)
}

/// A JSON value as a range: a number, a string such as `"650-900 kg/m^3"`, `[low, high]`, or an
/// object with `low`/`high` (or `min`/`max`) or `value`/`range`, and an optional `unit`.
fn json_value(
    name: &str,
    v: &serde_json::Value,
    unit: Option<&str>,
    prop: &PropertyDef,
    offset: usize,
    text: &str,
) -> Result<(f64, f64), ReplyError> {
    use serde_json::Value as J;
    let conv = |unit: Option<&str>| -> Result<Conv, ReplyError> {
        match unit {
            Some(u) => find_unit(prop, u).ok_or_else(|| err(format!("unknown unit `{u}` for {}", prop.name), offset, text)),
            None => default_unit(prop).map_err(|m| err(format!("`{name}`: {m}"), offset, text)),
        }
    };
    match v {
        J::Number(n) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            let c = conv(unit)?;
            Ok((apply(x, c), apply(x, c)))
        }
        J::String(s) => match unit {
            Some(u) => parse_value(&format!("{s} {u}"), offset, prop),
            None => parse_value(s, offset, prop),
        },
        J::Array(a) if a.len() == 2 => match (a[0].as_f64(), a[1].as_f64()) {
            (Some(l), Some(h)) => {
                let c = conv(unit)?;
                Ok((apply(l, c), apply(h, c)))
            }
            _ => Err(err(format!("`{name}`: a range is two numbers"), offset, text)),
        },
        J::Object(o) => {
            let unit = o.get("unit").and_then(J::as_str).or(unit);
            let lo = o.get("low").or_else(|| o.get("min")).and_then(J::as_f64);
            let hi = o.get("high").or_else(|| o.get("max")).and_then(J::as_f64);
            if let (Some(l), Some(h)) = (lo, hi) {
                let c = conv(unit)?;
                return Ok((apply(l, c), apply(h, c)));
            }
            match o.get("value").or_else(|| o.get("range")) {
                Some(inner) if !inner.is_object() => json_value(name, inner, unit, prop, offset, text),
                _ => Err(err(format!("`{name}` has no value (low and high, or value)"), offset, text)),
            }
        }
        _ => Err(err(format!("`{name}` has no value"), offset, text)),
    }
}

/// Unit conversion for values given without a unit.
#[derive(Debug, Clone, Copy)]
struct Conv {
    factor: f64,
    offset: f64,
}

fn apply(x: f64, c: Conv) -> f64 {
    x * c.factor + c.offset
}

fn default_unit(prop: &PropertyDef) -> Result<Conv, String> {
    if prop.unit_required {
        let names: Vec<&str> = prop.units.iter().filter_map(|u| u.names.first().map(String::as_str)).collect();
        return Err(format!("no unit given; {} needs one of: {}", prop.name, names.join(", ")));
    }
    Ok(prop.units.first().map_or(Conv { factor: 1.0, offset: 0.0 }, |u: &UnitSpec| Conv { factor: u.factor, offset: u.offset }))
}

fn normalise_unit(u: &str) -> String {
    u.chars()
        .filter(|c| !matches!(c, ' ' | '^' | '·' | '*' | '(' | ')' | '.' | '°' | '⋅'))
        .map(|c| match c {
            '³' => '3',
            '²' => '2',
            '⁻' => '-',
            '¹' => '1',
            other => other,
        })
        .collect::<String>()
        .to_lowercase()
}

fn find_unit(prop: &PropertyDef, raw: &str) -> Option<Conv> {
    let n = normalise_unit(raw);
    prop.units.iter().find(|u| u.names.iter().any(|name| normalise_unit(name) == n)).map(|u| Conv { factor: u.factor, offset: u.offset })
}

const HEDGES: [&str; 8] = ["approximately", "approx.", "approx", "about", "around", "roughly", "~", "≈"];

/// Parses `650-900 kg/m^3`, `650 – 900`, `7,850 kg/m³`, `2.7e3 to 2.8e3 kg/m3`, `60-80, Shore A`,
/// `Shore D 70`, `0.3`. `offset` is the byte offset of `s` in the reply, for errors.
pub fn parse_value(s: &str, offset: usize, prop: &PropertyDef) -> Result<(f64, f64), ReplyError> {
    let mut p = Scan { s, pos: 0 };
    p.ws();
    loop {
        let before = p.pos;
        for h in HEDGES {
            if starts_with_ci(p.rest(), h) {
                p.pos += h.len();
                p.ws();
            }
        }
        if p.pos == before {
            break;
        }
    }
    let mut units: Vec<(usize, String)> = Vec::new();
    if p.rest().starts_with(|c: char| c.is_alphabetic()) {
        let at = p.pos;
        let u = p.unit();
        if !u.is_empty() {
            units.push((at, u));
        }
        p.ws();
    }
    let at = p.pos;
    let Some(lo) = p.number() else {
        return Err(err(format!("missing value for {}", prop.name), offset + at, s.trim()));
    };
    p.ws();
    let at = p.pos;
    let u = p.unit();
    if !u.is_empty() {
        units.push((at, u));
    }
    p.ws();
    let mut hi = lo;
    if p.sep() {
        p.ws();
        let at = p.pos;
        hi = p.number().ok_or_else(|| err("missing the upper value of a range", offset + at, s.trim()))?;
        p.ws();
        let at = p.pos;
        let u = p.unit();
        if !u.is_empty() {
            units.push((at, u));
        }
    }
    p.ws();
    if p.rest().starts_with(',') {
        p.pos += 1;
        p.ws();
        let at = p.pos;
        let u = p.unit();
        if !u.is_empty() {
            units.push((at, u));
        }
    }
    p.ws();
    let rest = p.rest().trim_end_matches(|c: char| c.is_whitespace() || matches!(c, '.' | ',' | ';'));
    if !rest.is_empty() {
        return Err(err(format!("unexpected text after the {} value", prop.name), offset + p.pos, rest));
    }
    let mut conv: Option<Conv> = None;
    for (at, u) in &units {
        match find_unit(prop, u) {
            Some(c) => {
                if let Some(prev) = conv
                    && (prev.factor != c.factor || prev.offset != c.offset)
                {
                    return Err(err("the two ends of the range are in different units", offset + at, u));
                }
                conv = Some(c);
            }
            None => {
                let known: Vec<&str> = prop.units.iter().filter_map(|u| u.names.first().map(String::as_str)).collect();
                let expect = if known.is_empty() { "it takes no unit".to_string() } else { format!("expected {}", known.join(", ")) };
                return Err(err(format!("unknown unit `{u}` for {} ({expect})", prop.name), offset + at, u));
            }
        }
    }
    let conv = match conv {
        Some(c) => c,
        None => default_unit(prop).map_err(|m| err(m, offset, s.trim()))?,
    };
    Ok((apply(lo, conv), apply(hi, conv)))
}

/// ASCII case-insensitive prefix test that never slices inside a character.
fn starts_with_ci(s: &str, prefix: &str) -> bool {
    s.get(..prefix.len()).is_some_and(|p| p.eq_ignore_ascii_case(prefix))
}

struct Scan<'a> {
    s: &'a str,
    pos: usize,
}

impl<'a> Scan<'a> {
    fn rest(&self) -> &'a str {
        &self.s[self.pos..]
    }

    fn ws(&mut self) {
        let r = self.rest();
        self.pos += r.len() - r.trim_start().len();
    }

    /// A number with optional sign, thousands separators, decimals and exponent.
    fn number(&mut self) -> Option<f64> {
        let b = self.s.as_bytes();
        let start = self.pos;
        let mut i = self.pos;
        if i < b.len() && (b[i] == b'+' || b[i] == b'-') {
            i += 1;
        }
        let int_start = i;
        let mut text = String::new();
        if start < i {
            text.push(b[start] as char);
        }
        while i < b.len() && b[i].is_ascii_digit() {
            text.push(b[i] as char);
            i += 1;
            // Thousands separators: a comma followed by exactly three digits.
            if i + 3 < b.len() + 1
                && i < b.len()
                && b[i] == b','
                && b.get(i + 1..i + 4).is_some_and(|d| d.iter().all(u8::is_ascii_digit))
                && !b.get(i + 4).is_some_and(u8::is_ascii_digit)
            {
                i += 1;
            }
        }
        if i < b.len() && b[i] == b'.' && b.get(i + 1).is_some_and(u8::is_ascii_digit) {
            text.push('.');
            i += 1;
            while i < b.len() && b[i].is_ascii_digit() {
                text.push(b[i] as char);
                i += 1;
            }
        }
        if i == int_start {
            return None;
        }
        if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
            let mut j = i + 1;
            if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
                j += 1;
            }
            if j < b.len() && b[j].is_ascii_digit() {
                text.push_str(&self.s[i..j]);
                i = j;
                while i < b.len() && b[i].is_ascii_digit() {
                    text.push(b[i] as char);
                    i += 1;
                }
            }
        }
        let v = text.parse().ok()?;
        self.pos = i;
        Some(v)
    }

    /// A range separator: `-`, `–`, `—`, `~`, `to`.
    fn sep(&mut self) -> bool {
        let r = self.rest();
        for s in ["-", "–", "—", "~", "−"] {
            if r.starts_with(s) {
                self.pos += s.len();
                return true;
            }
        }
        if starts_with_ci(r, "to") && r[2..].starts_with(|c: char| c.is_whitespace() || c.is_ascii_digit()) {
            self.pos += 2;
            return true;
        }
        false
    }

    /// Unit text: letters, `/`, `^`, superscripts, digits after a letter or `^`, `·`, and
    /// Shore tags with their letter (`Shore A`); stops at separators and numbers that start a range.
    fn unit(&mut self) -> String {
        let r = self.rest();
        // `to` between two numbers is a range, not a unit.
        if starts_with_ci(r, "to") && r[2..].starts_with(|c: char| c.is_whitespace() || c.is_ascii_digit()) {
            return String::new();
        }
        if starts_with_ci(r, "shore") {
            let after = r[5..].trim_start();
            let consumed = r.len() - after.len();
            if let Some(c) = after.chars().next()
                && matches!(c, 'A' | 'a' | 'D' | 'd')
                && !after[1..].starts_with(|c: char| c.is_alphabetic())
            {
                self.pos += consumed + 1;
                return format!("shore{}", c.to_ascii_lowercase());
            }
        }
        let mut end = 0;
        let mut prev_unitish = false;
        for (i, c) in r.char_indices() {
            let ok = c.is_alphabetic()
                || matches!(c, '/' | '^' | '³' | '²' | '⁻' | '¹' | '·' | '⋅' | '°')
                || (c.is_ascii_digit() && prev_unitish)
                || (c == '-' && prev_unitish && r[i + 1..].starts_with(|d: char| d.is_ascii_digit()) && r[..i].ends_with(['^', 'm']))
                || (c == ' '
                    && prev_unitish
                    && r[i + 1..].starts_with(|d: char| d == '/' || d.is_alphabetic())
                    && !r[i + 1..].to_lowercase().starts_with("to "));
            if !ok {
                break;
            }
            prev_unitish = c.is_alphabetic() || matches!(c, '^' | '³' | '²' | '/' | '-' | '⁻');
            end = i + c.len_utf8();
        }
        let u = r[..end].trim_end().to_string();
        self.pos += u.len();
        u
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
        let reply = "(oak: 600-900 kg/m^3);(lead: 11 lb/ft^3)";
        let e = parse_reply(reply, &d, None).expect_err("unit");
        assert!(e.message.contains("unknown unit `lb/ft^3`"), "{e}");
        assert_eq!(&reply[e.offset..e.offset + e.text.len()], "lb/ft^3", "the offset points at the unit");
        let e = parse_reply("(oak: -5 kg/m^3)", &d, None).expect_err("negative");
        assert!(e.message.contains("negative"), "{e}");
        let e = parse_reply("I cannot answer that.", &d, None).expect_err("nothing");
        assert!(e.message.contains("no `(material: value)` pairs"), "{e}");
        let e = parse_reply("(oak: 600-)", &d, None).expect_err("half range");
        assert!(e.message.contains("upper value"), "{e}");
        let e = parse_reply("(oak: 600 kg/m^3 - 0.9 g/cm^3)", &d, None).expect_err("mixed");
        assert!(e.message.contains("different units"), "{e}");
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

    fn dictionary() -> impl Strategy<Value = Vec<(String, f64, f64)>> {
        prop::collection::vec((name(), 1u32..20000, 0u32..5000), 1..6)
            .prop_map(|v| v.into_iter().map(|(n, lo, w)| (n, lo as f64 / 4.0, (lo + w) as f64 / 4.0)).collect())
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
