//! The offline materials knowledge base: common materials, the words captions use for them, and
//! kinds of object that map caption words to likely materials and to each material's thickness
//! in that kind (or that it is solid). Each built-in property keeps
//! its own values of these materials in its file under `properties/`; the example plugin
//! properties' values are here. The offline provider answers from them in the reply format the
//! prompts ask for, so a pipeline runs end to end with no LLM configured.
//!
//! Values are typical ranges for the materials as found in household objects, compiled from
//! standard engineering references (density and modulus tables of engineering handbooks, the
//! USDA Wood Handbook FPL-GTR-190 for woods, manufacturers' datasheets for polymers and foams);
//! friction is the kinetic coefficient against fabric, the least certain column.

mod caption;
mod kinds;

pub use caption::{KindMatch, kind_of, kind_thickness, thickness_note};
pub use kinds::{CATEGORIES, Category, SOLID_CM, Thick, Wall};

use caption::{occurrences, tokens};

/// A material the knowledge base knows.
#[derive(Debug, Clone, PartialEq)]
pub struct Known {
    pub name: &'static str,
    /// Words in a caption that mean this material.
    pub words: &'static [&'static str],
    /// Where its values come from.
    pub source: &'static str,
}

const HANDBOOK: &str = "engineering handbook tables";
const WOOD: &str = "USDA Wood Handbook (FPL-GTR-190)";
const POLY: &str = "polymer datasheets";

pub const MATERIALS: &[Known] = &[
    Known { name: "oak wood", words: &["oak", "wooden", "wood", "hardwood", "walnut", "maple", "beech"], source: WOOD },
    Known { name: "pine wood", words: &["pine", "softwood", "spruce", "fir"], source: WOOD },
    Known { name: "plywood", words: &["plywood"], source: WOOD },
    Known { name: "MDF", words: &["mdf", "fiberboard", "particleboard", "laminate"], source: WOOD },
    Known { name: "bamboo", words: &["bamboo"], source: WOOD },
    Known { name: "wicker", words: &["wicker", "rattan", "woven basket"], source: WOOD },
    Known { name: "steel", words: &["steel", "metal", "metallic", "iron rod", "chrome", "chromed"], source: HANDBOOK },
    Known { name: "stainless steel", words: &["stainless"], source: HANDBOOK },
    Known { name: "aluminum", words: &["aluminum", "aluminium"], source: HANDBOOK },
    Known { name: "cast iron", words: &["cast iron", "iron"], source: HANDBOOK },
    Known { name: "brass", words: &["brass", "bronze", "gold"], source: HANDBOOK },
    Known { name: "copper", words: &["copper"], source: HANDBOOK },
    Known { name: "glass", words: &["glass", "glassy", "transparent", "clear"], source: HANDBOOK },
    Known { name: "ceramic", words: &["ceramic", "porcelain", "stoneware", "earthenware", "terracotta", "china"], source: HANDBOOK },
    Known { name: "marble", words: &["marble", "stone", "granite"], source: HANDBOOK },
    Known { name: "concrete", words: &["concrete", "cement"], source: HANDBOOK },
    Known { name: "ABS plastic", words: &["abs"], source: POLY },
    Known { name: "polypropylene", words: &["plastic", "polypropylene"], source: POLY },
    Known { name: "polyethylene", words: &["polyethylene", "hdpe"], source: POLY },
    Known { name: "acrylic", words: &["acrylic", "plexiglass", "perspex"], source: POLY },
    Known { name: "polycarbonate", words: &["polycarbonate"], source: POLY },
    Known { name: "rubber", words: &["rubber", "rubbery", "tire", "tyre"], source: POLY },
    Known { name: "silicone", words: &["silicone"], source: POLY },
    Known { name: "foam", words: &["foam", "padded", "cushioned", "upholstered", "sponge"], source: POLY },
    Known {
        name: "fabric",
        words: &["fabric", "cloth", "textile", "upholstered", "woven", "cotton", "linen", "velvet", "polyester", "canvas"],
        source: HANDBOOK,
    },
    Known { name: "leather", words: &["leather", "suede"], source: HANDBOOK },
    Known { name: "cardboard", words: &["cardboard", "paper", "carton", "paperboard"], source: HANDBOOK },
    Known { name: "cork", words: &["cork"], source: HANDBOOK },
    Known { name: "wax", words: &["wax", "candle"], source: HANDBOOK },
];

