//! Shore hardness (A or D): the paper's prompt, reported per point on one scale (A 0-100, D
//! 100-200).

use super::{Builtin, KbValues};
use crate::property::{PropertyDef, UnitSpec};

pub const PROPERTY: Builtin = Builtin { name: "hardness", definition, knowledge: KbValues::Shore(KB) };

fn definition() -> PropertyDef {
    PropertyDef {
        name: "hardness".into(),
        unit: "shore (A 0-100, D 100-200)".into(),
        prompt: PROMPT.into(),
        k: 3,
        temperature: 0.01,
        integrated: false,
        units: vec![UnitSpec::new(&["shorea", "a"], 1.0, 0.0), UnitSpec::new(&["shored", "d"], 1.0, 100.0)],
        unit_required: true,
        bare_unit: String::new(),
        examples: Vec::new(),
        limits: Some((0.0, 200.0)),
    }
}

const PROMPT: &str = "You will be provided with captions that each describe an image of an object. The captions will be delimited with quotes (\"). Based on the caption, give me {k} materials that the object might be made of, along with the hardness of each of those materials. Choose whether to use Shore A hardness or Shore D hardness depending on the material. You may provide a range of values for hardness instead of a single value. Try to consider all the possible parts of the object.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: hardness, Shore A/D) tuples, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high, <Shore A or Shore D>);(material 2: low-high, <Shore A or Shore D>);(material 3: low-high, <Shore A or Shore D>)\nMake sure to use Shore A or Shore D hardness, not Mohs hardness.";

/// The knowledge base's values, per material of [`crate::kb::MATERIALS`] (a test checks every
/// material has one): `(material, low, high)`, as written: on the Shore `scale` (`'A'` or `'D'`).
const KB: &[(&str, f64, f64, char)] = &[
    ("oak wood", 70.0, 80.0, 'D'),
    ("pine wood", 60.0, 70.0, 'D'),
    ("plywood", 60.0, 75.0, 'D'),
    ("MDF", 60.0, 75.0, 'D'),
    ("bamboo", 65.0, 75.0, 'D'),
    ("wicker", 50.0, 65.0, 'D'),
    ("steel", 90.0, 99.0, 'D'),
    ("stainless steel", 90.0, 99.0, 'D'),
    ("aluminum", 85.0, 95.0, 'D'),
    ("cast iron", 90.0, 99.0, 'D'),
    ("brass", 90.0, 99.0, 'D'),
    ("copper", 90.0, 99.0, 'D'),
    ("glass", 90.0, 99.0, 'D'),
    ("ceramic", 90.0, 99.0, 'D'),
    ("marble", 90.0, 99.0, 'D'),
    ("concrete", 90.0, 99.0, 'D'),
    ("ABS plastic", 70.0, 85.0, 'D'),
    ("polypropylene", 65.0, 75.0, 'D'),
    ("polyethylene", 55.0, 70.0, 'D'),
    ("acrylic", 80.0, 90.0, 'D'),
    ("polycarbonate", 75.0, 85.0, 'D'),
    ("rubber", 50.0, 90.0, 'A'),
    ("silicone", 20.0, 80.0, 'A'),
    ("foam", 10.0, 30.0, 'A'),
    ("fabric", 10.0, 30.0, 'A'),
    ("leather", 50.0, 80.0, 'A'),
    ("cardboard", 60.0, 90.0, 'A'),
    ("cork", 40.0, 60.0, 'A'),
    ("wax", 40.0, 60.0, 'D'),
];
