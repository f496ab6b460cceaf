//! The world around a synthetic object: a textured floor under it and a backdrop, so a scene
//! can be rendered as a camera without masks sees it. The floor is in the depth maps; the
//! backdrop is beyond the sensor's range (depth 0), as a sky or a far wall is for phone LiDAR.

use glam::{DVec2, DVec3};

use super::Tex;
use super::shading::{albedo, lit};

pub(super) struct Floor {
    pub texture: Tex,
    /// The floor's height: the object's lowest point, so it stands on it.
    pub z: f64,
    pub centre: DVec2,
    pub half: f64,
}

pub(super) struct World {
    pub floor: Option<Floor>,
    pub backdrop: DVec3,
}

impl World {
    /// What a ray sees when that is not the object (hit at `object_t`, if at all): the floor's
    /// colour and distance, or the backdrop at infinity. `None`: the object is in front.
    pub fn seen(&self, o: DVec3, d: DVec3, object_t: Option<f64>, seed: u64) -> Option<(DVec3, f64)> {
        let floor = self.floor.as_ref().and_then(|f| {
            // Seen from above only: a camera under the floor sees its back, which is never drawn.
            if d.z >= -1e-12 || o.z <= f.z {
                return None;
            }
            let t = (f.z - o.z) / d.z;
            let p = o + d * t;
            ((p.truncate() - f.centre).abs().max_element() <= f.half).then_some((f, t, p))
        });
        match (floor, object_t) {
            (Some((_, t, _)), Some(ot)) if ot <= t => None,
            (None, Some(_)) => None,
            (Some((f, t, p)), _) => {
                let local = p - f.centre.extend(f.z);
                let (colour, spec) = albedo(&f.texture, local, DVec3::Z, seed.wrapping_add(101));
                Some((lit(colour, spec, DVec3::Z, -d), t))
            }
            (None, None) => Some((self.backdrop, f64::INFINITY)),
        }
    }
}
