//! Units as models and plugins write them. One table ([`TABLE`]) of units with their spellings;
//! [`parse`] reads a written unit (`W/(m·K)`, `W/m-K`, `kg m^-3`, `lb/ft³`, `°F`, `%`) into a
//! [`Unit`]: a [`Dimension`] (exponents of the SI base units) and the factor and offset that take
//! a value in it to SI. The rules for ambiguous spellings are in docs/units.md; tests hold them.
//!
//! Dependency-free on purpose: the plugin SDK compiles this file into guests
//! (plugins/sdk/src/lib.rs), so a plugin's own tests read its unit exactly as the host does.

use std::collections::HashMap;
use std::fmt;
use std::sync::OnceLock;

/// The SI base units a [`Dimension`] counts, in its order.
pub const BASE: [&str; 6] = ["m", "kg", "s", "A", "K", "mol"];

/// Exponents of the SI base units ([`BASE`]): density is `[-3, 1, 0, 0, 0, 0]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Dimension(pub [i8; 6]);

impl Dimension {
    /// A pure number (a ratio, a percentage, a friction coefficient).
    pub const NONE: Dimension = Dimension([0; 6]);

    pub fn is_none(self) -> bool {
        self == Self::NONE
    }

    /// `self · other^power`; `None` past an exponent of ±24 (no physical unit goes there).
    fn times(self, other: Dimension, power: i8) -> Option<Dimension> {
        let mut out = [0i8; 6];
        for (i, e) in out.iter_mut().enumerate() {
            let sum = self.0[i].checked_add(other.0[i].checked_mul(power)?)?;
            if sum.abs() > 24 {
                return None;
            }
            *e = sum;
        }
        Some(Dimension(out))
    }

    /// The coherent SI unit of this dimension, written so that [`parse`] reads it back:
    /// `kg/m^3`, `m·kg/(s^3·K)`, `s^-1`; empty for a pure number.
    pub fn si_unit(self) -> String {
        let power = |i: usize, e: i8| if e == 1 { BASE[i].to_string() } else { format!("{}^{e}", BASE[i]) };
        let up: Vec<String> = (0..6).filter(|&i| self.0[i] > 0).map(|i| power(i, self.0[i])).collect();
        let down: Vec<String> = (0..6).filter(|&i| self.0[i] < 0).map(|i| power(i, -self.0[i])).collect();
        match (up.is_empty(), down.len()) {
            (_, 0) => up.join("·"),
            (true, _) => (0..6).filter(|&i| self.0[i] < 0).map(|i| power(i, self.0[i])).collect::<Vec<_>>().join("·"),
            (false, 1) => format!("{}/{}", up.join("·"), down[0]),
            (false, _) => format!("{}/({})", up.join("·"), down.join("·")),
        }
    }

    /// What the dimension measures, where it has a common name: `density`, `pressure`.
    pub fn quantity(self) -> Option<&'static str> {
        QUANTITIES.iter().find(|(d, _)| *d == self.0).map(|(_, name)| *name)
    }

    /// The quantity's name, or the dimension as an SI unit: for messages.
    pub fn describe(self) -> String {
        match self.quantity() {
            Some(q) => q.to_string(),
            None => format!("a quantity in {}", self.si_unit()),
        }
    }
}

const QUANTITIES: &[([i8; 6], &str)] = &[
    ([0, 0, 0, 0, 0, 0], "a pure number"),
    ([1, 0, 0, 0, 0, 0], "a length"),
    ([0, 1, 0, 0, 0, 0], "a mass"),
    ([0, 0, 1, 0, 0, 0], "a time"),
    ([0, 0, 0, 1, 0, 0], "an electric current"),
    ([0, 0, 0, 0, 1, 0], "a temperature"),
    ([0, 0, 0, 0, 0, 1], "an amount of substance"),
    ([2, 0, 0, 0, 0, 0], "an area"),
    ([3, 0, 0, 0, 0, 0], "a volume"),
    ([-3, 1, 0, 0, 0, 0], "a density"),
    ([-2, 1, 0, 0, 0, 0], "an areal density"),
    ([-1, 1, 0, 0, 0, 0], "a linear density"),
    ([-1, 1, -2, 0, 0, 0], "a pressure or stress"),
    ([1, 1, -2, 0, 0, 0], "a force"),
    ([0, 1, -2, 0, 0, 0], "a force per length"),
    ([2, 1, -2, 0, 0, 0], "an energy"),
    ([2, 1, -3, 0, 0, 0], "a power"),
    ([1, 1, -3, 0, -1, 0], "a thermal conductivity"),
    ([0, 1, -3, 0, -1, 0], "a heat transfer coefficient"),
    ([2, 0, -2, 0, -1, 0], "a specific heat capacity"),
    ([0, 0, 0, 0, -1, 0], "a thermal expansion coefficient"),
    ([1, 0, -1, 0, 0, 0], "a speed"),
    ([1, 0, -2, 0, 0, 0], "an acceleration"),
    ([0, 0, -1, 0, 0, 0], "a frequency"),
    ([-1, 1, -1, 0, 0, 0], "a dynamic viscosity"),
    ([2, 0, -1, 0, 0, 0], "a kinematic viscosity or diffusivity"),
    ([0, 1, 0, 0, 0, -1], "a molar mass"),
    ([2, 1, -3, -1, 0, 0], "a voltage"),
    ([2, 1, -3, -2, 0, 0], "an electrical resistance"),
    ([3, 1, -3, -2, 0, 0], "an electrical resistivity"),
    ([-3, -1, 3, 2, 0, 0], "an electrical conductivity"),
];

