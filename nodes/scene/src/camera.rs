//! Camera models of nerfstudio's `transforms.json` and the projection between world points and
//! pixels. Conventions (REFERENCE section 6): camera-to-world matrices are OpenGL (+X right, +Y up,
//! looking along -Z); projection flips y and z to OpenCV, then `uv = K · distort(x/z, y/z)`.
//! Pixel coordinates are continuous with pixel centres at +0.5: pixel (i, j) covers
//! [i, i+1) x [j, j+1) and its centre is (i + 0.5, j + 0.5).

use glam::{DMat3, DMat4, DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// Lens distortion, nerfstudio's OPENCV model: radial k1..k4 (k4 the r^8 term) and tangential p1, p2.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub k3: f64,
    pub k4: f64,
    pub p1: f64,
    pub p2: f64,
}

impl Distortion {
    pub fn is_identity(&self) -> bool {
        *self == Distortion::default()
    }

    /// Normalised undistorted image coordinates to distorted ones.
    pub fn distort(&self, p: DVec2) -> DVec2 {
        let (x, y) = (p.x, p.y);
        let r = x * x + y * y;
        let d = 1.0 + r * (self.k1 + r * (self.k2 + r * (self.k3 + r * self.k4)));
        DVec2::new(x * d + 2.0 * self.p1 * x * y + self.p2 * (r + 2.0 * x * x), y * d + 2.0 * self.p2 * x * y + self.p1 * (r + 2.0 * y * y))
    }

    /// Inverts [`Distortion::distort`] by Newton's method (as nerfstudio does), from the distorted
    /// point as the first guess.
    pub fn undistort(&self, pd: DVec2) -> DVec2 {
        if self.is_identity() {
            return pd;
        }
        let mut p = pd;
        for _ in 0..20 {
            let f = self.distort(p) - pd;
            if f.length_squared() < 1e-24 {
                break;
            }
            // Jacobian by central differences: exact enough and independent of the model's form.
            let h = 1e-7;
            let jx = (self.distort(p + DVec2::new(h, 0.0)) - self.distort(p - DVec2::new(h, 0.0))) / (2.0 * h);
            let jy = (self.distort(p + DVec2::new(0.0, h)) - self.distort(p - DVec2::new(0.0, h))) / (2.0 * h);
            let det = jx.x * jy.y - jy.x * jx.y;
            if det.abs() < 1e-12 {
                break;
            }
            let step = DVec2::new((f.x * jy.y - f.y * jy.x) / det, (f.y * jx.x - f.x * jx.y) / det);
            p -= step;
        }
        p
    }
}

/// Pinhole intrinsics plus distortion, for an image of `width` x `height` pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
    pub distortion: Distortion,
}

impl Intrinsics {
    /// OpenCV-convention camera coordinates (z forward) to continuous pixel coordinates, or
    /// `None` behind the camera.
    pub fn project_cv(&self, p: DVec3) -> Option<DVec2> {
        if p.z <= 1e-12 {
            return None;
        }
        let n = self.distortion.distort(DVec2::new(p.x / p.z, p.y / p.z));
        Some(DVec2::new(self.fx * n.x + self.cx, self.fy * n.y + self.cy))
    }

    /// The OpenCV-convention ray direction (z = 1) through continuous pixel coordinates.
    pub fn unproject_cv(&self, uv: DVec2) -> DVec3 {
        let nd = DVec2::new((uv.x - self.cx) / self.fx, (uv.y - self.cy) / self.fy);
        let n = self.distortion.undistort(nd);
        DVec3::new(n.x, n.y, 1.0)
    }

    pub fn contains(&self, uv: DVec2) -> bool {
        uv.x >= 0.0 && uv.y >= 0.0 && uv.x < self.width as f64 && uv.y < self.height as f64
    }
}

/// A posed camera: intrinsics and an OpenGL camera-to-world matrix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    pub camera_to_world: DMat4,
}

/// OpenGL camera axes to OpenCV ones (flip y and z); its own inverse.
const GL_TO_CV: DMat3 = DMat3::from_cols(DVec3::X, DVec3::NEG_Y, DVec3::NEG_Z);

impl Camera {
    pub fn center(&self) -> DVec3 {
        self.camera_to_world.w_axis.truncate()
    }

    fn rotation(&self) -> DMat3 {
        DMat3::from_mat4(self.camera_to_world)
    }

    /// World point to OpenCV camera coordinates (x right, y down, z forward).
    pub fn world_to_cv(&self, p: DVec3) -> DVec3 {
        let local_gl = self.rotation().transpose() * (p - self.center());
        GL_TO_CV * local_gl
    }

