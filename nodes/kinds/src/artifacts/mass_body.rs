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
        // Serialising plain numbers and strings cannot fail.
        serde_json::to_vec_pretty(self).unwrap_or_default()
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        let v: Self = serde_json::from_slice(&a.bytes)
            .map_err(|e| NodeError::failed(format!("the mass body ({}) is not a mass_body artifact: {e}", a.digest.short())))?;
        if v.format != Self::FORMAT {
            return Err(NodeError::failed(format!("the mass body has mass_body format {}, this n2p reads {}", v.format, Self::FORMAT)));
        }
        Ok(v)
    }
}
