//! `scene`: the scene header as JSON and each view's original file bytes as bundle sections.

use n2p_engine::Artifact;
use n2p_engine::NodeError;
use n2p_scene::{Scene, SceneHeader};

use super::bundle::Bundle;

/// A scene as an artifact and back (the scene crate knows nothing of artifacts).
pub trait SceneArtifact: Sized {
    fn to_bytes(&self) -> Result<Vec<u8>, NodeError>;
    fn from_artifact(a: &Artifact) -> Result<Self, NodeError>;
}

impl SceneArtifact for Scene {
    fn to_bytes(&self) -> Result<Vec<u8>, NodeError> {
        let mut b = Bundle::new(&self.header)?;
        for (i, img) in self.images.iter().enumerate() {
            b.push(format!("image/{i}"), img.clone());
            if let Some(m) = &self.masks[i] {
                b.push(format!("mask/{i}"), m.clone());
            }
            if let Some(d) = &self.depths[i] {
                b.push(format!("depth/{i}"), d.clone());
            }
        }
        Ok(b.to_bytes())
    }

    fn from_artifact(a: &Artifact) -> Result<Self, NodeError> {
        let what = format!("scene artifact {}", a.digest.short());
        let b = Bundle::from_bytes(&a.bytes, &what)?;
        let header: SceneHeader = b.header(&what)?;
        if header.format != SceneHeader::FORMAT {
            return Err(NodeError::failed(format!("{what} has format {}, this n2p reads {}", header.format, SceneHeader::FORMAT)));
        }
        let n = header.views.len();
        let mut images = Vec::with_capacity(n);
        let mut masks = Vec::with_capacity(n);
        let mut depths = Vec::with_capacity(n);
        for i in 0..n {
            images.push(b.section(&format!("image/{i}")).ok_or_else(|| NodeError::failed(format!("{what} lacks image {i}")))?.to_vec());
            masks.push(b.section(&format!("mask/{i}")).map(<[u8]>::to_vec));
            depths.push(b.section(&format!("depth/{i}")).map(<[u8]>::to_vec));
        }
        Ok(Self { header, images, masks, depths })
    }
}
