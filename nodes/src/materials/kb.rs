//! The offline materials knowledge base: common materials with typical ranges of every built-in
//! property (and the example plugin properties), and object-category rules that map caption
//! words to likely materials. It answers the same prompts an LLM gets, in the same reply format,
//! so a pipeline runs end to end with no LLM configured.
//!
//! Values are typical ranges for the materials as found in household objects, compiled from
//! standard engineering references (density and modulus tables of engineering handbooks, the
//! USDA Wood Handbook FPL-GTR-190 for woods, manufacturers' datasheets for polymers and foams);
//! friction is the kinetic coefficient against fabric, the least certain column.

/// `(low, high)`.
pub type Range = (f64, f64);

#[derive(Debug, Clone, PartialEq)]
pub struct Known {
    pub name: &'static str,
    /// Words in a caption that mean this material.
    pub words: &'static [&'static str],
    /// kg/m^3
    pub density: Range,
    /// Kinetic friction against fabric.
    pub friction: Range,
    /// Shore hardness as written: `(low, high, 'A' | 'D')`.
    pub shore: (f64, f64, char),
    /// GPa
    pub youngs_modulus: Range,
    /// W/(m K)
    pub thermal_conductivity: Range,
    /// Typical thickness in household objects, cm.
    pub thickness_cm: Range,
    pub source: &'static str,
}

const HANDBOOK: &str = "engineering handbook tables";
const WOOD: &str = "USDA Wood Handbook (FPL-GTR-190)";
const POLY: &str = "polymer datasheets";

macro_rules! known {
    ($name:expr, [$($w:expr),*], $d:expr, $f:expr, $s:expr, $e:expr, $k:expr, $t:expr, $src:expr) => {
        Known { name: $name, words: &[$($w),*], density: $d, friction: $f, shore: $s, youngs_modulus: $e, thermal_conductivity: $k, thickness_cm: $t, source: $src }
    };
}

