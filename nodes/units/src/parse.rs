//! Reading a written unit against the table.

use std::collections::HashMap;
use std::fmt;
use std::sync::OnceLock;

use super::dimension::{Dimension, Unit, clean};
use super::table::{POWER_WORDS, PREFIXES, TABLE, UnitDef};

/// Why a text is not a unit, or not the one wanted.
#[derive(Debug, Clone, PartialEq)]
pub enum UnitError {
    Empty,
    Unknown(String),
    /// It reads as a unit, of another dimension than the one wanted.
    Mismatch {
        text: String,
        found: Dimension,
        want: Dimension,
    },
}

impl fmt::Display for UnitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UnitError::Empty => write!(f, "no unit given"),
            UnitError::Unknown(text) => write!(f, "`{text}` is not a unit n2p knows (docs/units.md lists them)"),
            UnitError::Mismatch { text, found, want } => {
                write!(f, "`{text}` is {}, not {}", found.describe(), want.describe())
            }
        }
    }
}

impl std::error::Error for UnitError {}

/// What a property's declared unit is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Declared {
    /// No unit: a pure number (replies in `%` or `ppm` are converted).
    Unitless,
    /// A unit of the table: replies in any unit of its dimension are converted.
    Known(Unit),
    /// Not in the table (Mohs, pH, a 1-5 rating): replies must write it as declared, or no unit.
    Opaque,
}

/// Reads a property's declared unit.
pub fn declared(unit: &str) -> Declared {
    if unit.trim().is_empty() {
        return Declared::Unitless;
    }
    match parse(unit) {
        Ok(u) => Declared::Known(u),
        Err(_) => Declared::Opaque,
    }
}

/// Reads a unit, taking the reading with the fewest units, then the fewest prefixes, where a
/// run of letters splits more than one way (`mm` is a millimetre, not a square metre).
pub fn parse(text: &str) -> Result<Unit, UnitError> {
    best(text, None)
}

/// Reads a unit of dimension `want`, where a run of letters splits more than one way (`ms` as a
/// millisecond for a time, a metre-second for something else).
pub fn parse_as(text: &str, want: Dimension) -> Result<Unit, UnitError> {
    best(text, Some(want))
}

fn best(text: &str, want: Option<Dimension>) -> Result<Unit, UnitError> {
    let s = normalise(text);
    if s.is_empty() {
        return Err(UnitError::Empty);
    }
    let readings = readings(&s, false);
    let rank = |r: &&Reading| (want.is_some_and(|w| r.dimension != w), r.atoms, r.prefixed);
    let Some(pick) = readings.iter().min_by_key(rank) else {
        return Err(UnitError::Unknown(text.trim().to_string()));
    };
    match want {
        Some(w) if pick.dimension != w => Err(UnitError::Mismatch { text: text.trim().to_string(), found: pick.dimension, want: w }),
        _ => Ok(Unit { dimension: pick.dimension, factor: clean(pick.factor), offset: pick.offset }),
    }
}

/// [`parse_as`]'s fallback for a text that reads as no unit of `want` as written: symbols and
/// prefixes matched whatever their case (`Kg/m³`, `KG/M3`, `CM`), taken only where every folded
/// reading of dimension `want` agrees (`MPA` could be a mega- or a millipascal: refused, naming
/// both).
pub fn parse_folded(text: &str, want: Dimension) -> Result<Unit, UnitError> {
    let s = normalise(text);
    if s.is_empty() {
        return Err(UnitError::Empty);
    }
    let fitting: Vec<Reading> = readings(&s, true).into_iter().filter(|r| r.dimension == want).collect();
    let Some(first) = fitting.first() else {
        return Err(UnitError::Unknown(text.trim().to_string()));
    };
    let (factor, offset) = (clean(first.factor), first.offset);
    if fitting.iter().any(|r| clean(r.factor) != factor || r.offset != offset) {
        return Err(UnitError::Unknown(text.trim().to_string()));
    }
    Ok(Unit { dimension: want, factor, offset })
}

/// One spelling per character where writers vary: dots, minus signs, degree signs, spaces.
fn normalise(text: &str) -> String {
    let mapped: String = text
        .chars()
        .map(|c| match c {
            '⋅' | '∙' | '•' => '·',
            '−' | '‐' | '‑' => '-',
            'º' | '˚' => '°',
            '\u{a0}' | '\u{2009}' | '\u{202f}' | '\t' => ' ',
            other => other,
        })
        .collect();
    mapped.split(' ').filter(|w| !w.is_empty()).collect::<Vec<_>>().join(" ")
}

