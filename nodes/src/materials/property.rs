//! Properties as data: one definition per property (name, unit, prompt, K, regression
//! temperature, how replies are parsed and normalised, whether it is integrated). Built-in
//! properties and plugin properties use the same definition.

use serde::{Deserialize, Serialize};

/// A unit a reply may use, and how it converts to the property's canonical unit:
/// `canonical = value * factor + offset`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnitSpec {
    /// Spellings, compared case-insensitively after removing spaces, `^`, `·`, `*` and brackets
    /// (so `kg/m^3`, `kg/m³`, `kg / m3` and `kg m^-3` are all one unit).
    pub names: Vec<String>,
    pub factor: f64,
    pub offset: f64,
}

impl UnitSpec {
    pub fn new(names: &[&str], factor: f64, offset: f64) -> Self {
        Self { names: names.iter().map(|s| s.to_string()).collect(), factor, offset }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PropertyDef {
    pub name: String,
    /// The canonical unit values are normalised to (`kg/m^3`, `m`, `` for unitless).
    pub unit: String,
    /// The system prompt; `{k}` is replaced by K.
    pub prompt: String,
    /// How many materials to ask for.
    pub k: usize,
    /// Kernel-regression temperature used downstream.
    pub temperature: f64,
    /// Whether the property is integrated over the object (mass density) or reported per point.
    pub integrated: bool,
    /// Units replies may use. Empty: the value is unitless.
    pub units: Vec<UnitSpec>,
    /// Whether a reply must name a unit (hardness must say Shore A or D).
    pub unit_required: bool,
}

impl PropertyDef {
    pub fn system_prompt(&self) -> String {
        self.prompt.replace("{k}", &self.k.to_string())
    }

    /// The user message: the caption in double quotes (the paper's format).
    pub fn user_message(&self, caption: &str) -> String {
        format!("\"{caption}\"")
    }
}

pub fn density() -> PropertyDef {
    PropertyDef {
        name: "density".into(),
        unit: "kg/m^3".into(),
        prompt: "You will be provided with captions that each describe an image of an object. The captions will be delimited with quotes (\"). Based on the caption, give me {k} materials that the object might be made of, along with the mass densities (in kg/m^3) of each of those materials. You may provide a range of values for the mass density instead of a single value. Try to consider all the possible parts of the object. Do not include coatings like \"paint\" in your answer.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: mass density) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high kg/m^3);(material 2: low-high kg/m^3);(material 3: low-high kg/m^3);(material 4: low-high kg/m^3);(material 5: low-high kg/m^3)".into(),
        k: 5,
        temperature: 0.1,
        integrated: true,
        units: vec![
            UnitSpec::new(&["kg/m3", "kgm-3", "kg/cubicmeter", "kg/cubicmetre"], 1.0, 0.0),
            UnitSpec::new(&["g/cm3", "gcm-3", "g/cc", "g/ml"], 1000.0, 0.0),
            UnitSpec::new(&["t/m3"], 1000.0, 0.0),
        ],
        unit_required: false,
    }
}

pub fn thickness() -> PropertyDef {
    PropertyDef {
        name: "thickness".into(),
        unit: "m".into(),
        prompt: "You will be provided with captions that each describe an image of an object, along with a set of possible materials used to make the object. For each material, estimate the thickness (in cm) of that material in the object. You may provide a range of values for the thickness instead of a single value.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: thickness) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high cm);(material 2: low-high cm);(material 3: low-high cm);(material 4: low-high cm);(material 5: low-high cm)".into(),
        k: 5,
        temperature: 0.1,
        integrated: true,
        units: vec![UnitSpec::new(&["cm"], 0.01, 0.0), UnitSpec::new(&["mm"], 0.001, 0.0), UnitSpec::new(&["m"], 1.0, 0.0), UnitSpec::new(&["in", "inch", "inches"], 0.0254, 0.0)],
        // The prompt asks for cm; a bare number is read as cm (the first unit).
        unit_required: false,
    }
}

pub fn friction() -> PropertyDef {
    PropertyDef {
        name: "friction".into(),
        unit: String::new(),
        prompt: "You will be provided with captions that each describe an image. The captions will be delimited with quotes (\"). Based on the caption, give me {k} materials that the surfaces in the image might be made of, along with the kinetic friction coefficient of each material when sliding against a fabric surface. You may provide a range of values for the friction coefficient instead of a single value. Try to consider all the possible surfaces.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: friction coefficient) pairs, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high);(material 2: low-high);(material 3: low-high)\nTry to provide as narrow of a range as possible for the friction coefficient.".into(),
        k: 3,
        temperature: 0.01,
        integrated: false,
        units: Vec::new(),
        unit_required: false,
    }
}

pub fn hardness() -> PropertyDef {
    PropertyDef {
        name: "hardness".into(),
        unit: "shore (A 0-100, D 100-200)".into(),
        prompt: "You will be provided with captions that each describe an image of an object. The captions will be delimited with quotes (\"). Based on the caption, give me {k} materials that the object might be made of, along with the hardness of each of those materials. Choose whether to use Shore A hardness or Shore D hardness depending on the material. You may provide a range of values for hardness instead of a single value. Try to consider all the possible parts of the object.\n\nFormat Requirement:\nYou must provide your answer as a list of {k} (material: hardness, Shore A/D) tuples, each separated by a semi-colon (;). Do not include any other text in your answer, as it will be parsed by a code script later. Your answer must look like:\n(material 1: low-high, <Shore A or Shore D>);(material 2: low-high, <Shore A or Shore D>);(material 3: low-high, <Shore A or Shore D>)\nMake sure to use Shore A or Shore D hardness, not Mohs hardness.".into(),
        k: 3,
        temperature: 0.01,
        integrated: false,
        units: vec![UnitSpec::new(&["shorea", "a"], 1.0, 0.0), UnitSpec::new(&["shored", "d"], 1.0, 100.0)],
        unit_required: true,
    }
}

/// The built-in properties, by name.
pub fn builtin(name: &str) -> Option<PropertyDef> {
    match name {
        "density" => Some(density()),
        "thickness" => Some(thickness()),
        "friction" => Some(friction()),
        "hardness" => Some(hardness()),
        _ => None,
    }
}

pub const BUILTIN_NAMES: [&str; 4] = ["density", "thickness", "friction", "hardness"];

/// The paper's few-shot examples for thickness: (caption, materials, reply).
pub const THICKNESS_EXAMPLES: [(&str, &str, &str); 4] = [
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

/// The thickness user message (REFERENCE section 3).
pub fn thickness_user_message(caption: &str, materials: &[String]) -> String {
    format!("Caption: \"{caption}\" Materials: \"{}\"", materials.join(", "))
}
