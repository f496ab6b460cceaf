//! Thickness of each material in the object: the paper's prompt with its four few-shot
//! examples; mass integrates density times thickness.

use super::{Builtin, KbValues};
use crate::property::{Example, PropertyDef};

pub const PROPERTY: Builtin = Builtin { name: "thickness", definition, knowledge: KbValues::Ranges { values: KB, unit: "cm" } };

fn definition() -> PropertyDef {
    PropertyDef {
        name: "thickness".into(),
        unit: "m".into(),
        prompt: PROMPT.into(),
        k: 5,
        temperature: 0.1,
        integrated: true,
        units: Vec::new(),
        unit_required: false,
        // The prompt asks for cm.
        bare_unit: "cm".into(),
        examples: EXAMPLES
            .iter()
            .map(|(caption, materials, reply)| Example {
                caption: caption.to_string(),
                materials: materials.to_string(),
                reply: reply.to_string(),
            })
            .collect(),
        // Walls of household objects; a solid block thicker than 2 m is no shell.
        limits: Some((0.0, 2.0)),
    }
}

const PROMPT: &str = "You will be provided with captions that each describe an image of an object, along with a set of possible materials used to make the object. For each material, estimate the thickness (in cm) of that material in the object. You may provide a range of values for the thickness instead of a single value.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: thickness) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high cm);(material 2: low-high cm);(material 3: low-high cm);(material 4: low-high cm);(material 5: low-high cm)";

/// The paper's few-shot examples: (caption, materials, reply).
const EXAMPLES: [(&str, &str, &str); 4] = [
    (
        "a lamp with a white shade",
        "fabric, plastic, metal, ceramic, glass",
        "(fabric: 0.1-0.2 cm);(plastic: 0.3-1.0 cm);(metal: 0.1-0.2 cm);(ceramic: 0.2-0.5 cm);(glass: 0.3-0.8 cm)",
    ),
    (
        "a grey ottoman",
        "wood, fabric, foam, metal, plastic",
        "(wood: 2.0-4.0 cm);(fabric: 0.2-0.5 cm);(foam: 5.0-15.0 cm);(metal: 0.1-0.2 cm);(plastic: 0.5-1.0 cm)",
    ),
    (
        "a white frame",
        "plastic, wood, aluminum, steel, glass",
        "(plastic: 0.1-0.3 cm);(wood: 1.0-1.5 cm);(aluminum: 0.1-0.3 cm);(steel: 0.1-0.2 cm);(glass: 0.2-0.5 cm)",
    ),
    (
        "a metal rack with three shelves",
        "steel, aluminum, wood, plastic, iron",
        "(steel: 0.1-0.2 cm);(aluminum: 0.1-0.3 cm);(wood: 1.0-2.0 cm);(plastic: 0.5-1.0 cm);(iron: 0.5-1.0 cm)",
    ),
];

/// The knowledge base's values, per material of [`crate::kb::MATERIALS`] (a test checks every
/// material has one): `(material, low, high)`: typical thickness in household objects, in cm.
const KB: &[(&str, f64, f64)] = &[
    ("oak wood", 1.5, 3.0),
    ("pine wood", 1.5, 3.0),
    ("plywood", 1.0, 2.0),
    ("MDF", 1.2, 2.0),
    ("bamboo", 0.5, 1.5),
    ("wicker", 0.3, 1.0),
    ("steel", 0.1, 0.3),
    ("stainless steel", 0.1, 0.3),
    ("aluminum", 0.1, 0.3),
    ("cast iron", 0.3, 1.0),
    ("brass", 0.1, 0.3),
    ("copper", 0.1, 0.2),
    ("glass", 0.3, 0.8),
    ("ceramic", 0.3, 0.8),
    ("marble", 1.0, 3.0),
    ("concrete", 2.0, 6.0),
    ("ABS plastic", 0.2, 0.5),
    ("polypropylene", 0.1, 0.4),
    ("polyethylene", 0.1, 0.4),
    ("acrylic", 0.3, 1.0),
    ("polycarbonate", 0.2, 0.5),
    ("rubber", 0.3, 1.0),
    ("silicone", 0.2, 0.5),
    ("foam", 3.0, 15.0),
    ("fabric", 0.1, 0.5),
    ("leather", 0.1, 0.3),
    ("cardboard", 0.1, 0.5),
    ("cork", 0.3, 1.0),
    ("wax", 1.0, 5.0),
];