#[derive(Debug, Clone, Copy)]
struct Reading {
    dimension: Dimension,
    factor: f64,
    offset: f64,
    atoms: u8,
    prefixed: u8,
    /// How many of the atoms are ratios (`%`, `ppm`), which stand alone.
    ratio: u8,
}

const EMPTY: Reading = Reading { dimension: Dimension::NONE, factor: 1.0, offset: 0.0, atoms: 0, prefixed: 0, ratio: 0 };

impl Reading {
    /// `self · part^power`. A temperature's offset counts only where it is the whole unit
    /// (`°C`); inside a compound (`W/(m·°C)`) a degree is a difference, and has none.
    fn times(self, part: Reading, power: i8) -> Option<Reading> {
        Some(Reading {
            dimension: self.dimension.times(part.dimension, power)?,
            factor: self.factor * part.factor.powi(power as i32),
            offset: if self.atoms == 0 && power == 1 { part.offset } else { 0.0 },
            atoms: self.atoms.checked_add(part.atoms)?,
            prefixed: self.prefixed.checked_add(part.prefixed)?,
            ratio: self.ratio.checked_add(part.ratio)?,
        })
    }
}

struct Lookup {
    symbols: HashMap<&'static str, usize>,
    /// Lowercased symbols, each to every unit that spells it so (`k` is no unit; `K` kelvin).
    folded: HashMap<String, Vec<usize>>,
    words: HashMap<String, usize>,
    /// Words with a space or hyphen, longest first: matched before single words.
    phrases: Vec<(String, usize)>,
    longest_symbol: usize,
}

fn lookup() -> &'static Lookup {
    static LOOKUP: OnceLock<Lookup> = OnceLock::new();
    LOOKUP.get_or_init(|| {
        let mut l =
            Lookup { symbols: HashMap::new(), folded: HashMap::new(), words: HashMap::new(), phrases: Vec::new(), longest_symbol: 0 };
        for (i, d) in TABLE.iter().enumerate() {
            for s in d.symbols {
                l.symbols.insert(s, i);
                let folded = l.folded.entry(s.to_lowercase()).or_default();
                if !folded.contains(&i) {
                    folded.push(i);
                }
                l.longest_symbol = l.longest_symbol.max(s.chars().count());
            }
            for w in d.words {
                let lower = w.to_lowercase();
                if lower.contains([' ', '-']) {
                    l.phrases.push((lower, i));
                } else {
                    l.words.insert(lower, i);
                }
            }
        }
        l.phrases.sort_by_key(|(p, _)| std::cmp::Reverse(p.len()));
        l
    })
}

/// Every complete reading of `s`, up to a budget of steps (a long run of letters splits many
/// ways; a reply is never that long).
fn readings(s: &str, fold: bool) -> Vec<Reading> {
    let mut p = Parser { s, steps: 20_000, fold };
    let mut ends = Vec::new();
    p.operand(0, EMPTY, false, 1, 0, &mut ends);
    // `1/K`, `/K` and `per K`: a unit that is all denominator.
    let denominator_only = s.strip_prefix("1/").or_else(|| s.strip_prefix("1 /")).or_else(|| s.strip_prefix('/'));
    let start = match denominator_only {
        Some(rest) => Some(s.len() - rest.trim_start().len()),
        None => word_at(s, "per").map(|n| skip_spaces(s, n)),
    };
    if let Some(start) = start {
        p.operand(start, EMPTY, true, 1, 0, &mut ends);
    }
    // A ratio stands alone: `5 % kg/m³` is no unit (the `%` is a spread's, the rest the value's).
    ends.into_iter().filter(|(end, r)| *end == s.len() && (r.ratio == 0 || r.atoms == 1)).map(|(_, r)| r).collect()
}

struct Parser<'a> {
    s: &'a str,
    steps: u32,
    /// Symbols and prefixes matched whatever their case (the fallback of [`parse_folded`]).
    fold: bool,
}

