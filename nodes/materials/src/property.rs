//! Properties as data: one definition per property (name, unit, prompt, K, regression
//! temperature, how replies are parsed and normalised, whether it is integrated). Built-in
//! properties (`properties/`) and plugin properties use the same definition.

use serde::{Deserialize, Serialize};

/// A scale of the property's own that the unit table does not read (Shore A and D), and how it
/// converts to the property's canonical unit: `canonical = value * factor + offset`. Units of
/// the table (`g/cm³`, `lb/ft³`, `mm`, `%`) need none: they convert by dimension (docs/units.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnitSpec {
    /// Spellings, compared case-insensitively after removing spaces, `^`, `·`, `*` and brackets.
    pub names: Vec<String>,
    pub factor: f64,
    pub offset: f64,
}

impl UnitSpec {
    pub fn new(names: &[&str], factor: f64, offset: f64) -> Self {
        Self { names: names.iter().map(|s| s.to_string()).collect(), factor, offset }
    }
}

/// A few-shot example: a question's caption and materials, and the reply to learn from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Example {
    pub caption: String,
    pub materials: String,
    pub reply: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PropertyDef {
    pub name: String,
    /// The canonical unit values are normalised to (`kg/m^3`, `m`, `` for unitless), read by the
    /// unit table (n2p-units); a unit outside it is opaque and matched as written.
    pub unit: String,
    /// The system prompt; `{k}` stands for K (see `prompt::system_prompt`).
    pub prompt: String,
    /// How many materials to ask for.
    pub k: usize,
    /// Kernel-regression temperature used downstream.
    pub temperature: f64,
    /// Whether the property is integrated over the object (mass density) or reported per point.
    pub integrated: bool,
    /// Scales of the property's own beyond the unit table (hardness's Shore A and D); usually
    /// empty.
    pub units: Vec<UnitSpec>,
    /// Whether a reply must name a unit (hardness must say Shore A or D).
    pub unit_required: bool,
    /// The unit a number written without one is read in: the one the prompt asks for (thickness
    /// asks in cm). Empty: the canonical unit.
    #[serde(default)]
    pub bare_unit: String,
    /// Few-shot examples sent before the question (thickness has the paper's four).
    #[serde(default)]
    pub examples: Vec<Example>,
    /// Plausible values in the canonical unit, `(low, high)`: a reply outside them misread a unit
    /// or is nonsense, and is refused (and asked again). `None`: any finite value.
    #[serde(default)]
    pub limits: Option<(f64, f64)>,
}
