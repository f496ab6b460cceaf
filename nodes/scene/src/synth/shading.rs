//! How a synthetic surface looks: each texture's colour and shininess at a point (wood rings,
//! brushed metal, woven fabric, image tiles) from value noise, and the scene's one light.

use glam::DVec3;

use super::Tex;

/// A texture's colour and shininess at a point, in the textured thing's own frame.
pub(super) fn albedo(texture: &Tex, local: DVec3, n_local: DVec3, seed: u64) -> (DVec3, f64) {
    match texture {
        Tex::Default => (DVec3::splat(0.7), 0.1),
        Tex::Solid(c) => (*c, 0.05),
        Tex::Wood { light, dark, ring } => {
            // Growth rings around an axis along the board (local x), so faces show stripes.
            let r = ((local.y + 0.37).powi(2) + (local.z - 0.21).powi(2)).sqrt() / ring.max(1e-6) + 0.8 * fbm(local * 12.0, seed);
            let t = smoothstep(0.15, 0.85, r.fract());
            let grain = 0.9 + 0.1 * fbm(DVec3::new(local.x * 6.0, local.y * 150.0, local.z * 150.0), seed + 1);
            (dark.lerp(*light, t) * grain, 0.08)
        }
        Tex::Metal(c) => (*c * (0.85 + 0.15 * fbm(DVec3::new(local.x * 3.0, local.y * 600.0, local.z * 600.0), seed)), 0.6),
        Tex::Fabric { warp, weft, period } => {
            let (u, v) = plane_coords(local, n_local);
            let (fu, fv) = (u / period, v / period);
            let over = (fu.floor() as i64 + fv.floor() as i64).rem_euclid(2) == 0;
            let (c, along) = if over { (*warp, fv.fract()) } else { (*weft, fu.fract()) };
            (c * (0.75 + 0.25 * (std::f64::consts::PI * along).sin()), 0.02)
        }
        Tex::Plastic(c) => (*c, 0.4),
        Tex::Image { img, scale } => {
            let (u, v) = plane_coords(local, n_local);
            let (w, h) = img.dimensions();
            let x = ((u / scale).rem_euclid(1.0) * w as f64) as u32 % w;
            let y = ((v / scale).rem_euclid(1.0) * h as f64) as u32 % h;
            let px = img.get_pixel(x, y).0;
            (DVec3::new(px[0] as f64, px[1] as f64, px[2] as f64) / 255.0, 0.05)
        }
    }
}

/// The scene's one light: a key light plus a view-facing fill and a highlight.
pub(super) fn lit(albedo: DVec3, spec: f64, n: DVec3, view: DVec3) -> DVec3 {
    let key = DVec3::new(0.3, -0.5, 1.0).normalize();
    let diffuse = 0.25 + 0.5 * n.dot(key).max(0.0) + 0.3 * n.dot(view).max(0.0);
    let half = (key + view).normalize();
    let highlight = spec * n.dot(half).max(0.0).powi(40);
    (albedo * diffuse + DVec3::splat(highlight)).clamp(DVec3::ZERO, DVec3::ONE)
}

/// Coordinates in the plane most facing the normal (box projection).
fn plane_coords(p: DVec3, n: DVec3) -> (f64, f64) {
    let a = n.abs();
    if a.z >= a.x && a.z >= a.y {
        (p.x, p.y)
    } else if a.x >= a.y {
        (p.y, p.z)
    } else {
        (p.x, p.z)
    }
}

fn smoothstep(a: f64, b: f64, x: f64) -> f64 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn hash(x: i64, y: i64, z: i64, seed: u64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
        ^ seed.wrapping_mul(0x27D4_EB2F_1656_67C5);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Trilinear value noise in [0, 1).
fn noise(p: DVec3, seed: u64) -> f64 {
    let f = p.floor();
    let (ix, iy, iz) = (f.x as i64, f.y as i64, f.z as i64);
    let t = p - f;
    let s = t * t * (DVec3::splat(3.0) - 2.0 * t);
    let mut acc = 0.0;
    for corner in 0..8 {
        let (dx, dy, dz) = (corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
        let w = (if dx == 1 { s.x } else { 1.0 - s.x }) * (if dy == 1 { s.y } else { 1.0 - s.y }) * (if dz == 1 { s.z } else { 1.0 - s.z });
        acc += w * hash(ix + dx, iy + dy, iz + dz, seed);
    }
    acc
}

fn fbm(p: DVec3, seed: u64) -> f64 {
    (noise(p, seed) * 0.57 + noise(p * 2.0, seed + 7) * 0.29 + noise(p * 4.0, seed + 13) * 0.14).clamp(0.0, 1.0)
}
