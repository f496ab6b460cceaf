//! `geometry`: what an object's geometry measured (by `integrate`) or truly is (by
//! `ground_truth`): enclosed volume, surface area and material volume, so `evaluate` can tell a
//! geometry error from a materials error. The quantities are defined in docs/scenes.md,
//! "Enclosed volume and surface area".

use serde::{Deserialize, Serialize};

use n2p_engine::{Artifact, NodeError};

/// One material's counted volume (m^3) at the low, middle and high thickness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialVolume {
    pub material: String,
    pub low_m3: f64,
    pub mid_m3: f64,
    pub high_m3: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    pub format: u32,
    #[serde(default)]
    pub object: Option<String>,
    /// `volumetric`, `cuboids` (measured) or `ground truth (<file>)`.
    pub source: String,
    pub enclosed_volume_m3: f64,
    pub surface_area_m2: f64,
    /// The volume of material counted (mid thickness), or the true one.
    pub material_volume_m3: f64,
    /// Per material (measured only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub materials: Vec<MaterialVolume>,
    /// The true mass held in shells and in solid parts (truth only): a shell's mass follows the
    /// area, a solid's the enclosed volume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shell_mass_kg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solid_mass_kg: Option<f64>,
    /// Set when there is no value (a scene without geometry truth), with the reason.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absent: Option<String>,
}

impl Geometry {
    pub const FORMAT: u32 = 1;

    pub fn absent(object: Option<String>, reason: String) -> Self {
        Self {
            format: Self::FORMAT,
            object,
            source: String::new(),
            enclosed_volume_m3: 0.0,
            surface_area_m2: 0.0,
            material_volume_m3: 0.0,
            materials: Vec::new(),
            shell_mass_kg: None,
            solid_mass_kg: None,
            absent: Some(reason),
        }
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        super::versioned_to_bytes(self)
    }

    pub fn from_artifact(a: &Artifact, what: &str) -> Result<Self, NodeError> {
        super::versioned_from_artifact(a, what)
    }
}

impl super::VersionedJson for Geometry {
    const TYPE: &'static str = "geometry";
    const FORMAT: u32 = Geometry::FORMAT;
    fn format(&self) -> u32 {
        self.format
    }
}