/// A unit read from text: `si = value · factor + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    pub dimension: Dimension,
    pub factor: f64,
    pub offset: f64,
}

impl Unit {
    /// A pure number in itself.
    pub const ONE: Unit = Unit { dimension: Dimension::NONE, factor: 1.0, offset: 0.0 };

    pub fn to_si(self, value: f64) -> f64 {
        value * self.factor + self.offset
    }

    pub fn from_si(self, si: f64) -> f64 {
        (si - self.offset) / self.factor
    }

    /// `(factor, offset)` taking a value in `self` to one in `target` (of the same dimension):
    /// `value · factor + offset`.
    pub fn conversion_to(self, target: Unit) -> (f64, f64) {
        (clean(self.factor / target.factor), clean((self.offset - target.offset) / target.factor))
    }
}

/// One unit of the table. Symbols match case-sensitively (`mPa` is not `MPa`), words
/// case-insensitively (`Megapascal`).
#[derive(Debug)]
pub struct UnitDef {
    pub name: &'static str,
    pub symbols: &'static [&'static str],
    /// Names, singular and plural, and phrases (`degrees Celsius`).
    pub words: &'static [&'static str],
    pub dimension: Dimension,
    pub factor: f64,
    pub offset: f64,
    /// Takes SI prefixes: symbols the symbol prefixes (`kPa`), words the word ones (`kilopascal`).
    pub prefixes: bool,
}

impl UnitDef {
    /// Every way the table spells this unit: its symbols and words, and with a prefix where it
    /// takes one (`kPa`, `kilopascal`), each with the prefix's factor.
    pub fn spellings(&self) -> Vec<(String, f64)> {
        let mut out: Vec<(String, f64)> = self.symbols.iter().chain(self.words).map(|s| (s.to_string(), 1.0)).collect();
        if self.prefixes {
            for (symbol, word, factor) in PREFIXES {
                out.extend(self.symbols.iter().map(|s| (format!("{symbol}{s}"), *factor)));
                out.extend(self.words.iter().filter(|w| !w.contains(' ')).map(|w| (format!("{word}{w}"), *factor)));
            }
        }
        out
    }
}

const fn def(
    name: &'static str,
    symbols: &'static [&'static str],
    words: &'static [&'static str],
    dimension: [i8; 6],
    factor: f64,
    offset: f64,
    prefixes: bool,
) -> UnitDef {
    UnitDef { name, symbols, words, dimension: Dimension(dimension), factor, offset, prefixes }
}

const LENGTH: [i8; 6] = [1, 0, 0, 0, 0, 0];
const MASS: [i8; 6] = [0, 1, 0, 0, 0, 0];
const TIME: [i8; 6] = [0, 0, 1, 0, 0, 0];
const TEMPERATURE: [i8; 6] = [0, 0, 0, 0, 1, 0];
const VOLUME: [i8; 6] = [3, 0, 0, 0, 0, 0];
const FORCE: [i8; 6] = [1, 1, -2, 0, 0, 0];
const PRESSURE: [i8; 6] = [-1, 1, -2, 0, 0, 0];
const ENERGY: [i8; 6] = [2, 1, -2, 0, 0, 0];
const NUMBER: [i8; 6] = [0; 6];
/// Pounds per square inch, in pascals (NIST SP 811, B.8).
const PSI: f64 = 6_894.757_293_168_361;