/// A property's values per material: `(material, low, high)`.
pub type Values = &'static [(&'static str, f64, f64)];

/// Values of the example plugin properties (plugins/examples), so the offline provider answers
/// them too: `(property, unit as replies write it, per material (name, low, high))`.
pub const PLUGIN_PROPERTIES: &[(&str, &str, Values)] =
    &[("youngs_modulus", "GPa", YOUNGS_MODULUS_GPA), ("thermal_conductivity", "W/mK", THERMAL_CONDUCTIVITY)];

const YOUNGS_MODULUS_GPA: &[(&str, f64, f64)] = &[
    ("oak wood", 10.0, 13.0),
    ("pine wood", 8.0, 11.0),
    ("plywood", 6.0, 9.0),
    ("MDF", 3.0, 4.0),
    ("bamboo", 15.0, 20.0),
    ("wicker", 1.0, 3.0),
    ("steel", 190.0, 210.0),
    ("stainless steel", 190.0, 200.0),
    ("aluminum", 68.0, 71.0),
    ("cast iron", 100.0, 170.0),
    ("brass", 100.0, 125.0),
    ("copper", 110.0, 130.0),
    ("glass", 50.0, 90.0),
    ("ceramic", 60.0, 100.0),
    ("marble", 50.0, 70.0),
    ("concrete", 25.0, 40.0),
    ("ABS plastic", 2.0, 2.6),
    ("polypropylene", 1.3, 1.8),
    ("polyethylene", 0.8, 1.2),
    ("acrylic", 2.8, 3.3),
    ("polycarbonate", 2.2, 2.5),
    ("rubber", 0.01, 0.1),
    ("silicone", 0.001, 0.05),
    ("foam", 0.0005, 0.01),
    ("fabric", 0.01, 1.0),
    ("leather", 0.1, 0.5),
    ("cardboard", 1.0, 4.0),
    ("cork", 0.01, 0.05),
    ("wax", 0.1, 0.3),
];

const THERMAL_CONDUCTIVITY: &[(&str, f64, f64)] = &[
    ("oak wood", 0.16, 0.21),
    ("pine wood", 0.11, 0.15),
    ("plywood", 0.11, 0.15),
    ("MDF", 0.1, 0.15),
    ("bamboo", 0.15, 0.2),
    ("wicker", 0.07, 0.12),
    ("steel", 15.0, 50.0),
    ("stainless steel", 14.0, 17.0),
    ("aluminum", 150.0, 240.0),
    ("cast iron", 45.0, 55.0),
    ("brass", 100.0, 120.0),
    ("copper", 380.0, 400.0),
    ("glass", 0.8, 1.2),
    ("ceramic", 1.0, 2.0),
    ("marble", 2.0, 3.0),
    ("concrete", 0.8, 1.8),
    ("ABS plastic", 0.15, 0.2),
    ("polypropylene", 0.1, 0.22),
    ("polyethylene", 0.33, 0.5),
    ("acrylic", 0.17, 0.2),
    ("polycarbonate", 0.19, 0.22),
    ("rubber", 0.13, 0.2),
    ("silicone", 0.2, 0.3),
    ("foam", 0.02, 0.05),
    ("fabric", 0.04, 0.08),
    ("leather", 0.14, 0.16),
    ("cardboard", 0.05, 0.1),
    ("cork", 0.04, 0.05),
    ("wax", 0.2, 0.25),
];

const FALLBACK: &[&str] = &["polypropylene", "oak wood", "steel", "fabric", "glass"];

pub fn find(name: &str) -> Option<&'static Known> {
    let lower = name.to_lowercase();
    MATERIALS
        .iter()
        .find(|m| m.name.eq_ignore_ascii_case(name))
        .or_else(|| MATERIALS.iter().find(|m| m.words.iter().any(|w| lower.contains(w)) || lower.contains(&m.name.to_lowercase())))
}

fn words(text: &str) -> Vec<String> {
    text.to_lowercase().split(|c: char| !c.is_alphanumeric()).filter(|w| !w.is_empty()).map(String::from).collect()
}

