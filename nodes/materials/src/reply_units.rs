//! A reply's unit against its property's: the property's own scale spellings first (Shore A and
//! D), then the unit table (n2p-units), converted to the property's declared unit. The rules for
//! ambiguous spellings are in docs/units.md.

use n2p_units::{Declared, Dimension, Unit, UnitError};

use crate::property::PropertyDef;

/// How a value written in some unit becomes one in the property's: `value · factor + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conv {
    pub factor: f64,
    pub offset: f64,
}

impl Conv {
    pub const IDENTITY: Conv = Conv { factor: 1.0, offset: 0.0 };

    pub fn apply(self, x: f64) -> f64 {
        x * self.factor + self.offset
    }

    pub fn is_identity(self) -> bool {
        self == Self::IDENTITY
    }
}

/// A material's value converted from the unit the reply wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Conversion {
    pub material: String,
    pub written: String,
    pub conv: Conv,
}

/// The property's declared unit, read against the table.
pub fn declared(prop: &PropertyDef) -> Declared {
    n2p_units::declared(&prop.unit)
}

/// Compared case-insensitively after removing spaces, `^`, `·`, `*`, `.` and brackets: for a
/// property's own scale spellings (`Shore A`) and opaque units (`Mohs`), which the table does not
/// read.
pub fn normalise_opaque(u: &str) -> String {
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

/// The conversion from `written` to the property's unit, or why there is none (with a
/// did-you-mean where one is near).
pub fn resolve(prop: &PropertyDef, written: &str) -> Result<Conv, String> {
    conversion(prop, written).map_err(|why| why.message(prop, written))
}

/// Whether `written` converts to the property's unit: [`resolve`] without its message, for
/// trying where a unit ends.
pub(crate) fn fits(prop: &PropertyDef, written: &str) -> bool {
    conversion(prop, written).is_ok()
}

/// Why a written unit does not convert.
enum Why {
    /// Not the property's own opaque unit (nor one of its scales).
    NotOpaque,
    /// A unit of another dimension than the property's.
    Mismatch {
        found: Dimension,
        want: Dimension,
    },
    Unknown {
        want: Dimension,
    },
}

impl Why {
    fn message(self, prop: &PropertyDef, written: &str) -> String {
        let hint = || suggestion(written, &prop.unit).map(|s| format!("; did you mean `{s}`?")).unwrap_or_default();
        match self {
            Why::NotOpaque => {
                let mut known: Vec<&str> = prop.units.iter().filter_map(|u| u.names.first().map(String::as_str)).collect();
                if known.is_empty() {
                    known.push(&prop.unit);
                }
                format!("unknown unit `{written}` for {} (expected {})", prop.name, known.join(", "))
            }
            Why::Mismatch { found, .. } if prop.unit.is_empty() => {
                format!("`{written}` is {}; {} takes no unit (a plain number, or a percentage){}", found.describe(), prop.name, hint())
            }
            Why::Mismatch { found, want } => {
                format!("`{written}` is {}, not {} like {} ({}){}", found.describe(), want.describe(), prop.unit, prop.name, hint())
            }
            Why::Unknown { want } => {
                let expect = if prop.unit.is_empty() {
                    "it takes no unit".to_string()
                } else {
                    format!("expected {} such as {}", want.describe(), prop.unit)
                };
                format!("unknown unit `{written}` for {} ({expect}){}", prop.name, hint())
            }
        }
    }
}

fn conversion(prop: &PropertyDef, written: &str) -> Result<Conv, Why> {
    let n = normalise_opaque(written);
    if let Some(u) = prop.units.iter().find(|u| u.names.iter().any(|name| normalise_opaque(name) == n)) {
        return Ok(Conv { factor: u.factor, offset: u.offset });
    }
    let target = match declared(prop) {
        Declared::Opaque if n == normalise_opaque(&prop.unit) => return Ok(Conv::IDENTITY),
        Declared::Opaque => return Err(Why::NotOpaque),
        Declared::Unitless => Unit::ONE,
        Declared::Known(u) => u,
    };
    let want = target.dimension;
    // As written first (`mPa` is not `MPa`); then with case folded, where that reads one way only
    // (`Kg/m³`, `CM`).
    let read = n2p_units::parse_as(written, want).or_else(|e| n2p_units::parse_folded(written, want).map_err(|_| e));
    match read {
        Ok(u) => {
            let (factor, offset) = u.conversion_to(target);
            Ok(Conv { factor, offset })
        }
        Err(UnitError::Mismatch { found, .. }) => Err(Why::Mismatch { found, want }),
        Err(_) => Err(Why::Unknown { want }),
    }
}

/// Compounds written often enough that a near miss of one should point at it.
const COMMON: &[&str] = &["kg/m^3", "g/cm^3", "W/(m·K)", "J/(kg·K)", "N/m", "Pa·s", "N/mm^2", "kg/m^2", "m/s", "1/K"];

/// A unit of the table that `text` nearly spells (`Gpa`: `GPa`; `KG/M3`: `kg/m^3`; `mpa`:
/// `MPa or mPa`), for a did-you-mean.
pub fn suggestion(text: &str, declared: &str) -> Option<String> {
    let text = text.trim();
    let mut spellings: Vec<String> = COMMON.iter().map(|s| s.to_string()).collect();
    if !declared.is_empty() {
        spellings.push(declared.to_string());
    }
    spellings.extend(n2p_units::TABLE.iter().flat_map(|d| d.spellings()).map(|(s, _)| s));
    let key = normalise_opaque(text);
    let mut same_letters: Vec<&String> = spellings.iter().filter(|s| normalise_opaque(s) == key && s.as_str() != text).collect();
    same_letters.sort();
    same_letters.dedup();
    if !same_letters.is_empty() {
        return Some(same_letters.iter().take(3).map(|s| s.as_str()).collect::<Vec<_>>().join("` or `"));
    }
    if text.chars().count() < 3 {
        return None;
    }
    spellings
        .iter()
        .map(|s| (strsim::damerau_levenshtein(text, s), s))
        .filter(|(d, s)| *d == 1 && s.chars().count() >= 3)
        .min_by_key(|(d, s)| (*d, s.len()))
        .map(|(_, s)| s.clone())
}

/// The notes for a reply's conversions: one per conversion, naming its spellings and materials.
/// A value in the unit the prompt asks for (thickness in cm) is what was asked: no note.
pub fn notes(prop: &PropertyDef, conversions: &[Conversion]) -> Vec<String> {
    let asked = if prop.bare_unit.is_empty() { Conv::IDENTITY } else { resolve(prop, &prop.bare_unit).unwrap_or(Conv::IDENTITY) };
    let mut out: Vec<(Conv, Vec<String>, Vec<String>)> = Vec::new();
    for c in conversions.iter().filter(|c| !c.conv.is_identity() && c.conv != asked) {
        let i = match out.iter().position(|(conv, _, _)| *conv == c.conv) {
            Some(i) => i,
            None => {
                out.push((c.conv, Vec::new(), Vec::new()));
                out.len() - 1
            }
        };
        let (_, written, materials) = &mut out[i];
        let spelling = format!("`{}`", c.written);
        if !written.contains(&spelling) {
            written.push(spelling);
        }
        materials.push(c.material.clone());
    }
    let to = if prop.unit.is_empty() { "a plain number".to_string() } else { prop.unit.clone() };
    out.into_iter()
        .map(|(conv, written, materials)| {
            let offset = if conv.offset == 0.0 { String::new() } else { format!(", {:+}", round(conv.offset)) };
            format!(
                "{}: {} converted to {to} (× {}{offset}) for {}",
                prop.name,
                written.join(", "),
                round(conv.factor),
                materials.join(", ")
            )
        })
        .collect()
}

/// Six significant digits, for notes and for printing a converted value (`99.974`, not
/// `99.97398075094122`).
pub fn round(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(5 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// What `plugin check` says of a declared unit.
pub fn describe_declared(unit: &str) -> String {
    match n2p_units::declared(unit) {
        Declared::Unitless => "none: a pure number (replies in %, ‰ or ppm are converted)".to_string(),
        Declared::Known(u) if u.dimension == Dimension::NONE => {
            format!(
                "`{unit}`: a pure number (1 {unit} = {}); replies in %, ‰ or ppm are converted, a bare number is read in {unit}",
                round(u.factor)
            )
        }
        Declared::Known(u) => {
            let offset = if u.offset == 0.0 { String::new() } else { format!(" + {}", round(u.offset)) };
            format!(
                "`{unit}`: {} (1 {unit} = {}{offset} {}); replies in any unit of it are converted, a bare number is read in {unit}",
                u.dimension.describe(),
                round(u.factor),
                u.dimension.si_unit()
            )
        }
        Declared::Opaque => {
            let hint = suggestion(unit, "").map(|s| format!("; did you mean `{s}`?")).unwrap_or_default();
            format!("`{unit}`: not in n2p's unit table, so opaque: a reply must write `{unit}` or no unit{hint}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_misses_point_at_the_unit() {
        assert_eq!(suggestion("Gpa", "").as_deref(), Some("GPa"));
        assert_eq!(suggestion("KG/M3", "").as_deref(), Some("kg/m^3"));
        assert_eq!(suggestion("mpa", "").as_deref(), Some("MPa` or `mPa"));
        assert_eq!(suggestion("Mohs", ""), None);
        assert_eq!(suggestion("pH", ""), None);
        assert_eq!(suggestion("pascl", "").as_deref(), Some("pascal"));
    }

    #[test]
    fn plugin_check_says_what_a_unit_is() {
        assert!(describe_declared("GPa").contains("a pressure or stress (1 GPa = 1000000000 kg/(m·s^2))"), "{}", describe_declared("GPa"));
        assert!(describe_declared("%").contains("a pure number (1 % = 0.01)"), "{}", describe_declared("%"));
        assert!(describe_declared("Mohs").contains("opaque"), "{}", describe_declared("Mohs"));
        assert!(describe_declared("Gpa").contains("did you mean `GPa`?"), "{}", describe_declared("Gpa"));
        assert!(describe_declared("").starts_with("none"));
    }
}
