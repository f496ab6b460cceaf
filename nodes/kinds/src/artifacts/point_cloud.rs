//! `point_cloud`: positions with optional colours, and which space they are in.

use serde::{Deserialize, Serialize};

use n2p_engine::Artifact;
use n2p_engine::NodeError;

use super::bundle::{Bundle, bytes_to_f32s, f32s_to_bytes};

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
pub fn point_cloud_to_bytes(cloud: &n2p_scene::geometry::PointCloud, space: Space) -> Result<Vec<u8>, NodeError> {
    let mut b = Bundle::new(&PointCloudHeader { format: 1, space, count: cloud.len(), colors: cloud.colors.is_some() })?;
    b.push("positions", f32s_to_bytes(&cloud.positions.iter().flatten().copied().collect::<Vec<f32>>()));
    if let Some(c) = &cloud.colors {
        b.push("colors", c.iter().flatten().copied().collect());
    }
    Ok(b.to_bytes())
}

pub fn point_cloud_from_artifact(a: &Artifact) -> Result<(n2p_scene::geometry::PointCloud, Space), NodeError> {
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
    Ok((n2p_scene::geometry::PointCloud { positions, colors }, h.space))
}
