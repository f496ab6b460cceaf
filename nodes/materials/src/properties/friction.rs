//! Kinetic friction against fabric: the paper's prompt, reported per point.

use super::{Builtin, KbValues};
use crate::property::PropertyDef;

pub const PROPERTY: Builtin = Builtin { name: "friction", definition, knowledge: KbValues::Ranges { values: KB, unit: "" } };

fn definition() -> PropertyDef {
    PropertyDef {
        name: "friction".into(),
        unit: String::new(),
        prompt: PROMPT.into(),
        k: 3,
        temperature: 0.01,
        integrated: false,
        units: Vec::new(),
        unit_required: false,
        bare_unit: String::new(),
        examples: Vec::new(),
        // Coefficients above ~2 occur only for adhesive contacts, not sliding on fabric.
        limits: Some((0.0, 5.0)),
    }
}

const PROMPT: &str = "You will be provided with captions that each describe an image. The captions will be delimited with quotes (\"). Based on the caption, give me {k} materials that the surfaces in the image might be made of, along with the kinetic friction coefficient of each material when sliding against a fabric surface. You may provide a range of values for the friction coefficient instead of a single value. Try to consider all the possible surfaces.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: friction coefficient) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high);(material 2: low-high);(material 3: low-high)\nTry to provide as narrow of a range as possible for the friction coefficient.";

/// The knowledge base's values, per material of [`crate::kb::MATERIALS`] (a test checks every
/// material has one): `(material, low, high)`, kinetic against fabric (the least certain column).
const KB: &[(&str, f64, f64)] = &[
    ("oak wood", 0.3, 0.5),
    ("pine wood", 0.3, 0.5),
    ("plywood", 0.3, 0.5),
    ("MDF", 0.3, 0.45),
    ("bamboo", 0.3, 0.45),
    ("wicker", 0.35, 0.5),
    ("steel", 0.2, 0.4),
    ("stainless steel", 0.2, 0.35),
    ("aluminum", 0.25, 0.4),
    ("cast iron", 0.25, 0.4),
    ("brass", 0.2, 0.35),
    ("copper", 0.2, 0.35),
    ("glass", 0.2, 0.35),
    ("ceramic", 0.3, 0.45),
    ("marble", 0.3, 0.5),
    ("concrete", 0.4, 0.6),
    ("ABS plastic", 0.3, 0.45),
    ("polypropylene", 0.25, 0.4),
    ("polyethylene", 0.2, 0.35),
    ("acrylic", 0.3, 0.45),
    ("polycarbonate", 0.3, 0.45),
    ("rubber", 0.6, 0.9),
    ("silicone", 0.5, 0.8),
    ("foam", 0.5, 0.8),
    ("fabric", 0.5, 0.7),
    ("leather", 0.4, 0.6),
    ("cardboard", 0.3, 0.5),
    ("cork", 0.4, 0.6),
    ("wax", 0.3, 0.5),
];