pub const MATERIALS: &[Known] = &[
    known!(
        "oak wood",
        ["oak", "wooden", "wood", "hardwood", "walnut", "maple", "beech"],
        (600.0, 900.0),
        (0.3, 0.5),
        (70.0, 80.0, 'D'),
        (10.0, 13.0),
        (0.16, 0.21),
        (1.5, 3.0),
        WOOD
    ),
    known!(
        "pine wood",
        ["pine", "softwood", "spruce", "fir"],
        (400.0, 600.0),
        (0.3, 0.5),
        (60.0, 70.0, 'D'),
        (8.0, 11.0),
        (0.11, 0.15),
        (1.5, 3.0),
        WOOD
    ),
    known!("plywood", ["plywood"], (500.0, 700.0), (0.3, 0.5), (60.0, 75.0, 'D'), (6.0, 9.0), (0.11, 0.15), (1.0, 2.0), WOOD),
    known!(
        "MDF",
        ["mdf", "fiberboard", "particleboard", "laminate"],
        (600.0, 800.0),
        (0.3, 0.45),
        (60.0, 75.0, 'D'),
        (3.0, 4.0),
        (0.1, 0.15),
        (1.2, 2.0),
        WOOD
    ),
    known!("bamboo", ["bamboo"], (600.0, 900.0), (0.3, 0.45), (65.0, 75.0, 'D'), (15.0, 20.0), (0.15, 0.2), (0.5, 1.5), WOOD),
    known!(
        "wicker",
        ["wicker", "rattan", "woven basket"],
        (300.0, 600.0),
        (0.35, 0.5),
        (50.0, 65.0, 'D'),
        (1.0, 3.0),
        (0.07, 0.12),
        (0.3, 1.0),
        WOOD
    ),
    known!(
        "steel",
        ["steel", "metal", "metallic", "iron rod", "chrome", "chromed"],
        (7750.0, 8050.0),
        (0.2, 0.4),
        (90.0, 99.0, 'D'),
        (190.0, 210.0),
        (15.0, 50.0),
        (0.1, 0.3),
        HANDBOOK
    ),
    known!(
        "stainless steel",
        ["stainless"],
        (7700.0, 8000.0),
        (0.2, 0.35),
        (90.0, 99.0, 'D'),
        (190.0, 200.0),
        (14.0, 17.0),
        (0.1, 0.3),
        HANDBOOK
    ),
    known!(
        "aluminum",
        ["aluminum", "aluminium"],
        (2650.0, 2750.0),
        (0.25, 0.4),
        (85.0, 95.0, 'D'),
        (68.0, 71.0),
        (150.0, 240.0),
        (0.1, 0.3),
        HANDBOOK
    ),
    known!(
        "cast iron",
        ["cast iron", "iron"],
        (6900.0, 7300.0),
        (0.25, 0.4),
        (90.0, 99.0, 'D'),
        (100.0, 170.0),
        (45.0, 55.0),
        (0.3, 1.0),
        HANDBOOK
    ),
    known!(
        "brass",
        ["brass", "bronze", "gold"],
        (8400.0, 8800.0),
        (0.2, 0.35),
        (90.0, 99.0, 'D'),
        (100.0, 125.0),
        (100.0, 120.0),
        (0.1, 0.3),
        HANDBOOK
    ),
    known!("copper", ["copper"], (8900.0, 8960.0), (0.2, 0.35), (90.0, 99.0, 'D'), (110.0, 130.0), (380.0, 400.0), (0.1, 0.2), HANDBOOK),
    known!(
        "glass",
        ["glass", "glassy", "transparent", "clear"],
        (2400.0, 2800.0),
        (0.2, 0.35),
        (90.0, 99.0, 'D'),
        (50.0, 90.0),
        (0.8, 1.2),
        (0.3, 0.8),
        HANDBOOK
    ),
    known!(
        "ceramic",
        ["ceramic", "porcelain", "stoneware", "earthenware", "terracotta", "china"],
        (2200.0, 2600.0),
        (0.3, 0.45),
        (90.0, 99.0, 'D'),
        (60.0, 100.0),
        (1.0, 2.0),
        (0.3, 0.8),
        HANDBOOK
    ),
    known!(
        "marble",
        ["marble", "stone", "granite"],
        (2500.0, 2800.0),
        (0.3, 0.5),
        (90.0, 99.0, 'D'),
        (50.0, 70.0),
        (2.0, 3.0),
        (1.0, 3.0),
        HANDBOOK
    ),
    known!(
        "concrete",
        ["concrete", "cement"],
        (2200.0, 2500.0),
        (0.4, 0.6),
        (90.0, 99.0, 'D'),
        (25.0, 40.0),
        (0.8, 1.8),
        (2.0, 6.0),
        HANDBOOK
    ),
    known!("ABS plastic", ["abs"], (1020.0, 1080.0), (0.3, 0.45), (70.0, 85.0, 'D'), (2.0, 2.6), (0.15, 0.2), (0.2, 0.5), POLY),
    known!(
        "polypropylene",
        ["plastic", "polypropylene"],
        (890.0, 920.0),
        (0.25, 0.4),
        (65.0, 75.0, 'D'),
        (1.3, 1.8),
        (0.1, 0.22),
        (0.1, 0.4),
        POLY
    ),
    known!(
        "polyethylene",
        ["polyethylene", "hdpe"],
        (910.0, 970.0),
        (0.2, 0.35),
        (55.0, 70.0, 'D'),
        (0.8, 1.2),
        (0.33, 0.5),
        (0.1, 0.4),
        POLY
    ),
    known!(
        "acrylic",
        ["acrylic", "plexiglass", "perspex"],
        (1170.0, 1200.0),
        (0.3, 0.45),
        (80.0, 90.0, 'D'),
        (2.8, 3.3),
        (0.17, 0.2),
        (0.3, 1.0),
        POLY
    ),
    known!(
        "polycarbonate",
        ["polycarbonate"],
        (1200.0, 1220.0),
        (0.3, 0.45),
        (75.0, 85.0, 'D'),
        (2.2, 2.5),
        (0.19, 0.22),
        (0.2, 0.5),
        POLY
    ),
    known!(
        "rubber",
        ["rubber", "rubbery", "tire", "tyre"],
        (900.0, 1300.0),
        (0.6, 0.9),
        (50.0, 90.0, 'A'),
        (0.01, 0.1),
        (0.13, 0.2),
        (0.3, 1.0),
        POLY
    ),
    known!("silicone", ["silicone"], (1100.0, 1300.0), (0.5, 0.8), (20.0, 80.0, 'A'), (0.001, 0.05), (0.2, 0.3), (0.2, 0.5), POLY),
    known!(
        "foam",
        ["foam", "padded", "cushioned", "upholstered", "sponge"],
        (20.0, 80.0),
        (0.5, 0.8),
        (10.0, 30.0, 'A'),
        (0.0005, 0.01),
        (0.02, 0.05),
        (3.0, 15.0),
        POLY
    ),
    known!(
        "fabric",
        ["fabric", "cloth", "textile", "upholstered", "woven", "cotton", "linen", "velvet", "polyester", "canvas"],
        (300.0, 800.0),
        (0.5, 0.7),
        (10.0, 30.0, 'A'),
        (0.01, 1.0),
        (0.04, 0.08),
        (0.1, 0.5),
        HANDBOOK
    ),
    known!("leather", ["leather", "suede"], (800.0, 1000.0), (0.4, 0.6), (50.0, 80.0, 'A'), (0.1, 0.5), (0.14, 0.16), (0.1, 0.3), HANDBOOK),
    known!(
        "cardboard",
        ["cardboard", "paper", "carton", "paperboard"],
        (600.0, 800.0),
        (0.3, 0.5),
        (60.0, 90.0, 'A'),
        (1.0, 4.0),
        (0.05, 0.1),
        (0.1, 0.5),
        HANDBOOK
    ),
    known!("cork", ["cork"], (120.0, 240.0), (0.4, 0.6), (40.0, 60.0, 'A'), (0.01, 0.05), (0.04, 0.05), (0.3, 1.0), HANDBOOK),
    known!("wax", ["wax", "candle"], (900.0, 980.0), (0.3, 0.5), (40.0, 60.0, 'D'), (0.1, 0.3), (0.2, 0.25), (1.0, 5.0), HANDBOOK),
];