/// Every unit n2p reads. Factors are exact where the definition is (NIST SP 811, appendix B).
pub const TABLE: &[UnitDef] = &[
    def("metre", &["m"], &["metre", "metres", "meter", "meters"], LENGTH, 1.0, 0.0, true),
    def("gram", &["g"], &["gram", "grams", "gramme", "grammes"], MASS, 1e-3, 0.0, true),
    def("tonne", &["t"], &["tonne", "tonnes", "metric ton", "metric tons"], MASS, 1e3, 0.0, false),
    def("second", &["s", "sec"], &["second", "seconds"], TIME, 1.0, 0.0, true),
    def("minute", &["min"], &["minute", "minutes"], TIME, 60.0, 0.0, false),
    def("hour", &["h", "hr"], &["hour", "hours"], TIME, 3600.0, 0.0, false),
    def("ampere", &["A"], &["ampere", "amperes", "amp", "amps"], [0, 0, 0, 1, 0, 0], 1.0, 0.0, true),
    def("kelvin", &["K"], &["kelvin", "kelvins"], TEMPERATURE, 1.0, 0.0, false),
    def(
        "degree Celsius",
        &["°C", "℃", "degC"],
        &["degree Celsius", "degrees Celsius", "Celsius", "deg C", "degrees C", "centigrade"],
        TEMPERATURE,
        1.0,
        273.15,
        false,
    ),
    def(
        "degree Fahrenheit",
        &["°F", "℉", "degF"],
        &["degree Fahrenheit", "degrees Fahrenheit", "Fahrenheit", "deg F", "degrees F"],
        TEMPERATURE,
        5.0 / 9.0,
        459.67 * 5.0 / 9.0,
        false,
    ),
    def("mole", &["mol"], &["mole", "moles"], [0, 0, 0, 0, 0, 1], 1.0, 0.0, true),
    def("litre", &["L", "l", "ℓ"], &["litre", "litres", "liter", "liters"], VOLUME, 1e-3, 0.0, true),
    def("cubic centimetre", &["cc"], &[], VOLUME, 1e-6, 0.0, false),
    def("gallon (US)", &["gal"], &["gallon", "gallons"], VOLUME, 3.785_411_784e-3, 0.0, false),
    def("newton", &["N"], &["newton", "newtons"], FORCE, 1.0, 0.0, true),
    def("pound-force", &["lbf"], &["pound-force", "pounds-force"], FORCE, 4.448_221_615_260_5, 0.0, false),
    def("pascal", &["Pa"], &["pascal", "pascals"], PRESSURE, 1.0, 0.0, true),
    def("bar", &["bar"], &["bars"], PRESSURE, 1e5, 0.0, true),
    def("atmosphere", &["atm"], &["atmosphere", "atmospheres"], PRESSURE, 101_325.0, 0.0, false),
    def("pound per square inch", &["psi"], &["pound per square inch", "pounds per square inch"], PRESSURE, PSI, 0.0, false),
    def("kilopound per square inch", &["ksi", "kpsi"], &[], PRESSURE, PSI * 1e3, 0.0, false),
    def("megapound per square inch", &["Msi"], &[], PRESSURE, PSI * 1e6, 0.0, false),
    def("joule", &["J"], &["joule", "joules"], ENERGY, 1.0, 0.0, true),
    def("calorie", &["cal"], &["calorie", "calories"], ENERGY, 4.184, 0.0, true),
    def("British thermal unit", &["BTU", "Btu"], &["British thermal unit", "British thermal units"], ENERGY, 1_055.055_852_62, 0.0, false),
    def("watt", &["W"], &["watt", "watts"], [2, 1, -3, 0, 0, 0], 1.0, 0.0, true),
    def("hertz", &["Hz"], &["hertz"], [0, 0, -1, 0, 0, 0], 1.0, 0.0, true),
    def("volt", &["V"], &["volt", "volts"], [2, 1, -3, -1, 0, 0], 1.0, 0.0, true),
    def("ohm", &["Ω", "Ω"], &["ohm", "ohms"], [2, 1, -3, -2, 0, 0], 1.0, 0.0, true),
    def("siemens", &["S"], &["siemens"], [-2, -1, 3, 2, 0, 0], 1.0, 0.0, true),
    def("inch", &["in", "″"], &["inch", "inches"], LENGTH, 0.0254, 0.0, false),
    def("foot", &["ft", "′"], &["foot", "feet"], LENGTH, 0.3048, 0.0, false),
    def("yard", &["yd"], &["yard", "yards"], LENGTH, 0.9144, 0.0, false),
    def("pound", &["lb", "lbs", "lbm"], &["pound", "pounds"], MASS, 0.453_592_37, 0.0, false),
    def("ounce", &["oz"], &["ounce", "ounces"], MASS, 0.028_349_523_125, 0.0, false),
    def("percent", &["%", "pct"], &["percent", "per cent"], NUMBER, 1e-2, 0.0, false),
    def("per mille", &["‰"], &["per mille", "permille", "per mil"], NUMBER, 1e-3, 0.0, false),
    def("part per million", &["ppm"], &["parts per million"], NUMBER, 1e-6, 0.0, false),
    def("part per billion", &["ppb"], &["parts per billion"], NUMBER, 1e-9, 0.0, false),
];