    /// World point to continuous pixel coordinates, or `None` behind the camera.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        self.intrinsics.project_cv(self.world_to_cv(p))
    }

    /// The world-space ray through a pixel's continuous coordinates: origin and unit direction.
    pub fn ray(&self, uv: DVec2) -> (DVec3, DVec3) {
        let d_cv = self.intrinsics.unproject_cv(uv);
        let d_world = self.rotation() * (GL_TO_CV * d_cv);
        (self.center(), d_world.normalize())
    }

    /// The ray through the centre of pixel (i, j).
    pub fn pixel_ray(&self, i: u32, j: u32) -> (DVec3, DVec3) {
        self.ray(DVec2::new(i as f64 + 0.5, j as f64 + 0.5))
    }

    /// A camera at `eye` looking at `target`, with world +Z up (for rigs).
    pub fn look_at(intrinsics: Intrinsics, eye: DVec3, target: DVec3) -> Self {
        let forward = (target - eye).normalize();
        let mut up = DVec3::Z;
        if forward.cross(up).length_squared() < 1e-12 {
            up = DVec3::Y;
        }
        let right = forward.cross(up).normalize();
        let true_up = right.cross(forward);
        // OpenGL: columns are +X right, +Y up, +Z backwards.
        let c2w = DMat4::from_cols(right.extend(0.0), true_up.extend(0.0), (-forward).extend(0.0), eye.extend(1.0));
        Self { intrinsics, camera_to_world: c2w }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intrinsics(distortion: Distortion) -> Intrinsics {
        Intrinsics { fx: 500.0, fy: 480.0, cx: 320.0, cy: 240.0, width: 640, height: 480, distortion }
    }

    #[test]
    fn known_points_project_to_known_pixels() {
        // Camera at the origin, identity pose: looks along world -Z, +Y up.
        let cam = Camera { intrinsics: intrinsics(Distortion::default()), camera_to_world: DMat4::IDENTITY };
        // On the optical axis: the principal point.
        let uv = cam.project(DVec3::new(0.0, 0.0, -2.0)).expect("in front");
        assert!((uv - DVec2::new(320.0, 240.0)).length() < 1e-12);
        // World +Y is up, so a point above the axis lands above the centre (smaller v).
        let uv = cam.project(DVec3::new(0.2, 0.1, -2.0)).expect("in front");
        assert!((uv - DVec2::new(320.0 + 500.0 * 0.1, 240.0 - 480.0 * 0.05)).length() < 1e-12);
        // Behind the camera.
        assert!(cam.project(DVec3::new(0.0, 0.0, 1.0)).is_none());
        // The centre of pixel (320, 240) is (320.5, 240.5): its ray is half a pixel off axis.
        let (_, d) = cam.pixel_ray(320, 240);
        let back = cam.project(d * 3.0).expect("in front");
        assert!((back - DVec2::new(320.5, 240.5)).length() < 1e-9);
    }

    #[test]
    fn posed_camera_round_trips() {
        let cam = Camera::look_at(intrinsics(Distortion::default()), DVec3::new(2.0, -3.0, 1.5), DVec3::ZERO);
        let uv = cam.project(DVec3::ZERO).expect("target in view");
        assert!((uv - DVec2::new(320.0, 240.0)).length() < 1e-9, "the target is at the principal point: {uv}");
        for (i, j) in [(0, 0), (639, 479), (100, 400)] {
            let (o, d) = cam.pixel_ray(i, j);
            let p = o + d * 2.7;
            let back = cam.project(p).expect("in front");
            assert!((back - DVec2::new(i as f64 + 0.5, j as f64 + 0.5)).length() < 1e-8);
        }
    }

    #[test]
    fn opencv_distortion_round_trips_both_ways() {
        let dist = Distortion { k1: -0.12, k2: 0.03, k3: -0.004, k4: 0.0005, p1: 0.001, p2: -0.0007 };
        let k = intrinsics(dist);
        // Project through the model, then unproject: same ray.
        for p in [DVec3::new(0.3, -0.2, 1.0), DVec3::new(-0.5, 0.35, 1.0), DVec3::new(0.0, 0.0, 1.0)] {
            let uv = k.project_cv(p).expect("front");
            let back = k.unproject_cv(uv);
            assert!((back - p).length() < 1e-9, "{p} -> {uv} -> {back}");
        }
        // Undistort, then distort: same normalised point.
        for pd in [DVec2::new(0.25, 0.1), DVec2::new(-0.4, -0.3)] {
            let u = dist.undistort(pd);
            assert!((dist.distort(u) - pd).length() < 1e-10);
        }
        // Distortion moves off-axis points; barrel (k1 < 0) pulls them inwards.
        let ideal = intrinsics(Distortion::default()).project_cv(DVec3::new(0.5, 0.0, 1.0)).expect("front");
        let real = k.project_cv(DVec3::new(0.5, 0.0, 1.0)).expect("front");
        assert!(real.x < ideal.x);
    }
}
