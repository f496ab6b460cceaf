//! Mass density: the paper's prompt (REFERENCE section 3), integrated over the object for mass.

use super::{Builtin, KbValues};
use crate::property::PropertyDef;

pub const PROPERTY: Builtin = Builtin { name: "density", definition, knowledge: KbValues::Ranges { values: KB, unit: "kg/m^3" } };

fn definition() -> PropertyDef {
    PropertyDef {
        name: "density".into(),
        unit: "kg/m^3".into(),
        prompt: PROMPT.into(),
        k: 5,
        temperature: 0.1,
        integrated: true,
        units: Vec::new(),
        unit_required: false,
        bare_unit: String::new(),
        examples: Vec::new(),
        // Osmium, the densest element, is 22,590 kg/m^3: anything denser is a misread unit.
        limits: Some((0.0, 25_000.0)),
    }
}

const PROMPT: &str = "You will be provided with captions that each describe an image of an object. The captions will be delimited with quotes (\"). Based on the caption, give me {k} materials that the object might be made of, along with the mass densities (in kg/m^3) of each of those materials. You may provide a range of values for the mass density instead of a single value. Try to consider all the possible parts of the object. Do not include coatings like \"paint\" in your answer.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: mass density) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high kg/m^3);(material 2: low-high kg/m^3);(material 3: low-high kg/m^3);(material 4: low-high kg/m^3);(material 5: low-high kg/m^3)";

/// The knowledge base's values, per material of [`crate::kb::MATERIALS`] (a test checks every
/// material has one): `(material, low, high)` in kg/m^3.
const KB: &[(&str, f64, f64)] = &[
    ("oak wood", 600.0, 900.0),
    ("pine wood", 400.0, 600.0),
    ("plywood", 500.0, 700.0),
    ("MDF", 600.0, 800.0),
    ("bamboo", 600.0, 900.0),
    ("wicker", 300.0, 600.0),
    ("steel", 7750.0, 8050.0),
    ("stainless steel", 7700.0, 8000.0),
    ("aluminum", 2650.0, 2750.0),
    ("cast iron", 6900.0, 7300.0),
    ("brass", 8400.0, 8800.0),
    ("copper", 8900.0, 8960.0),
    ("glass", 2400.0, 2800.0),
    ("ceramic", 2200.0, 2600.0),
    ("marble", 2500.0, 2800.0),
    ("concrete", 2200.0, 2500.0),
    ("ABS plastic", 1020.0, 1080.0),
    ("polypropylene", 890.0, 920.0),
    ("polyethylene", 910.0, 970.0),
    ("acrylic", 1170.0, 1200.0),
    ("polycarbonate", 1200.0, 1220.0),
    ("rubber", 900.0, 1300.0),
    ("silicone", 1100.0, 1300.0),
    ("foam", 20.0, 80.0),
    ("fabric", 300.0, 800.0),
    ("leather", 800.0, 1000.0),
    ("cardboard", 600.0, 800.0),
    ("cork", 120.0, 240.0),
    ("wax", 900.0, 980.0),
];
