//! `property_field`: per point, material probabilities and the property's range.

use serde::{Deserialize, Serialize};

use n2p_engine::Artifact;
use n2p_engine::NodeError;

use super::Space;
use super::bundle::{Bundle, bytes_to_f32s, f32s_to_bytes};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PropertyFieldHeader {
    format: u32,
    property: String,
    unit: String,
    materials: Vec<n2p_materials::Entry>,
    count: usize,
    space: Space,
    #[serde(default)]
    method: String,
}

/// `property_field` artifacts: per point, the material probabilities and the property's range.
#[derive(Debug, Clone, PartialEq)]
pub struct PropertyField {
    pub property: String,
    pub unit: String,
    /// The dictionary regressed over: each material's name and value range.
    pub materials: Vec<n2p_materials::Entry>,
    pub positions: Vec<[f32; 3]>,
    pub space: Space,
    /// `count * materials.len()`, row-major.
    pub probabilities: Vec<f32>,
    pub low: Vec<f32>,
    pub high: Vec<f32>,
    /// How the probabilities were found: `clip kernel regression`, `clip retrieval`, `clip
    /// uniform`, or the offline `caption text match`, with the model.
    pub method: String,
}

impl PropertyField {
    /// One material everywhere, each point holding `values[i]` (tests build fields this way).
    #[cfg(test)]
    pub(crate) fn single_material(property: &str, unit: &str, material: &str, positions: Vec<[f32; 3]>, values: Vec<f32>) -> Self {
        let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(f64::from(*v)), b.max(f64::from(*v))));
        Self {
            property: property.into(),
            unit: unit.into(),
            materials: vec![n2p_materials::Entry { name: material.into(), low: lo, high: hi }],
            probabilities: vec![1.0; positions.len()],
            positions,
            space: Space::World,
            low: values.clone(),
            high: values,
            method: "test".into(),
        }
    }

    /// Each point's value: the centre of its range.
    pub fn centres(&self) -> Vec<f32> {
        self.low.iter().zip(&self.high).map(|(a, b)| 0.5 * (a + b)).collect()
    }

    pub fn probs(&self, i: usize) -> &[f32] {
        let k = self.materials.len();
        &self.probabilities[i * k..(i + 1) * k]
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, NodeError> {
        let h = PropertyFieldHeader {
            format: 1,
            property: self.property.clone(),
            unit: self.unit.clone(),
            materials: self.materials.clone(),
            count: self.positions.len(),
            space: self.space,
            method: self.method.clone(),
        };
        let mut b = Bundle::new(&h)?;
        b.push("positions", f32s_to_bytes(&self.positions.iter().flatten().copied().collect::<Vec<f32>>()));
        b.push("probabilities", f32s_to_bytes(&self.probabilities));
        b.push("low", f32s_to_bytes(&self.low));
        b.push("high", f32s_to_bytes(&self.high));
        Ok(b.to_bytes())
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        let what = format!("property field {}", a.digest.short());
        let b = Bundle::from_bytes(&a.bytes, &what)?;
        let h: PropertyFieldHeader = b.header(&what)?;
        let get = |n: &str, len: usize| -> Result<Vec<f32>, NodeError> {
            let v = b.section(n).and_then(bytes_to_f32s).ok_or_else(|| NodeError::failed(format!("{what} has no {n}")))?;
            if v.len() != len {
                return Err(NodeError::failed(format!("{what}: {n} has {} values, expected {len}", v.len())));
            }
            Ok(v)
        };
        let p = get("positions", h.count * 3)?;
        Ok(Self {
            positions: p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            probabilities: get("probabilities", h.count * h.materials.len())?,
            low: get("low", h.count)?,
            high: get("high", h.count)?,
            property: h.property,
            unit: h.unit,
            materials: h.materials,
            space: h.space,
            method: h.method,
        })
    }
}
