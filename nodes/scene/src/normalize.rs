//! The one transform between world space (the capture's units, metres for real data) and field
//! space, the normalised space a radiance field trains in ("ns units" in REFERENCE). It does
//! what nerfstudio's default data parser does for the reference code: orient the mean camera up
//! vector to +Z ("up"), centre on the mean camera position ("poses"), and scale so the largest
//! camera coordinate is 1 (`auto_scale_poses`), so every camera lies in the ±1 box.
//!
//! `field = scale · R · (world − centre)`; lengths scale by `scale` (world = ns / scale).

use glam::{DMat3, DMat4, DVec3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FieldTransform {
    pub rotation: DMat3,
    pub centre: DVec3,
    pub scale: f64,
}

impl FieldTransform {
    pub const IDENTITY: Self = Self { rotation: DMat3::IDENTITY, centre: DVec3::ZERO, scale: 1.0 };

    /// The reference normalisation for a set of OpenGL camera-to-world poses.
    pub fn from_poses(poses: &[DMat4]) -> Self {
        if poses.is_empty() {
            return Self::IDENTITY;
        }
        let n = poses.len() as f64;
        let centre = poses.iter().map(|p| p.w_axis.truncate()).sum::<DVec3>() / n;
        let up = poses.iter().map(|p| p.y_axis.truncate()).sum::<DVec3>();
        let rotation = if up.length_squared() > 1e-18 { rotation_between(up.normalize(), DVec3::Z) } else { DMat3::IDENTITY };
        let max = poses.iter().map(|p| (rotation * (p.w_axis.truncate() - centre)).abs().max_element()).fold(0.0f64, f64::max);
        let scale = if max > 1e-12 { 1.0 / max } else { 1.0 };
        Self { rotation, centre, scale }
    }

    pub fn world_to_field(&self, p: DVec3) -> DVec3 {
        self.scale * (self.rotation * (p - self.centre))
    }

    pub fn field_to_world(&self, p: DVec3) -> DVec3 {
        self.rotation.transpose() * (p / self.scale) + self.centre
    }

    /// Field-space points (f32, as artifacts hold them) in world space.
    pub fn points_to_world(&self, points: &[[f32; 3]]) -> Vec<[f32; 3]> {
        points.iter().map(|p| self.field_to_world(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)).as_vec3().to_array()).collect()
    }

    /// A world-space length in field units.
    pub fn length_to_field(&self, l: f64) -> f64 {
        l * self.scale
    }

    pub fn length_to_world(&self, l: f64) -> f64 {
        l / self.scale
    }

    /// A camera-to-world pose expressed in field space.
    pub fn pose_to_field(&self, c2w: DMat4) -> DMat4 {
        let r = self.rotation * DMat3::from_mat4(c2w);
        let t = self.world_to_field(c2w.w_axis.truncate());
        DMat4::from_cols(r.x_axis.extend(0.0), r.y_axis.extend(0.0), r.z_axis.extend(0.0), t.extend(1.0))
    }
}

/// The rotation taking unit vector `a` onto unit vector `b` (Rodrigues; a half turn when opposite).
pub fn rotation_between(a: DVec3, b: DVec3) -> DMat3 {
    let v = a.cross(b);
    let c = a.dot(b);
    if c < -1.0 + 1e-12 {
        // Opposite: rotate by pi about any axis perpendicular to a.
        let axis = if a.x.abs() < 0.9 { a.cross(DVec3::X) } else { a.cross(DVec3::Y) }.normalize();
        return DMat3::from_axis_angle(axis, std::f64::consts::PI);
    }
    let k = DMat3::from_cols(DVec3::new(0.0, v.z, -v.y), DVec3::new(-v.z, 0.0, v.x), DVec3::new(v.y, -v.x, 0.0));
    DMat3::IDENTITY + k + k * k * (1.0 / (1.0 + c))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(eye: DVec3, up_tilt: f64) -> DMat4 {
        // A camera whose up vector is tilted about X by `up_tilt` radians.
        let r = DMat3::from_rotation_x(up_tilt);
        DMat4::from_cols(r.x_axis.extend(0.0), r.y_axis.extend(0.0), r.z_axis.extend(0.0), eye.extend(1.0))
    }

    #[test]
    fn poses_end_up_centred_upright_and_in_the_unit_box() {
        let poses: Vec<DMat4> = (0..8)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 8.0;
                pose(DVec3::new(10.0 + 3.0 * a.cos(), 5.0 + 3.0 * a.sin(), 2.0 + 0.5 * (i % 2) as f64), 0.3)
            })
            .collect();
        let t = FieldTransform::from_poses(&poses);
        let centres: Vec<DVec3> = poses.iter().map(|p| t.world_to_field(p.w_axis.truncate())).collect();
        let max = centres.iter().map(|c| c.abs().max_element()).fold(0.0, f64::max);
        assert!((max - 1.0).abs() < 1e-12, "largest coordinate is 1, got {max}");
        let mean = centres.iter().sum::<DVec3>() / centres.len() as f64;
        assert!(mean.length() < 1e-12, "centred: {mean}");
        // The mean up vector now points along +Z.
        let up = poses.iter().map(|p| t.pose_to_field(*p).y_axis.truncate()).sum::<DVec3>().normalize();
        assert!((up - DVec3::Z).length() < 1e-9, "{up}");
    }

    #[test]
    fn round_trips_points_and_lengths() {
        let t = FieldTransform {
            rotation: rotation_between(DVec3::new(1.0, 2.0, 3.0).normalize(), DVec3::Z),
            centre: DVec3::new(1.0, -2.0, 0.5),
            scale: 0.25,
        };
        let p = DVec3::new(3.0, 4.0, -5.0);
        assert!((t.field_to_world(t.world_to_field(p)) - p).length() < 1e-12);
        let q = DVec3::new(-1.0, 0.0, 2.0);
        let d_world = (p - q).length();
        let d_field = (t.world_to_field(p) - t.world_to_field(q)).length();
        assert!((t.length_to_field(d_world) - d_field).abs() < 1e-12);
        assert!((rotation_between(DVec3::Z, DVec3::NEG_Z) * DVec3::Z - DVec3::NEG_Z).length() < 1e-12);
    }
}
