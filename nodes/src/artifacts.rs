//! Artifact formats shared by built-in kinds. Each is JSON with a format version, so artifacts
//! stay readable by `n2p cache cat` and by users' own scripts.

use serde::{Deserialize, Serialize};

use n2p_engine::NodeError;
use n2p_engine::registry::Artifact;

/// A scalar property with its range (`scalar_range`): a mass in kg, a friction coefficient.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScalarRange {
    pub format: u32,
    /// What is measured, e.g. `mass`.
    pub property: String,
    pub unit: String,
    pub low: f64,
    pub high: f64,
    /// Which object this is about (a scene name), when known.
    #[serde(default)]
    pub object: Option<String>,
    /// How the value was found (for a mass, the method of the density field it integrates).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<String>,
    /// Set when there is no value, with the reason (a scene without ground truth); `low` and
    /// `high` are then meaningless. Consumers that need a value refuse it, `evaluate` skips it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absent: Option<String>,
}

impl ScalarRange {
    pub const FORMAT: u32 = 1;

    /// The point estimate: the centre of the range, as the paper evaluates it.
    pub fn point(&self) -> f64 {
        0.5 * (self.low + self.high)
    }

    /// No value, and why.
    pub fn absent(property: &str, unit: &str, object: Option<String>, reason: String) -> Self {
        Self {
            format: Self::FORMAT,
            property: property.into(),
            unit: unit.into(),
            low: 0.0,
            high: 0.0,
            object,
            method: None,
            absent: Some(reason),
        }
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        // Serialising plain numbers and strings cannot fail.
        serde_json::to_vec_pretty(self).unwrap_or_default()
    }

    pub fn from_artifact(a: &Artifact, what: &str) -> Result<Self, NodeError> {
        let v: Self = serde_json::from_slice(&a.bytes)
            .map_err(|e| NodeError::failed(format!("{what} ({}) is not a scalar_range artifact: {e}", a.digest.short())))?;
        if v.format != Self::FORMAT {
            return Err(NodeError::failed(format!("{what} has scalar_range format {}, this n2p reads {}", v.format, Self::FORMAT)));
        }
        Ok(v)
    }
}

/// A container for artifacts with bulk data: a JSON header and named binary sections.
///
/// ```text
/// b"N2PBNDL1" | u64 header length | header JSON | u64 section count |
///   per section: u64 name length | name | u64 data length | data        (all little-endian)
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bundle {
    pub header: Vec<u8>,
    pub sections: Vec<(String, Vec<u8>)>,
}

const BUNDLE_MAGIC: &[u8; 8] = b"N2PBNDL1";

impl Bundle {
    pub fn new<T: Serialize>(header: &T) -> Result<Self, NodeError> {
        let header = serde_json::to_vec(header).map_err(|e| NodeError::failed(format!("serialising an artifact header: {e}")))?;
        Ok(Self { header, sections: Vec::new() })
    }

    pub fn push(&mut self, name: impl Into<String>, data: Vec<u8>) {
        self.sections.push((name.into(), data));
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let total: usize = 24 + self.header.len() + self.sections.iter().map(|(n, d)| 16 + n.len() + d.len()).sum::<usize>();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(BUNDLE_MAGIC);
        out.extend_from_slice(&(self.header.len() as u64).to_le_bytes());
        out.extend_from_slice(&self.header);
        out.extend_from_slice(&(self.sections.len() as u64).to_le_bytes());
        for (name, data) in &self.sections {
            out.extend_from_slice(&(name.len() as u64).to_le_bytes());
            out.extend_from_slice(name.as_bytes());
            out.extend_from_slice(&(data.len() as u64).to_le_bytes());
            out.extend_from_slice(data);
        }
        out
    }

    pub fn from_bytes(bytes: &[u8], what: &str) -> Result<Self, NodeError> {
        let bad = |why: &str| NodeError::failed(format!("{what} is not a valid n2p bundle: {why}"));
        let mut r = Reader { bytes, pos: 0 };
        if r.take(8).ok_or_else(|| bad("too short"))? != BUNDLE_MAGIC {
            return Err(bad("wrong magic"));
        }
        let hl = r.u64().ok_or_else(|| bad("truncated header length"))? as usize;
        let header = r.take(hl).ok_or_else(|| bad("truncated header"))?.to_vec();
        let n = r.u64().ok_or_else(|| bad("truncated section count"))? as usize;
        let mut sections = Vec::with_capacity(n.min(1 << 16));
        for _ in 0..n {
            let nl = r.u64().ok_or_else(|| bad("truncated section"))? as usize;
            let name = String::from_utf8(r.take(nl).ok_or_else(|| bad("truncated section name"))?.to_vec())
                .map_err(|_| bad("section name is not UTF-8"))?;
            let dl = r.u64().ok_or_else(|| bad("truncated section"))? as usize;
            let data = r.take(dl).ok_or_else(|| bad("truncated section data"))?.to_vec();
            sections.push((name, data));
        }
        if r.pos != bytes.len() {
            return Err(bad("trailing bytes"));
        }
        Ok(Self { header, sections })
    }

