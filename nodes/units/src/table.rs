//! The table of units n2p reads, with their spellings and SI prefixes.

use super::dimension::Dimension;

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

pub(crate) const LENGTH: [i8; 6] = [1, 0, 0, 0, 0, 0];
pub(crate) const MASS: [i8; 6] = [0, 1, 0, 0, 0, 0];
pub(crate) const TIME: [i8; 6] = [0, 0, 1, 0, 0, 0];
pub(crate) const TEMPERATURE: [i8; 6] = [0, 0, 0, 0, 1, 0];
pub(crate) const VOLUME: [i8; 6] = [3, 0, 0, 0, 0, 0];
pub(crate) const FORCE: [i8; 6] = [1, 1, -2, 0, 0, 0];
pub(crate) const PRESSURE: [i8; 6] = [-1, 1, -2, 0, 0, 0];
pub(crate) const ENERGY: [i8; 6] = [2, 1, -2, 0, 0, 0];
pub(crate) const NUMBER: [i8; 6] = [0; 6];
/// Pounds per square inch, in pascals (NIST SP 811, B.8).
pub(crate) const PSI: f64 = 6_894.757_293_168_361;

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
pub(crate) const POWER_WORDS: &[(&str, i8)] = &[("square", 2), ("sq", 2), ("cubic", 3), ("cu", 3)];
