//! Units as models and plugins write them. One table ([`TABLE`]) of units with their spellings;
//! [`parse`] reads a written unit (`W/(m·K)`, `W/m-K`, `kg m^-3`, `lb/ft³`, `°F`, `%`) into a
//! [`Unit`]: a [`Dimension`] (exponents of the SI base units) and the factor and offset that take
//! a value in it to SI. The rules for ambiguous spellings are in docs/units.md; tests hold them.
//!
//! Dependency-free on purpose: the plugin SDK compiles this file into guests
//! (plugins/sdk/src/lib.rs), so a plugin's own tests read its unit exactly as the host does.
//! There it is a module, not a crate root: the modules below name each other through `super::`.
//!
//! - `dimension`: [`Dimension`] and [`Unit`];
//! - `table`: [`TABLE`] and [`PREFIXES`], with their sources;
//! - `parse`: reading a text into a [`Unit`] ([`parse`], [`parse_as`], [`parse_folded`], [`declared`]).

mod dimension;
mod parse;
mod table;

pub use dimension::{BASE, Dimension, Unit};
pub use parse::{Declared, UnitError, declared, parse, parse_as, parse_folded, written_power};
pub use table::{PREFIXES, TABLE, UnitDef};

#[cfg(test)]
mod tests {
    use super::dimension::*;
    use super::parse::*;
    use super::table::*;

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