    pub fn header<T: for<'de> Deserialize<'de>>(&self, what: &str) -> Result<T, NodeError> {
        serde_json::from_slice(&self.header).map_err(|e| NodeError::failed(format!("{what} has an unreadable header: {e}")))
    }

    pub fn section(&self, name: &str) -> Option<&[u8]> {
        self.sections.iter().find(|(n, _)| n == name).map(|(_, d)| d.as_slice())
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }

    fn u64(&mut self) -> Option<u64> {
        self.take(8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    }
}

/// f32 slices as little-endian bytes and back.
pub fn f32s_to_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub fn bytes_to_f32s(b: &[u8]) -> Option<Vec<f32>> {
    if !b.len().is_multiple_of(4) {
        return None;
    }
    Some(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundles_round_trip_and_reject_truncation() {
        let mut b = Bundle::new(&serde_json::json!({"a": 1})).expect("header");
        b.push("x", vec![1, 2, 3]);
        b.push("empty", Vec::new());
        let bytes = b.to_bytes();
        assert_eq!(Bundle::from_bytes(&bytes, "t").expect("parses"), b);
        assert_eq!(b.section("x"), Some(&[1u8, 2, 3][..]));
        for cut in [0, 7, 12, bytes.len() - 1] {
            assert!(Bundle::from_bytes(&bytes[..cut], "t").is_err(), "cut at {cut}");
        }
        let floats = [1.5f32, -2.0, 0.0];
        assert_eq!(bytes_to_f32s(&f32s_to_bytes(&floats)).as_deref(), Some(&floats[..]));
    }
}

/// Which space positions are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Space {
    /// The capture's own units (metres for real data).
    World,
    /// The normalised space a field trains in (see `scene::FieldTransform`).
    Field,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PointCloudHeader {
    format: u32,
    space: Space,
    count: usize,
    colors: bool,
}

/// `point_cloud` artifacts: positions (f32) and optional RGB colours.
pub fn point_cloud_to_bytes(cloud: &crate::geometry::PointCloud, space: Space) -> Result<Vec<u8>, NodeError> {
    let mut b = Bundle::new(&PointCloudHeader { format: 1, space, count: cloud.len(), colors: cloud.colors.is_some() })?;
    b.push("positions", f32s_to_bytes(&cloud.positions.iter().flatten().copied().collect::<Vec<f32>>()));
    if let Some(c) = &cloud.colors {
        b.push("colors", c.iter().flatten().copied().collect());
    }
    Ok(b.to_bytes())
}

pub fn point_cloud_from_artifact(a: &Artifact) -> Result<(crate::geometry::PointCloud, Space), NodeError> {
    let what = format!("point cloud {}", a.digest.short());
    let b = Bundle::from_bytes(&a.bytes, &what)?;
    let h: PointCloudHeader = b.header(&what)?;
    let flat = b.section("positions").and_then(bytes_to_f32s).ok_or_else(|| NodeError::failed(format!("{what} has no positions")))?;
    if flat.len() != h.count * 3 {
        return Err(NodeError::failed(format!("{what} holds {} coordinates for {} points", flat.len(), h.count)));
    }
    let positions = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let colors = match (h.colors, b.section("colors")) {
        (true, Some(c)) if c.len() == h.count * 3 => Some(c.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()),
        (true, _) => return Err(NodeError::failed(format!("{what} lacks its colours"))),
        (false, _) => None,
    };
    Ok((crate::geometry::PointCloud { positions, colors }, h.space))
}

/// `depth_maps` artifacts: one map per view of Euclidean distance from the camera centre, in
/// world units (the convention the NeRF path's rendered depth uses), 0 where unknown, with the
/// accumulated opacity where a field rendered it.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMaps {
    pub sizes: Vec<(u32, u32)>,
    pub distance: Vec<Vec<f32>>,
    pub opacity: Option<Vec<Vec<f32>>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct DepthMapsHeader {
    format: u32,
    convention: String,
    space: Space,
    sizes: Vec<(u32, u32)>,
    opacity: bool,
}

impl DepthMaps {
    pub fn to_bytes(&self) -> Result<Vec<u8>, NodeError> {
        let header = DepthMapsHeader {
            format: 1,
            convention: "distance".into(),
            space: Space::World,
            sizes: self.sizes.clone(),
            opacity: self.opacity.is_some(),
        };
        let mut b = Bundle::new(&header)?;
        for (i, d) in self.distance.iter().enumerate() {
            b.push(format!("distance/{i}"), f32s_to_bytes(d));
        }
        if let Some(op) = &self.opacity {
            for (i, o) in op.iter().enumerate() {
                b.push(format!("opacity/{i}"), f32s_to_bytes(o));
            }
        }
        Ok(b.to_bytes())
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        let what = format!("depth maps {}", a.digest.short());
        let b = Bundle::from_bytes(&a.bytes, &what)?;
        let h: DepthMapsHeader = b.header(&what)?;
        let read = |prefix: &str, i: usize, (w, hgt): (u32, u32)| -> Result<Vec<f32>, NodeError> {
            let v = b
                .section(&format!("{prefix}/{i}"))
                .and_then(bytes_to_f32s)
                .ok_or_else(|| NodeError::failed(format!("{what} lacks {prefix} {i}")))?;
            if v.len() != (w * hgt) as usize {
                return Err(NodeError::failed(format!("{what}: {prefix} {i} has {} values for {w}x{hgt}", v.len())));
            }
            Ok(v)
        };
        let distance = h.sizes.iter().enumerate().map(|(i, s)| read("distance", i, *s)).collect::<Result<_, _>>()?;
        let opacity =
            if h.opacity { Some(h.sizes.iter().enumerate().map(|(i, s)| read("opacity", i, *s)).collect::<Result<_, _>>()?) } else { None };
        Ok(Self { sizes: h.sizes, distance, opacity })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct FeaturesHeader {
    format: u32,
    /// What produced the embeddings (a CLIP model name), so incompatible spaces are not mixed.
    model: String,
    dim: usize,
    count: usize,
    /// Text features name each row (material names); point features have positions.
    names: Option<Vec<String>>,
    space: Option<Space>,
}

/// `features` artifacts: L2-normalised embeddings, either of points (with positions) or of
/// texts (with their strings).
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    pub model: String,
    pub dim: usize,
    pub vectors: Vec<f32>,
    pub positions: Option<(Vec<[f32; 3]>, Space)>,
    pub names: Option<Vec<String>>,
}

impl Features {
    pub fn count(&self) -> usize {
        self.vectors.len() / self.dim.max(1)
    }

    pub fn row(&self, i: usize) -> &[f32] {
        &self.vectors[i * self.dim..(i + 1) * self.dim]
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, NodeError> {
        let h = FeaturesHeader {
            format: 1,
            model: self.model.clone(),
            dim: self.dim,
            count: self.count(),
            names: self.names.clone(),
            space: self.positions.as_ref().map(|p| p.1),
        };
        let mut b = Bundle::new(&h)?;
        b.push("vectors", f32s_to_bytes(&self.vectors));
        if let Some((p, _)) = &self.positions {
            b.push("positions", f32s_to_bytes(&p.iter().flatten().copied().collect::<Vec<f32>>()));
        }
        Ok(b.to_bytes())
    }

    pub fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        let what = format!("features {}", a.digest.short());
        let b = Bundle::from_bytes(&a.bytes, &what)?;
        let h: FeaturesHeader = b.header(&what)?;
        let vectors = b.section("vectors").and_then(bytes_to_f32s).ok_or_else(|| NodeError::failed(format!("{what} has no vectors")))?;
        if vectors.len() != h.count * h.dim {
            return Err(NodeError::failed(format!("{what}: {} values for {} vectors of {}", vectors.len(), h.count, h.dim)));
        }
        let positions = match (b.section("positions").and_then(bytes_to_f32s), h.space) {
            (Some(p), Some(space)) if p.len() == h.count * 3 => Some((p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(), space)),
            (None, None) => None,
            _ => return Err(NodeError::failed(format!("{what}: positions do not match its vectors"))),
        };
        if let Some(n) = &h.names
            && n.len() != h.count
        {
            return Err(NodeError::failed(format!("{what}: {} names for {} vectors", n.len(), h.count)));
        }
        Ok(Self { model: h.model, dim: h.dim, vectors, positions, names: h.names })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PropertyFieldHeader {
    format: u32,
    property: String,
    unit: String,
    materials: Vec<crate::materials::Entry>,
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
    pub materials: Vec<crate::materials::Entry>,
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
            materials: vec![crate::materials::Entry { name: material.into(), low: lo, high: hi }],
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
