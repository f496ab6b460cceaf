//! One material's value as replies write it: `650-900 kg/m^3`, `650 – 900`, `7,850 kg/m³`,
//! `2.7e3 to 2.8e3 kg/m3`, `1.2 × 10^3 kg/m³`, `25 ± 5 %`, `60-80, Shore A`, `Shore D 70`,
//! `0.3`. Units are read by the unit table and converted to the property's (docs/units.md).

use super::{ReplyError, err};
use crate::property::PropertyDef;
use crate::reply_units::{Conv, fits, resolve};

const HEDGES: [&str; 8] = ["approximately", "approx.", "approx", "about", "around", "roughly", "~", "≈"];

/// A value range in the property's unit, and the units it was written in.
pub(crate) struct Value {
    pub low: f64,
    pub high: f64,
    pub written: Vec<(String, Conv)>,
}

/// The conversion for a number written without a unit.
pub(crate) fn bare_unit(prop: &PropertyDef) -> Result<Conv, String> {
    if prop.unit_required {
        let names: Vec<&str> = prop.units.iter().filter_map(|u| u.names.first().map(String::as_str)).collect();
        return Err(format!("no unit given; {} needs one of: {}", prop.name, names.join(", ")));
    }
    if prop.bare_unit.is_empty() { Ok(Conv::IDENTITY) } else { resolve(prop, &prop.bare_unit) }
}

/// Parses one value; `offset` is the byte offset of `s` in the reply, for errors.
pub(crate) fn parse_value(s: &str, offset: usize, prop: &PropertyDef) -> Result<Value, ReplyError> {
    let mut p = Scan { s, pos: 0 };
    p.ws();
    // Markdown emphasis around a value (`**7850 kg/m^3**`) is not part of it.
    while p.rest().starts_with(['*', '_']) {
        p.pos += 1;
        p.ws();
    }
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
    // A unit before the number or after a comma is the whole range's; after a number, that
    // end's (and the other end's, where it has none).
    let mut whole: Vec<(usize, String)> = Vec::new();
    if p.rest().starts_with(|c: char| c.is_alphabetic()) {
        p.take_unit(prop, &mut whole);
        p.ws();
    }
    let at = p.pos;
    let Some((mut lo, lo_power)) = p.number() else {
        return Err(err(format!("missing value for {}", prop.name), offset + at, s.trim()));
    };
    p.ws();
    let mut low_unit = Vec::new();
    p.take_unit(prop, &mut low_unit);
    p.ws();
    let mut hi = lo;
    let mut high_unit = Vec::new();
    if p.plus_minus() {
        // `25 ± 5`: the range 20-30. A spread in `%` is relative (`2700 ± 5 %`, `0.5 ± 10%`)
        // unless the value itself is a percentage (the property's unit, or the value's own).
        p.ws();
        let at = p.pos;
        let (delta, _) = p.number().ok_or_else(|| err("missing the number after `±`", offset + at, s.trim()))?;
        p.ws();
        let mut delta_unit = Vec::new();
        p.take_unit(prop, &mut delta_unit);
        // A unit after the spread's own `%` is the value's (`2700 ± 5 % kg/m³`).
        p.ws();
        p.take_unit(prop, &mut whole);
        let relative = delta_unit.first().is_some_and(|(_, u)| is_percent(u))
            && !is_percent(&prop.unit)
            && !low_unit.first().is_some_and(|(_, u)| is_percent(u));
        if relative {
            (lo, hi) = (lo * (1.0 - delta / 100.0), lo * (1.0 + delta / 100.0));
        } else {
            (lo, hi) = (lo - delta, lo + delta);
            // The spread's unit is the value's (`25 ± 5 °C`).
            whole.extend(delta_unit);
        }
    } else if p.sep() {
        p.ws();
        let at = p.pos;
        let (high, high_power) = p.number().ok_or_else(|| err("missing the upper value of a range", offset + at, s.trim()))?;
        hi = high;
        // `1.2-1.5 × 10³`: a power of ten written once, after the range, is the whole range's.
        if let (None, Some(e)) = (lo_power, high_power) {
            lo *= 10f64.powi(e);
        }
        p.ws();
        p.take_unit(prop, &mut high_unit);
    }
    p.ws();
    if p.rest().starts_with(',') {
        p.pos += 1;
        p.ws();
        p.take_unit(prop, &mut whole);
    }
    p.ws();
    // Trailing punctuation and markdown emphasis (`**7850 kg/m^3**`) are not text.
    let rest = p.rest().trim_end_matches(|c: char| c.is_whitespace() || matches!(c, '.' | ',' | ';' | '*' | '_'));
    if !rest.is_empty() {
        return Err(err(format!("unexpected text after the {} value", prop.name), offset + p.pos, rest));
    }
    let resolve_one = |units: &[(usize, String)]| -> Result<Option<(String, Conv)>, ReplyError> {
        let mut found: Option<(String, Conv)> = None;
        for (at, u) in units {
            let c = resolve(prop, u).map_err(|m| err(m, offset + at, u))?;
            if let Some((_, prev)) = &found
                && *prev != c
            {
                return Err(err("the two ends of the range are in different units", offset + at, u));
            }
            found = Some((u.clone(), c));
        }
        Ok(found)
    };
    let whole = resolve_one(&whole)?;
    let low_unit = resolve_one(&low_unit)?;
    let high_unit = resolve_one(&high_unit)?;
    for end in [&low_unit, &high_unit].into_iter().flatten() {
        if let Some((w, c)) = &whole
            && *c != end.1
        {
            return Err(err("the two ends of the range are in different units", offset, &format!("{} and {w}", end.0)));
        }
    }
    let bare = || bare_unit(prop).map_err(|m| err(m, offset, s.trim()));
    let low_conv = match (&low_unit, &high_unit, &whole) {
        (Some((_, c)), _, _) | (None, Some((_, c)), _) | (None, None, Some((_, c))) => *c,
        (None, None, None) => bare()?,
    };
    let high_conv = high_unit.as_ref().map_or(low_conv, |(_, c)| *c);
    let mut written: Vec<(String, Conv)> = Vec::new();
    for w in [whole, low_unit, high_unit].into_iter().flatten() {
        if !written.contains(&w) {
            written.push(w);
        }
    }
    Ok(Value { low: low_conv.apply(lo), high: high_conv.apply(hi), written })
}