impl Parser<'_> {
    fn spend(&mut self) -> bool {
        self.steps = self.steps.saturating_sub(1);
        self.steps > 0
    }

    /// An operand at `i` (a unit, a bracketed group, or a power word before one), then what
    /// follows; each complete reading of the group (`depth`) goes to `ends` with its end.
    fn operand(&mut self, i: usize, acc: Reading, denominator: bool, power: i8, depth: u8, ends: &mut Vec<(usize, Reading)>) {
        if !self.spend() {
            return;
        }
        let rest = &self.s[i..];
        for (word, p) in POWER_WORDS {
            if let Some(n) = word_at(rest, word) {
                self.operand(skip_spaces(self.s, i + n), acc, denominator, *p, depth, ends);
            }
        }
        let sign: i32 = if denominator { -1 } else { 1 };
        let total = |e: i8| i8::try_from(i32::from(e) * i32::from(power) * sign).ok();
        if rest.starts_with('(') && depth < 4 {
            let mut inner = Vec::new();
            self.operand(i + 1, EMPTY, false, 1, depth + 1, &mut inner);
            for (j, group) in inner {
                let (k, e) = exponent(self.s, j + 1);
                if let Some(next) = total(e).and_then(|p| acc.times(group, p)) {
                    self.after(k, next, denominator, depth, ends);
                }
            }
        }
        for (j, atom) in atoms_at(self.s, i, self.fold) {
            // A ratio (`%`, `ppm`) takes no power: `20%-30%` is a range, not `%^-30`.
            let (k, e) = if atom.ratio > 0 { (j, 1) } else { exponent(self.s, j) };
            if let Some(next) = total(e).and_then(|p| acc.times(atom, p)) {
                self.after(k, next, denominator, depth, ends);
            }
        }
    }

    /// After an operand: the end of the group, or an operator (`/`, `per`, `·`, `*`, `.` or `-`
    /// between units, a space, nothing) and the next operand.
    fn after(&mut self, i: usize, acc: Reading, denominator: bool, depth: u8, ends: &mut Vec<(usize, Reading)>) {
        let rest = &self.s[i..];
        let j = skip_spaces(self.s, i);
        let spaced = &self.s[j..];
        if (depth == 0 && spaced.is_empty()) || (depth > 0 && spaced.starts_with(')')) {
            ends.push((j, acc));
            return;
        }
        if let Some(r) = spaced.strip_prefix('/') {
            return self.operand(skip_spaces(self.s, self.s.len() - r.len()), acc, true, 1, depth, ends);
        }
        if let Some(n) = word_at(spaced, "per") {
            return self.operand(skip_spaces(self.s, j + n), acc, true, 1, depth, ends);
        }
        if let Some(r) = spaced.strip_prefix('·').or_else(|| spaced.strip_prefix('*').filter(|r| !r.starts_with('*'))) {
            return self.operand(skip_spaces(self.s, self.s.len() - r.len()), acc, denominator, 1, depth, ends);
        }
        // `.` and `-` join units only when they touch both (`N.m`, `W/m-K`); a `.` after a
        // space, or at the end, is a full stop.
        if let Some(r) = rest.strip_prefix(['.', '-'])
            && r.starts_with(|c: char| c.is_alphabetic() || c == '(' || c == '°')
        {
            return self.operand(i + 1, acc, denominator, 1, depth, ends);
        }
        self.operand(j, acc, denominator, 1, depth, ends);
    }
}

/// The units that start at `i`, with their ends: symbols (case-sensitive, after an optional
/// prefix) and words (case-insensitive, whole words, after an optional word prefix).
fn atoms_at(s: &str, i: usize, fold: bool) -> Vec<(usize, Reading)> {
    let l = lookup();
    let rest = &s[i..];
    let mut out = Vec::new();
    let atom = |d: &UnitDef, prefix: f64, prefixed: bool| Reading {
        dimension: d.dimension,
        factor: d.factor * prefix,
        offset: d.offset,
        atoms: 1,
        prefixed: u8::from(prefixed),
        ratio: u8::from(d.dimension.is_none()),
    };
    let prefixes = std::iter::once(("", 1.0)).chain(PREFIXES.iter().map(|(sym, _, f)| (*sym, *f)));
    for (sym, factor) in prefixes {
        let after = if fold {
            match rest.get(..sym.len()) {
                Some(head) if head.to_lowercase() == sym.to_lowercase() => &rest[sym.len()..],
                _ => continue,
            }
        } else {
            let Some(after) = rest.strip_prefix(sym) else { continue };
            after
        };
        for (n, (end, _)) in after.char_indices().skip(1).chain(std::iter::once((after.len(), ' '))).enumerate() {
            if n >= l.longest_symbol {
                break;
            }
            let candidates: Vec<usize> = if fold {
                l.folded.get(&after[..end].to_lowercase()).cloned().unwrap_or_default()
            } else {
                l.symbols.get(&after[..end]).map(|&d| vec![d]).unwrap_or_default()
            };
            for d in candidates {
                if sym.is_empty() || TABLE[d].prefixes {
                    out.push((i + sym.len() + end, atom(&TABLE[d], factor, !sym.is_empty())));
                }
            }
        }
    }
    for (phrase, d) in &l.phrases {
        if let Some(n) = word_at(rest, phrase) {
            out.push((i + n, atom(&TABLE[*d], 1.0, false)));
        }
    }
    let word_len = rest.find(|c: char| !c.is_alphabetic()).unwrap_or(rest.len());
    let word = rest[..word_len].to_lowercase();
    if let Some(&d) = l.words.get(&word) {
        out.push((i + word_len, atom(&TABLE[d], 1.0, false)));
    }
    for (_, prefix, factor) in PREFIXES {
        if let Some(stem) = word.strip_prefix(prefix)
            && let Some(&d) = l.words.get(stem)
            && TABLE[d].prefixes
        {
            out.push((i + word_len, atom(&TABLE[d], *factor, true)));
        }
    }
    out
}

