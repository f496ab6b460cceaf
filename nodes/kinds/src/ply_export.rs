//! Coloured PLY files of point artifacts: a point cloud in its own colours, point features
//! coloured by their PCA, a property field coloured by value or by most probable material.
//! Plain data in and out, no printing: `n2p cache ply` writes what this returns.

use std::fmt;

use n2p_engine::Digest;

/// A PLY file and what it shows, in words (`1200 points coloured by ...`).
pub struct ColouredPly {
    /// The binary PLY file.
    pub bytes: Vec<u8>,
    pub description: String,
}

#[derive(Debug, Clone, PartialEq)]
pub enum PlyColourError {
    /// The artifact is none of the kinds of points this colours.
    NotPoints(Digest),
    /// The points did not encode as PLY.
    Encode(String),
}

impl fmt::Display for PlyColourError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotPoints(d) => write!(f, "artifact {} is not a point cloud, point features or a property field", d.short()),
            Self::Encode(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for PlyColourError {}

/// The artifact `digest` with content `bytes` as a coloured binary PLY file; `by_material`
/// colours a property field by its most probable material instead of its value.
pub fn coloured_ply(digest: Digest, bytes: Vec<u8>, by_material: bool) -> Result<ColouredPly, PlyColourError> {
    // The readers go by the bytes' own format, not the artifact's type.
    let art = n2p_engine::Artifact { ty: crate::artifacts::types::POINT_CLOUD, digest, bytes: bytes.into() };
    let (ply, description) = if let Ok((cloud, space)) = crate::artifacts::point_cloud_from_artifact(&art) {
        let mut ply = n2p_scene::ply::PlyCloud { positions: cloud.positions.clone(), columns: Vec::new() };
        if let Some(c) = &cloud.colors {
            ply = ply.with_colors(c);
        }
        (ply, format!("{} points ({space:?} space)", cloud.len()))
    } else if let Ok(f) = crate::artifacts::Features::from_artifact(&art)
        && let Some((pos, space)) = &f.positions
    {
        let colours = n2p_scene::colour::pca_colours(&f.vectors, f.dim);
        let ply = n2p_scene::ply::PlyCloud { positions: pos.clone(), columns: Vec::new() }.with_colors(&colours);
        (ply, format!("{} points ({space:?} space) coloured by the PCA of their {}-d `{}` features", pos.len(), f.dim, f.model))
    } else if let Ok(f) = crate::artifacts::PropertyField::from_artifact(&art) {
        let mean = f.centres();
        let (colours, how) = if by_material {
            let idx = crate::regress::material_index(&f);
            let legend: Vec<String> =
                f.materials.iter().enumerate().map(|(k, m)| format!("{} {:?}", m.name, n2p_scene::colour::palette(k))).collect();
            (idx.iter().map(|&k| n2p_scene::colour::palette(k)).collect::<Vec<_>>(), format!("by material: {}", legend.join(", ")))
        } else {
            let (c, lo, hi) = n2p_scene::colour::by_value(&mean);
            (c, format!("by {} from {lo} to {hi} {} (viridis)", f.property, f.unit))
        };
        let mut ply = n2p_scene::ply::PlyCloud { positions: f.positions.clone(), columns: Vec::new() }.with_colors(&colours);
        ply.columns.push((f.property.clone(), n2p_scene::ply::Column::F32(mean)));
        (ply, format!("{} points coloured {how}", f.positions.len()))
    } else {
        return Err(PlyColourError::NotPoints(digest));
    };
    let bytes = ply.to_binary().map_err(|e| PlyColourError::Encode(e.to_string()))?;
    Ok(ColouredPly { bytes, description })
}
