//! `depth_maps`: per-view distance maps with optional opacity.

use serde::{Deserialize, Serialize};

use n2p_engine::Artifact;
use n2p_engine::NodeError;

use super::Space;
use super::bundle::{Bundle, bytes_to_f32s, f32s_to_bytes};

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