/// The `k` most likely materials for a caption: materials the caption names, then its object
/// category's usual materials, then common ones.
pub fn materials_for(caption: &str, k: usize) -> Vec<&'static Known> {
    let ws = words(caption);
    let lower = caption.to_lowercase();
    let mut out: Vec<&'static Known> = Vec::new();
    let push = |m: &'static Known, out: &mut Vec<&'static Known>| {
        if !out.iter().any(|o| o.name == m.name) {
            out.push(m);
        }
    };
    // Materials named in the caption, in the order they appear.
    let mut named: Vec<(usize, &'static Known)> = Vec::new();
    for m in MATERIALS {
        let pos = m
            .words
            .iter()
            .filter_map(|w| if w.contains(' ') { lower.find(w) } else { ws.iter().position(|x| x == w).map(|p| p * 1000) })
            .min();
        if let Some(p) = pos {
            named.push((p, m));
        }
    }
    named.sort_by_key(|(p, _)| *p);
    for (_, m) in named {
        push(m, &mut out);
    }
    let toks = tokens(caption);
    for cat in CATEGORIES {
        if cat.words.iter().any(|w| !occurrences(&toks, w).is_empty()) {
            for name in cat.materials {
                if let Some(m) = find(name) {
                    push(m, &mut out);
                }
            }
        }
    }
    for name in FALLBACK {
        if let Some(m) = find(name) {
            push(m, &mut out);
        }
    }
    out.truncate(k);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::properties::{BUILTIN, KbValues};

    #[test]
    fn every_material_has_a_consistent_value_of_every_property() {
        for m in MATERIALS {
            for p in BUILTIN {
                let (lo, hi) = match p.knowledge {
                    KbValues::Ranges { values, .. } => values.iter().find(|v| v.0 == m.name).map(|v| (v.1, v.2)),
                    KbValues::Shore(values) => values.iter().find(|v| v.0 == m.name).map(|v| {
                        assert!(matches!(v.3, 'A' | 'D') && v.2 <= 100.0, "{}: shore {v:?}", m.name);
                        (v.1, v.2)
                    }),
                }
                .unwrap_or_else(|| panic!("{} has no {} value", m.name, p.name));
                assert!(lo > 0.0 && lo <= hi, "{}: {} {lo}..{hi}", m.name, p.name);
            }
            for (property, _, values) in PLUGIN_PROPERTIES {
                let v = values.iter().find(|v| v.0 == m.name).unwrap_or_else(|| panic!("{} has no {property}", m.name));
                assert!(v.1 > 0.0 && v.1 <= v.2, "{}: {property} {v:?}", m.name);
            }
        }
    }

    #[test]
    fn captions_map_to_their_materials() {
        let names = |c: &str, k| materials_for(c, k).iter().map(|m| m.name).collect::<Vec<_>>();
        assert_eq!(names("a wooden chair with a cushioned seat", 5), ["oak wood", "foam", "steel", "fabric", "polypropylene"]);
        assert_eq!(names("a white ceramic coffee mug", 3), ["ceramic", "glass", "stainless steel"]);
        assert_eq!(names("something", 2), ["polypropylene", "oak wood"]);
    }
}

#[cfg(test)]
mod scene_tests {
    use crate::grammar::parse_reply;
    use crate::offline::Offline;
    use crate::prompt::proposal_request;
    use crate::properties;
    use crate::provider::Provider;

    /// For every synthetic scene, the offline proposal for its description names its true materials.
    #[test]
    fn the_knowledge_base_proposes_each_synthetic_scenes_true_materials() {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../graphs/scenes");
        let density = properties::builtin("density").expect("built in");
        let mut checked = 0;
        for e in std::fs::read_dir(&dir).expect("graphs/scenes") {
            let path = e.expect("entry").path();
            if path.extension().is_none_or(|x| x != "ron") {
                continue;
            }
            let obj = n2p_scene::synth::Object::load(&path).expect("loads");
            let req = proposal_request(&density, &obj.desc.description, None);
            let reply = Offline.complete(&req).expect("answers");
            let names: Vec<String> =
                parse_reply(&reply.text, &density, Some(5)).expect("parses").into_iter().map(|e| e.name.to_lowercase()).collect();
            for truth in obj.desc.materials.keys() {
                assert!(names.iter().any(|n| n.contains(&truth.to_lowercase())), "{}: `{truth}` not among {names:?}", path.display());
            }
            checked += 1;
        }
        assert!(checked >= 4);
    }
}
