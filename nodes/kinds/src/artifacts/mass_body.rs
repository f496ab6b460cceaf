//! `mass_body`: how an integrated mass is distributed in space (total, centre of mass, inertia
//! tensor), computed by `integrate` over the same cells or cuboids as the mass itself, so the
//! physics export places the mass where the integral put it.

use n2p_engine::{Artifact, NodeError};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MassBody {
    pub format: u32,
    /// `volumetric` or `cuboids`.
    pub method: String,
    /// kg, at the centres of the density and thickness ranges, before `c`.
    pub mass: f64,
    /// World coordinates, metres.
    pub com: [f64; 3],
    /// About the centre of mass, world axes, row-major; kg m^2 for `mass`.
    pub inertia: [[f64; 3]; 3],
}

impl MassBody {
    pub const FORMAT: u32 = 1;

    pub fn to_bytes(&self) -> Vec<u8> {
        super::versioned_to_bytes(self)
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        super::versioned_from_artifact(a, "the mass body")
    }
}

impl super::VersionedJson for MassBody {
    const TYPE: &'static str = "mass_body";
    const FORMAT: u32 = MassBody::FORMAT;
    fn format(&self) -> u32 {
        self.format
    }
}