const SUPERSCRIPTS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];

/// A power written as one at the start of `r` (`^3`, `^-3`, `^(-3)`, `**3`, `³`, `⁻³`): its length
/// and value. Digits that only touch a unit (`m3`) are a power inside a unit alone.
pub fn written_power(r: &str) -> Option<(usize, i8)> {
    if let Some(after) = r.strip_prefix("**").or_else(|| r.strip_prefix('^')) {
        let (open, body) = match after.strip_prefix('(') {
            Some(b) => (true, b),
            None => (false, after),
        };
        let (n, e) = signed_digits(body)?;
        let close = open && body[n..].starts_with(')');
        return (open == close).then_some((r.len() - body.len() + n + usize::from(close), e));
    }
    let neg = r.starts_with(['⁻', '¯']);
    let body = if neg { &r[r.chars().next().map_or(0, char::len_utf8)..] } else { r };
    let mut value: i8 = 0;
    let mut len = 0;
    for c in body.chars() {
        let Some(d) = SUPERSCRIPTS.iter().position(|&x| x == c) else { break };
        value = value.checked_mul(10)?.checked_add(d as i8)?;
        len += c.len_utf8();
    }
    (len > 0).then_some((r.len() - body.len() + len, if neg { -value } else { value }))
}

/// One or two digits with an optional sign: their length and value.
fn signed_digits(r: &str) -> Option<(usize, i8)> {
    let (neg, body) = match r.strip_prefix(['-', '−']) {
        Some(b) => (true, b),
        None => (false, r.strip_prefix('+').unwrap_or(r)),
    };
    let n = body.bytes().take_while(u8::is_ascii_digit).count();
    if n == 0 || n > 2 {
        return None;
    }
    let v: i8 = body[..n].parse().ok()?;
    Some((r.len() - body.len() + n, if neg { -v } else { v }))
}

/// The power written after a unit at `i`, and where it ends: a [`written_power`], digits
/// touching the unit (`3`, `-3`), ` squared`, ` cubed`; 1 where none is.
fn exponent(s: &str, i: usize) -> (usize, i8) {
    let rest = &s[i..];
    if let Some((n, e)) = written_power(rest) {
        return (i + n, e);
    }
    // A caret with no power after it is left for the parser to refuse.
    if rest.starts_with('^') || rest.starts_with("**") {
        return (i, 1);
    }
    if let Some((n, e)) = signed_digits(rest) {
        return (i + n, e);
    }
    let j = skip_spaces(s, i);
    for (word, e) in [("squared", 2), ("cubed", 3)] {
        if let Some(n) = word_at(&s[j..], word) {
            return (j + n, e);
        }
    }
    (i, 1)
}

/// The length of `word` at the start of `s` (ASCII case-insensitive) when a non-letter follows.
fn word_at(s: &str, word: &str) -> Option<usize> {
    let head = s.get(..word.len())?;
    (head.eq_ignore_ascii_case(word) && !s[word.len()..].starts_with(char::is_alphabetic)).then_some(word.len())
}

fn skip_spaces(s: &str, i: usize) -> usize {
    i + s[i..].len() - s[i..].trim_start_matches(' ').len()
}