/// SI prefixes: symbol, word, factor. `µ` (micro sign), `μ` (Greek mu) and `u` are all micro.
pub const PREFIXES: &[(&str, &str, f64)] = &[
    ("T", "tera", 1e12),
    ("G", "giga", 1e9),
    ("M", "mega", 1e6),
    ("k", "kilo", 1e3),
    ("h", "hecto", 1e2),
    ("da", "deca", 1e1),
    ("d", "deci", 1e-1),
    ("c", "centi", 1e-2),
    ("m", "milli", 1e-3),
    ("µ", "micro", 1e-6),
    ("μ", "micro", 1e-6),
    ("u", "micro", 1e-6),
    ("n", "nano", 1e-9),
    ("p", "pico", 1e-12),
];

/// Words before a unit that raise it to a power (`cubic metre`, `sq ft`).
const POWER_WORDS: &[(&str, i8)] = &[("square", 2), ("sq", 2), ("cubic", 3), ("cu", 3)];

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

/// `x` to 15 significant digits: the last bits of a product of factors (`g/cm³` is
/// 1e-3 / 1e-6 = 999.9999999999999) are noise, and `1000` is what a reader checks against.
fn clean(x: f64) -> f64 {
    format!("{x:.14e}").parse().unwrap_or(x)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn si(text: &str) -> (Dimension, f64) {
        let u = parse(text).unwrap_or_else(|e| panic!("{text}: {e}"));
        (u.dimension, u.factor)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
    }

    const DENSITY: Dimension = Dimension([-3, 1, 0, 0, 0, 0]);
    const CONDUCTIVITY: Dimension = Dimension([1, 1, -3, 0, -1, 0]);

    #[test]
    fn prefixes_are_case_sensitive() {
        let (d, mega) = si("MPa");
        let (_, milli) = si("mPa");
        assert_eq!(d, Dimension(PRESSURE));
        assert!(close(mega / milli, 1e9), "{mega} / {milli}");
        for micro in ["µm", "μm", "um", "micrometre"] {
            assert!(close(si(micro).1, 1e-6), "{micro}");
        }
        assert!(parse("Gpa").is_err() && parse("KG").is_err(), "symbols do not fold case");
        assert!(close(si("Megapascal").1, 1e6), "words do");
    }

    #[test]
    fn thermal_conductivity_in_every_spelling_is_one_unit() {
        for text in ["W/(m·K)", "W/m-K", "W/mK", "W/m·K", "W m^-1 K^-1", "W m⁻¹ K⁻¹", "W/(m*K)", "W/m.K", "W/m°C", "W/(m °C)", "W·m-1·K-1"]
        {
            let (d, f) = si(text);
            assert_eq!(d, CONDUCTIVITY, "{text}");
            assert!(close(f, 1.0), "{text}: {f}");
        }
        // A degree inside a compound is a difference: no offset.
        assert_eq!(parse("W/(m·°C)").map(|u| u.offset), Ok(0.0));
        let (d, f) = si("BTU/(hr·ft·°F)");
        assert_eq!(d, CONDUCTIVITY);
        assert!((f - 1.730_735).abs() < 1e-5, "{f}");
    }

    #[test]
    fn densities_in_imperial_and_metric_spellings() {
        for (text, factor) in [
            ("kg/m^3", 1.0),
            ("kg/m³", 1.0),
            ("kg m^-3", 1.0),
            ("kgm-3", 1.0),
            ("kg / m3", 1.0),
            ("kg per cubic metre", 1.0),
            ("kilograms per cubic meter", 1.0),
            ("g/cm³", 1e3),
            ("g/cc", 1e3),
            ("g/mL", 1e3),
            ("t/m3", 1e3),
            ("lb/ft³", 16.018_463_373_960_14),
            ("lb/in^3", 27_679.904_710_203_12),
        ] {
            let (d, f) = si(text);
            assert_eq!(d, DENSITY, "{text}");
            assert!(close(f, factor), "{text}: {f} against {factor}");
        }
    }

    #[test]
    fn temperatures_carry_their_offsets() {
        let c = parse("°C").expect("celsius");
        let f = parse("°F").expect("fahrenheit");
        let k = parse("K").expect("kelvin");
        assert!(close(c.to_si(25.0), 298.15));
        assert!(close(f.to_si(212.0), 373.15));
        assert!(close(k.from_si(f.to_si(32.0)), 273.15));
        let (factor, offset) = f.conversion_to(c);
        assert!(close(100.0 * factor + offset, 37.777_777_777_777_78));
        for spelling in ["℃", "ºC", "degC", "deg C", "degrees Celsius"] {
            assert_eq!(parse(spelling), Ok(c), "{spelling}");
        }
    }

    #[test]
    fn pure_numbers_and_ratios() {
        assert_eq!(declared(""), Declared::Unitless);
        for (text, factor) in [("%", 1e-2), ("percent", 1e-2), ("per cent", 1e-2), ("‰", 1e-3), ("ppm", 1e-6)] {
            assert_eq!(si(text), (Dimension::NONE, factor), "{text}");
        }
        assert_eq!(declared("Mohs"), Declared::Opaque);
        assert_eq!(declared("pH"), Declared::Opaque);
        assert!(matches!(declared("GPa"), Declared::Known(_)));
    }

    #[test]
    fn a_run_of_letters_takes_the_fewest_units_or_the_wanted_dimension() {
        assert_eq!(si("mm"), (Dimension(LENGTH), 1e-3));
        assert_eq!(si("ms"), (Dimension(TIME), 1e-3));
        assert_eq!(si("min"), (Dimension(TIME), 60.0));
        // Kelvin takes no prefix: `mK` is a metre-kelvin.
        assert_eq!(si("mK").0, Dimension([1, 0, 0, 0, 1, 0]));
        let metre_second = parse_as("ms", Dimension([1, 0, 1, 0, 0, 0])).expect("metre-second");
        assert_eq!(metre_second.factor, 1.0);
        let e = parse_as("N", Dimension::NONE).expect_err("a force is not a number");
        assert!(e.to_string().contains("is a force, not a pure number"), "{e}");
    }

    #[test]
    fn per_and_denominator_only_units() {
        for text in ["1/K", "/K", "K^-1", "per K", "K⁻¹"] {
            assert_eq!(si(text).0, Dimension([0, 0, 0, 0, -1, 0]), "{text}");
        }
        assert_eq!(si("J/kg/K"), si("J/(kg·K)"));
        assert_eq!(si("N/mm²"), si("MPa"));
        assert!(close(si("sq ft").1, 0.3048 * 0.3048));
        assert!(close(si("m squared").1, 1.0));
    }

    #[test]
    fn a_ratio_stands_alone_and_takes_no_power() {
        assert_eq!(si("%"), (Dimension::NONE, 0.01));
        for text in ["%-30%", "% kg/m³", "ppm-10 ppm", "%^2", "kg%"] {
            assert!(parse(text).is_err(), "{text} parsed");
        }
    }

    #[test]
    fn a_case_folded_reading_is_taken_only_where_it_is_unambiguous() {
        let length = Dimension(LENGTH);
        assert!(parse_as("CM", length).is_err(), "as written, `CM` is no unit");
        assert_eq!(parse_folded("CM", length).map(|u| u.factor), Ok(0.01));
        assert_eq!(parse_folded("Kg/M3", DENSITY).map(|u| u.factor), Ok(1.0));
        assert_eq!(parse_folded("KG/M3", DENSITY).map(|u| u.factor), Ok(1.0));
        // Mega or milli: no guess.
        assert!(parse_folded("MPA", Dimension(PRESSURE)).is_err());
        assert!(parse_folded("MM", length).is_err());
    }

    #[test]
    fn huge_written_powers_are_refused_not_overflowed() {
        for text in ["sq m^64", "cubic m^50", "(m^9)^9", "m^99"] {
            assert!(parse(text).is_err(), "{text} parsed");
        }
    }

    #[test]
    fn junk_is_refused_and_long_junk_ends() {
        for text in ["furlongs", "kg/", "(m", "m)", "m^", "**", "K*", "W//m"] {
            assert!(parse(text).is_err(), "{text} parsed");
        }
        let long = "m".repeat(200);
        let _ = parse(&long);
    }

    #[test]
    fn every_dimension_s_si_unit_reads_back() {
        for (dims, _) in QUANTITIES {
            let d = Dimension(*dims);
            let text = d.si_unit();
            if d.is_none() {
                assert!(text.is_empty());
                continue;
            }
            assert_eq!(si(&text), (d, 1.0), "{text}");
        }
    }
}
