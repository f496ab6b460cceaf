//! The `radiance_field` artifact: configuration, weights, occupancy grid, the world-to-field
//! transform and the training cameras (so `n2p field render` can show any view).

use serde::{Deserialize, Serialize};

use n2p_engine::Artifact;
use n2p_engine::NodeError;

use crate::artifacts::{Bundle, bytes_to_f32s, f32s_to_bytes};
use n2p_nerf::background::EnvironmentMap;
use n2p_nerf::net::{FieldConfig, Layout};
use n2p_nerf::render::{MarchConfig, Occupancy};
use n2p_nerf::train::Field;
use n2p_scene::{Camera, FieldTransform};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldHeader {
    pub format: u32,
    pub config: FieldConfig,
    pub march: MarchConfig,
    pub transform: FieldTransform,
    pub occupancy_res: usize,
    /// Which backend trained it (`cpu`).
    pub backend: String,
    pub steps: usize,
    pub final_psnr: f32,
    pub cameras: Vec<Camera>,
    /// Rows of the learned background's environment map (section `background`), if trained.
    #[serde(default)]
    pub background_rows: Option<usize>,
}

pub fn to_bytes(field: &Field, backend: &str, steps: usize, final_psnr: f32, cameras: Vec<Camera>) -> Result<Vec<u8>, NodeError> {
    let header = FieldHeader {
        format: 1,
        config: field.config.clone(),
        march: field.march,
        transform: field.transform,
        occupancy_res: field.occupancy.res,
        backend: backend.into(),
        steps,
        final_psnr,
        cameras,
        background_rows: field.background.as_ref().map(|b| b.rows),
    };
    let mut b = Bundle::new(&header)?;
    b.push("params", f32s_to_bytes(&field.params));
    let dens: Vec<f32> = field.occupancy.density.iter().map(|d| if *d == f32::MAX { -1.0 } else { *d }).collect();
    b.push("occupancy_density", f32s_to_bytes(&dens));
    b.push("occupied", field.occupancy.occupied.iter().map(|o| u8::from(*o)).collect());
    if let Some(bg) = &field.background {
        b.push("background", f32s_to_bytes(&bg.logits.iter().flatten().copied().collect::<Vec<f32>>()));
    }
    Ok(b.to_bytes())
}

pub fn from_artifact(a: &Artifact) -> Result<(Field, FieldHeader), NodeError> {
    from_bytes(&a.bytes, &format!("radiance field {}", a.digest.short()))
}

pub fn from_bytes(bytes: &[u8], what: &str) -> Result<(Field, FieldHeader), NodeError> {
    let b = Bundle::from_bytes(bytes, what)?;
    let h: FieldHeader = b.header(what)?;
    let layout = Layout::new(&h.config);
    let params = b.section("params").and_then(bytes_to_f32s).ok_or_else(|| NodeError::failed(format!("{what} has no weights")))?;
    if params.len() != layout.total {
        return Err(NodeError::failed(format!("{what} holds {} weights, its configuration needs {}", params.len(), layout.total)));
    }
    let cells = h.occupancy_res.pow(3);
    let density: Vec<f32> = b
        .section("occupancy_density")
        .and_then(bytes_to_f32s)
        .ok_or_else(|| NodeError::failed(format!("{what} has no occupancy grid")))?
        .into_iter()
        .map(|d| if d < 0.0 { f32::MAX } else { d })
        .collect();
    let occupied: Vec<bool> =
        b.section("occupied").ok_or_else(|| NodeError::failed(format!("{what} has no occupancy grid")))?.iter().map(|v| *v != 0).collect();
    if density.len() != cells || occupied.len() != cells {
        return Err(NodeError::failed(format!("{what}: occupancy grid size does not match its resolution")));
    }
    let background = match h.background_rows {
        None => None,
        Some(rows) => {
            let mut map = EnvironmentMap::new(rows);
            let logits = b.section("background").and_then(bytes_to_f32s).unwrap_or_default();
            if rows < 2 || logits.len() != map.logits.len() * 3 {
                return Err(NodeError::failed(format!("{what}: its background map does not match its size ({rows} rows)")));
            }
            for (t, v) in map.logits.iter_mut().zip(logits.chunks_exact(3)) {
                *t = [v[0], v[1], v[2]];
            }
            Some(map)
        }
    };
    let field = Field {
        background,
        config: h.config.clone(),
        layout,
        params,
        occupancy: Occupancy { res: h.occupancy_res, density, occupied },
        transform: h.transform,
        march: h.march,
    };
    Ok((field, h))
}