/// Object categories and the materials such objects are usually made of, most likely first.
pub const CATEGORIES: &[(&[&str], &[&str])] = &[
    (&["chair", "armchair"], &["oak wood", "steel", "fabric", "foam", "polypropylene"]),
    (&["table", "desk"], &["oak wood", "steel", "glass", "MDF", "aluminum"]),
    (&["sofa", "couch", "ottoman", "pouf", "footstool", "loveseat"], &["fabric", "foam", "pine wood", "steel", "leather"]),
    (&["bed", "mattress", "headboard"], &["pine wood", "fabric", "foam", "steel", "MDF"]),
    (&["stool", "bench"], &["oak wood", "steel", "polypropylene", "leather", "foam"]),
    (&["shelf", "shelves", "rack", "bookcase", "bookshelf"], &["MDF", "steel", "oak wood", "aluminum", "polypropylene"]),
    (&["cabinet", "dresser", "drawer", "drawers", "nightstand", "wardrobe"], &["MDF", "oak wood", "steel", "glass", "polypropylene"]),
    (&["mug", "cup", "teacup"], &["ceramic", "glass", "stainless steel", "polypropylene", "silicone"]),
    (&["bowl", "plate", "dish", "vase", "jar", "pot"], &["ceramic", "glass", "polypropylene", "stainless steel", "marble"]),
    (&["pan", "skillet", "kettle", "saucepan"], &["stainless steel", "aluminum", "cast iron", "polypropylene", "copper"]),
    (&["bottle"], &["glass", "polyethylene", "aluminum", "stainless steel", "polypropylene"]),
    (&["lamp", "light", "lantern"], &["steel", "glass", "polypropylene", "fabric", "ceramic"]),
    (&["box", "container", "bin", "crate", "case", "storage"], &["polypropylene", "cardboard", "pine wood", "steel", "ABS plastic"]),
    (&["frame", "mirror"], &["oak wood", "aluminum", "polypropylene", "glass", "MDF"]),
    (&["pillow", "cushion"], &["fabric", "foam", "polypropylene", "leather", "rubber"]),
    (&["rug", "carpet", "mat"], &["fabric", "rubber", "polypropylene", "foam", "leather"]),
    (&["basket"], &["wicker", "polypropylene", "fabric", "steel", "bamboo"]),
    (&["fan", "speaker", "clock", "phone", "remote", "keyboard", "monitor"], &["ABS plastic", "aluminum", "steel", "glass", "rubber"]),
    (&["planter", "flowerpot"], &["ceramic", "polypropylene", "concrete", "terracotta", "steel"]),
    (&["candle"], &["wax", "glass", "ceramic", "steel", "aluminum"]),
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
    for (cat_words, mats) in CATEGORIES {
        if cat_words.iter().any(|c| ws.iter().any(|w| w == c || w.trim_end_matches('s') == *c)) {
            for name in mats.iter() {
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

    #[test]
    fn every_material_is_consistent() {
        for m in MATERIALS {
            for (what, (lo, hi)) in [
                ("density", m.density),
                ("friction", m.friction),
                ("E", m.youngs_modulus),
                ("k", m.thermal_conductivity),
                ("t", m.thickness_cm),
            ] {
                assert!(lo > 0.0 && lo <= hi, "{}: {what} {lo}..{hi}", m.name);
            }
            assert!(matches!(m.shore.2, 'A' | 'D') && m.shore.0 <= m.shore.1 && m.shore.1 <= 100.0, "{}", m.name);
        }
        for (_, mats) in CATEGORIES {
            for name in mats.iter() {
                assert!(find(name).is_some(), "category material {name} is not in the table");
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
    use super::super::grammar::parse_reply;
    use super::super::property::density;
    use super::super::provider::{Offline, Provider, Request, proposal_messages};

    /// For every synthetic scene, the offline proposal for its description names its true materials.
    #[test]
    fn the_knowledge_base_proposes_each_synthetic_scenes_true_materials() {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../graphs/scenes");
        let mut checked = 0;
        for e in std::fs::read_dir(&dir).expect("graphs/scenes") {
            let path = e.expect("entry").path();
            if path.extension().is_none_or(|x| x != "ron") {
                continue;
            }
            let obj = crate::synth::Object::load(&path).expect("loads");
            let req = Request {
                model: "kb".into(),
                messages: proposal_messages(&density(), &obj.desc.description, None),
                temperature: None,
                seed: None,
                max_tokens: None,
                json_schema: None,
            };
            let reply = Offline.complete(&req).expect("answers");
            let names: Vec<String> =
                parse_reply(&reply.text, &density(), Some(5)).expect("parses").into_iter().map(|e| e.name.to_lowercase()).collect();
            for truth in obj.desc.materials.keys() {
                assert!(names.iter().any(|n| n.contains(&truth.to_lowercase())), "{}: `{truth}` not among {names:?}", path.display());
            }
            checked += 1;
        }
        assert!(checked >= 4);
    }
}