fn is_percent(u: &str) -> bool {
    n2p_units::parse(u).is_ok_and(|u| u.dimension.is_none() && u.factor == 0.01)
}

/// ASCII case-insensitive prefix test that never slices inside a character.
pub(crate) fn starts_with_ci(s: &str, prefix: &str) -> bool {
    s.get(..prefix.len()).is_some_and(|p| p.eq_ignore_ascii_case(prefix))
}

/// Bytes of unit-like text looked at (the longest unit in the table's spellings is far shorter).
const MAX_UNIT_TEXT: usize = 64;

/// Characters that join units: where unit text is cut back to a unit, it is cut before one.
const JOINS: [char; 9] = [' ', '-', '·', '⋅', '*', '.', '/', '(', '^'];

/// Of the unit-like text at the start of a value's tail, the longest stretch that is a unit of
/// the property; else the longest that is any unit (its error then names the dimension); else
/// all of it (its error: an unknown unit). `5 kg-6 kg` thus reads `kg`, not `kg^-6`.
fn pick_unit<'t>(text: &'t str, prop: &PropertyDef) -> &'t str {
    let mut cuts: Vec<usize> = text.char_indices().filter(|(_, c)| JOINS.contains(c)).map(|(i, _)| i).collect();
    cuts.push(text.len());
    let candidates: Vec<&str> = cuts.iter().rev().map(|&c| text[..c].trim_end_matches(JOINS)).filter(|c| !c.is_empty()).collect();
    candidates.iter().find(|c| fits(prop, c)).or_else(|| candidates.iter().find(|c| n2p_units::parse(c).is_ok())).copied().unwrap_or(text)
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

    /// A number with optional sign, thousands separators, decimals and exponent (`1.2e3`,
    /// `1.2 × 10^3`, `1.2 x 10³`, `10^3`), and the power of a `× 10^n` written after it.
    fn number(&mut self) -> Option<(f64, Option<i32>)> {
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
            if i < b.len()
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
        let mut v: f64 = text.parse().ok()?;
        let mut power = None;
        if text == "10"
            && let Some((n, e)) = power_of_ten_exponent(&self.s[i..])
        {
            v = 10f64.powi(e);
            i += n;
        } else if let Some((n, e)) = times_power_of_ten(&self.s[i..]) {
            v *= 10f64.powi(e);
            power = Some(e);
            i += n;
        }
        self.pos = i;
        Some((v, power))
    }

    /// `±`, `+/-` or `+-` between a value and its spread.
    fn plus_minus(&mut self) -> bool {
        for s in ["±", "+/-", "+-"] {
            if self.rest().starts_with(s) {
                self.pos += s.len();
                return true;
            }
        }
        false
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

    /// The unit written here, if any, onto `units` with its position.
    fn take_unit(&mut self, prop: &PropertyDef, units: &mut Vec<(usize, String)>) {
        let at = self.pos;
        if let Some(shore) = self.shore() {
            units.push((at, shore));
            return;
        }
        let text = self.unit_text();
        if text.is_empty() {
            return;
        }
        let unit = pick_unit(text, prop);
        self.pos += unit.len();
        units.push((at, unit.to_string()));
    }

    /// `Shore A`, `Shore D` (any case).
    fn shore(&mut self) -> Option<String> {
        let r = self.rest();
        if !starts_with_ci(r, "shore") {
            return None;
        }
        let after = r[5..].trim_start();
        let c = after.chars().next()?;
        if matches!(c, 'A' | 'a' | 'D' | 'd') && !after[1..].starts_with(|c: char| c.is_alphabetic()) {
            self.pos += r.len() - after.len() + 1;
            return Some(format!("shore{}", c.to_ascii_lowercase()));
        }
        None
    }

    /// Unit-like text: letters, `%`, `‰`, `°`, `/`, `^`, powers, `·`, brackets that close, and
    /// `.`, `-`, `*` or a space between units. A `*` that is markdown emphasis (`**`) and a `.`
    /// that ends a sentence are not part of it; nor is `to` between two numbers.
    fn unit_text(&self) -> &'a str {
        let r = self.rest();
        if starts_with_ci(r, "to") && r[2..].starts_with(|c: char| c.is_whitespace() || c.is_ascii_digit()) {
            return "";
        }
        let mut end = 0;
        let mut open = 0u32;
        let mut prev = ' ';
        let mut in_power = false;
        for (i, c) in r.char_indices() {
            let next = r[i + c.len_utf8()..].chars().next().unwrap_or(' ');
            let started = end > 0;
            let letter = |c: char| c.is_alphabetic() || matches!(c, '%' | '‰' | '°' | '℃' | '℉' | '′' | '″');
            // `/K` and `1/K`: a unit that is all denominator.
            let per = !started && ((c == '/' && next.is_alphabetic()) || (c == '1' && r[i + 1..].starts_with('/')));
            let ok = per
                || letter(c)
                || (started && matches!(c, '/' | '^' | '·' | '⋅' | '⁻' | '¯' | '⁰' | '¹' | '²' | '³' | '⁴' | '⁵' | '⁶' | '⁷' | '⁸' | '⁹'))
                || (c.is_ascii_digit()
                    && started
                    && (letter(prev) || matches!(prev, '^' | '-' | '(' | '*') || (prev.is_ascii_digit() && in_power)))
                || (c == '(' && (started || next.is_alphabetic()))
                || (c == ')' && open > 0)
                || (c == '*' && started && (next.is_alphabetic() || next == '(' || next == '*' || (prev == '*' && next.is_ascii_digit())))
                || (c == '.' && letter(prev) && next.is_alphabetic())
                || (c == '-'
                    && started
                    && (prev.is_alphabetic() || prev == ')' || prev == '^' || prev == '(')
                    && (next.is_alphabetic() || next == '(' || next == '°' || next.is_ascii_digit()))
                || (c == ' '
                    && started
                    && (matches!(prev, '/' | '·') || next == '/' || next == '·' || next.is_alphabetic())
                    && !starts_with_ci(&r[i + 1..], "to "));
            // A unit is short; a long run is prose, and each cut of it is tried.
            if !ok || i >= MAX_UNIT_TEXT {
                break;
            }
            match c {
                '(' => open += 1,
                ')' => open -= 1,
                _ => {}
            }
            in_power = c.is_ascii_digit() || matches!(c, '^' | '-' | '(');
            prev = c;
            end = i + c.len_utf8();
        }
        r[..end].trim_end()
    }
}

/// `^3`, `^-3`, `³`, `⁻³` after a `10` that stands alone: the exponent, and its length.
fn power_of_ten_exponent(r: &str) -> Option<(usize, i32)> {
    n2p_units::written_power(r).map(|(n, e)| (n, i32::from(e)))
}

/// ` × 10^3`, `x10³`, `*10^-3` after a mantissa: the exponent, and the length taken.
fn times_power_of_ten(r: &str) -> Option<(usize, i32)> {
    let t = r.trim_start();
    let t = t.strip_prefix(['×', 'x', 'X', '*', '·'])?.trim_start().strip_prefix("10")?;
    let (n, e) = power_of_ten_exponent(t)?;
    Some((r.len() - t.len() + n, e))
}
