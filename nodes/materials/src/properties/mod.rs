//! The built-in properties, one file each: its definition (name, canonical unit, prompt, K,
//! regression temperature, reply units, few-shot examples, plausible limits) and the offline
//! knowledge base's values of it. Adding a built-in property is a new file here and one line
//! of [`BUILTIN`] (docs/extending.md).

use crate::kb::Known;
use crate::property::PropertyDef;

/// A built-in property.
pub struct Builtin {
    pub name: &'static str,
    pub definition: fn() -> PropertyDef,
    /// The knowledge base's values, for the offline provider.
    pub knowledge: KbValues,
}

/// How a property's knowledge-base values are stored and written in a reply.
#[derive(Clone, Copy)]
pub enum KbValues {
    /// `(material, low, high)` in `unit`, written `(material: low-high unit)`.
    Ranges { values: &'static [(&'static str, f64, f64)], unit: &'static str },
    /// `(material, low, high, scale)` on the Shore A or D scale, written
    /// `(material: low-high, Shore D)`.
    Shore(&'static [(&'static str, f64, f64, char)]),
}

/// Declares each property's module (`<name>.rs`, defining `PROPERTY`) and lists it in [`BUILTIN`].
macro_rules! builtin_properties {
    ($($module:ident),* $(,)?) => {
        $(mod $module;)*

        /// Every built-in property, in the order `n2p nodes describe` lists them.
        pub const BUILTIN: &[Builtin] = &[$($module::PROPERTY),*];
    };
}

// The table: one line per built-in property.
builtin_properties!(density, thickness, friction, hardness);

/// A built-in property's definition, by name.
pub fn builtin(name: &str) -> Option<PropertyDef> {
    BUILTIN.iter().find(|p| p.name == name).map(|p| (p.definition)())
}

/// The names of the built-in properties.
pub fn names() -> impl Iterator<Item = &'static str> {
    BUILTIN.iter().map(|p| p.name)
}

impl KbValues {
    /// The reply entry for a known material, written as `written` (the name the request used),
    /// `None` when the table has no value for it.
    pub fn entry(&self, m: &Known, written: &str) -> Option<String> {
        match self {
            KbValues::Ranges { values, unit } => values.iter().find(|v| v.0 == m.name).map(|(_, lo, hi)| {
                if unit.is_empty() { format!("({written}: {lo}-{hi})") } else { format!("({written}: {lo}-{hi} {unit})") }
            }),
            KbValues::Shore(values) => {
                values.iter().find(|v| v.0 == m.name).map(|(_, lo, hi, scale)| format!("({written}: {lo}-{hi}, Shore {scale})"))
            }
        }
    }
}

/// The knowledge base's values of a property by name: a built-in one, or an example plugin's.
pub fn knowledge(property: &str) -> Option<KbValues> {
    BUILTIN.iter().find(|p| p.name == property).map(|p| p.knowledge).or_else(|| {
        crate::kb::PLUGIN_PROPERTIES
            .iter()
            .find(|(name, _, _)| *name == property)
            .map(|(_, unit, values)| KbValues::Ranges { values, unit })
    })
}

/// The built-in properties by name, for tests.
#[cfg(test)]
pub(crate) mod testing {
    use super::builtin;
    use crate::property::PropertyDef;

    pub(crate) fn density() -> PropertyDef {
        builtin("density").expect("built in")
    }

    pub(crate) fn thickness() -> PropertyDef {
        builtin("thickness").expect("built in")
    }

    pub(crate) fn friction() -> PropertyDef {
        builtin("friction").expect("built in")
    }

    pub(crate) fn hardness() -> PropertyDef {
        builtin("hardness").expect("built in")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_is_found_by_its_own_name() {
        for p in BUILTIN {
            let def = builtin(p.name).expect("found");
            assert_eq!(def.name, p.name);
            assert!(def.prompt.contains("{k}"), "{}'s prompt has no {{k}}", p.name);
            assert!(def.limits.is_some_and(|(lo, hi)| lo < hi));
        }
        assert!(builtin("colour").is_none());
    }
}
