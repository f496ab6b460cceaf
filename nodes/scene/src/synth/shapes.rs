//! Ray intersection and exact volumes of the synthetic shapes, in each part's local frame.

use glam::{DMat3, DVec3};

use super::desc::Shape;

/// Reads an OBJ file named in a description into triangles.
pub type ObjLoader<'a> = dyn Fn(&str) -> Result<Vec<[DVec3; 3]>, String> + 'a;

/// A shape ready for ray casting.
#[derive(Debug, Clone)]
pub enum Solid {
    Box { half: DVec3 },
    Cylinder { radius: f64, half_height: f64 },
    Sphere { radius: f64 },
    Cup { radius: f64, half_height: f64, wall: f64, bottom: f64 },
    Mesh { triangles: Vec<[DVec3; 3]>, lo: DVec3, hi: DVec3 },
}

/// The entry and exit of a ray through a convex solid, with the normals there.
#[derive(Debug, Clone, Copy)]
struct Span {
    t0: f64,
    n0: DVec3,
    t1: f64,
    n1: DVec3,
}

fn box_span(o: DVec3, d: DVec3, lo: DVec3, hi: DVec3) -> Option<Span> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    let mut n0 = DVec3::ZERO;
    let mut n1 = DVec3::ZERO;
    for a in 0..3 {
        let (oa, da) = (o[a], d[a]);
        if da.abs() < 1e-15 {
            if oa < lo[a] || oa > hi[a] {
                return None;
            }
            continue;
        }
        let (mut ta, mut tb) = ((lo[a] - oa) / da, (hi[a] - oa) / da);
        let mut na = DVec3::ZERO;
        na[a] = -1.0;
        let mut nb = -na;
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
            std::mem::swap(&mut na, &mut nb);
        }
        if ta > t0 {
            t0 = ta;
            n0 = na;
        }
        if tb < t1 {
            t1 = tb;
            n1 = nb;
        }
    }
    (t0 <= t1).then_some(Span { t0, n0, t1, n1 })
}

fn cylinder_span(o: DVec3, d: DVec3, r: f64, z0: f64, z1: f64) -> Option<Span> {
    // Slab in z, then the infinite cylinder, intersected.
    let (mut t0, mut t1, mut n0, mut n1);
    if d.z.abs() < 1e-15 {
        if o.z < z0 || o.z > z1 {
            return None;
        }
        (t0, t1) = (f64::NEG_INFINITY, f64::INFINITY);
        (n0, n1) = (DVec3::ZERO, DVec3::ZERO);
    } else {
        let (ta, tb) = ((z0 - o.z) / d.z, (z1 - o.z) / d.z);
        if ta < tb {
            (t0, t1, n0, n1) = (ta, tb, DVec3::NEG_Z, DVec3::Z);
        } else {
            (t0, t1, n0, n1) = (tb, ta, DVec3::Z, DVec3::NEG_Z);
        }
    }
    let a = d.x * d.x + d.y * d.y;
    let b = 2.0 * (o.x * d.x + o.y * d.y);
    let c = o.x * o.x + o.y * o.y - r * r;
    if a < 1e-15 {
        if c > 0.0 {
            return None;
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let s = disc.sqrt();
        let (ca, cb) = ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a));
        if ca > t0 {
            t0 = ca;
            let p = o + d * ca;
            n0 = DVec3::new(p.x, p.y, 0.0) / r;
        }
        if cb < t1 {
            t1 = cb;
            let p = o + d * cb;
            n1 = DVec3::new(p.x, p.y, 0.0) / r;
        }
    }
    (t0 <= t1).then_some(Span { t0, n0, t1, n1 })
}

fn sphere_span(o: DVec3, d: DVec3, r: f64) -> Option<Span> {
    let b = o.dot(d);
    let c = o.length_squared() - r * r;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let (t0, t1) = (-b - s, -b + s);
    Some(Span { t0, n0: (o + d * t0) / r, t1, n1: (o + d * t1) / r })
}

impl Solid {
    pub fn from_shape(shape: &Shape, load_obj: &ObjLoader<'_>) -> Result<Self, String> {
        Ok(match shape {
            Shape::Box { size } => Solid::Box { half: DVec3::new(size.0, size.1, size.2) * 0.5 },
            Shape::Cylinder { radius, height } => Solid::Cylinder { radius: *radius, half_height: height * 0.5 },
            Shape::Sphere { radius } => Solid::Sphere { radius: *radius },
            Shape::Cup { radius, height, wall, bottom } => {
                if wall >= radius || bottom >= height {
                    return Err(format!(
                        "a cup's wall ({wall}) must be thinner than its radius ({radius}) and its bottom ({bottom}) lower than its height ({height})"
                    ));
                }
                Solid::Cup { radius: *radius, half_height: height * 0.5, wall: *wall, bottom: *bottom }
            }
            Shape::Mesh { obj, scale } => {
                let triangles: Vec<[DVec3; 3]> = load_obj(obj)?.into_iter().map(|t| t.map(|v| v * *scale)).collect();
                if triangles.is_empty() {
                    return Err(format!("mesh `{obj}` has no triangles"));
                }
                let mut lo = DVec3::splat(f64::INFINITY);
                let mut hi = DVec3::splat(f64::NEG_INFINITY);
                for t in &triangles {
                    for v in t {
                        lo = lo.min(*v);
                        hi = hi.max(*v);
                    }
                }
                Solid::Mesh { triangles, lo, hi }
            }
        })
    }

    /// Exact volume (m^3) of the solid, or of its shell when `wall` is given.
    pub fn volume(&self, wall: Option<f64>) -> Result<f64, String> {
        use std::f64::consts::PI;
        let full = |s: &Solid, shrink: f64| -> f64 {
            match s {
                Solid::Box { half } => {
                    let h = (*half - DVec3::splat(shrink)).max(DVec3::ZERO);
                    8.0 * h.x * h.y * h.z
                }
                Solid::Cylinder { radius, half_height } => {
                    let (r, hh) = ((radius - shrink).max(0.0), (half_height - shrink).max(0.0));
                    PI * r * r * 2.0 * hh
                }
                Solid::Sphere { radius } => 4.0 / 3.0 * PI * (radius - shrink).max(0.0).powi(3),
                Solid::Cup { radius, half_height, wall, bottom } => {
                    let h = 2.0 * half_height;
                    let ri = radius - wall;
                    PI * (radius * radius * h - ri * ri * (h - bottom))
                }
                Solid::Mesh { triangles, .. } => triangles.iter().map(|[a, b, c]| a.dot(b.cross(*c)) / 6.0).sum::<f64>().abs(),
            }
        };
        match (wall, self) {
            (None, s) => Ok(full(s, 0.0)),
            (Some(_), Solid::Cup { .. } | Solid::Mesh { .. }) => Err("`wall` applies to boxes, cylinders and spheres".into()),
            (Some(w), s) => Ok(full(s, 0.0) - full(s, w)),
        }
    }

    /// Whether the shell of a hollow shape is what holds its mass: closed shells (`wall`) and
    /// open cups. Their mass follows their surface area, a solid's its enclosed volume.
    pub fn is_shell(&self, wall: Option<f64>) -> bool {
        matches!(self, Solid::Cup { .. }) || (wall.is_some() && !matches!(self, Solid::Mesh { .. }))
    }

    /// The volume the shape's outer surface encloses (m^3): a closed shell's cavity counts (no
    /// view can see into it), an open cup's bowl does not (views see into it). See
    /// docs/scenes.md, "Enclosed volume and surface area".
    pub fn enclosed_volume(&self) -> f64 {
        // `volume(None)` is already that: a cup's material alone, a shell's full outline.
        self.volume(None).unwrap_or(0.0)
    }

    /// The area of the enclosed solid's boundary (m^2): a closed shell's outer faces; an open
    /// cup's outside, rim, inside wall and inside bottom (both faces of a thin open wall).
    pub fn surface_area(&self) -> f64 {
        use std::f64::consts::PI;
        match self {
            Solid::Box { half } => 8.0 * (half.x * half.y + half.y * half.z + half.z * half.x),
            Solid::Cylinder { radius, half_height } => 2.0 * PI * radius * radius + 4.0 * PI * radius * half_height,
            Solid::Sphere { radius } => 4.0 * PI * radius * radius,
            Solid::Cup { radius, half_height, wall, bottom } => {
                let (r, h, ri) = (*radius, 2.0 * half_height, radius - wall);
                2.0 * PI * r * h + PI * r * r + PI * (r * r - ri * ri) + 2.0 * PI * ri * (h - bottom) + PI * ri * ri
            }
            Solid::Mesh { triangles, .. } => triangles.iter().map(|[a, b, c]| 0.5 * (*b - *a).cross(*c - *a).length()).sum(),
        }
    }

    /// Whether a local point lies in the enclosed solid or within `eps` of its boundary (so two
    /// parts that touch face to face each hide the other's touching face).
    pub fn contains(&self, p: DVec3, eps: f64) -> bool {
        match self {
            Solid::Box { half } => (p.abs() - *half).max_element() <= eps,
            Solid::Cylinder { radius, half_height } => p.z.abs() <= half_height + eps && p.truncate().length() <= radius + eps,
            Solid::Sphere { radius } => p.length() <= radius + eps,
            Solid::Cup { radius, half_height, wall, bottom } => {
                let r = p.truncate().length();
                let in_outer = p.z.abs() <= half_height + eps && r <= radius + eps;
                let in_bowl = r < radius - wall - eps && p.z > -half_height + bottom + eps;
                in_outer && !in_bowl
            }
            Solid::Mesh { triangles, lo, hi } => {
                if (p - *hi).max_element() > eps || (*lo - p).max_element() > eps {
                    return false;
                }
                // Parity of crossings along an irrational direction (no edge-on hits).
                let d = DVec3::new(1.0, 0.000_123_7, 0.000_071_3).normalize();
                triangles.iter().filter(|[a, b, c]| ray_triangle(p, d, *a, *b, *c).is_some_and(|t| t > 0.0)).count() % 2 == 1
            }
        }
    }

    /// About `n` points spread uniformly over the enclosed solid's boundary (local frame), each
    /// with the area it stands for, from a low-discrepancy sequence (deterministic); the weights
    /// add up to [`Solid::surface_area`].
    pub fn surface_samples(&self, n: usize) -> Vec<(DVec3, f64)> {
        use std::f64::consts::PI;
        // (area, point at (u, v) in [0, 1)^2) per piece of the boundary.
        type Piece<'a> = (f64, Box<dyn Fn(f64, f64) -> DVec3 + 'a>);
        let disc = |r0: f64, r1: f64, z: f64| -> Piece<'_> {
            (
                PI * (r1 * r1 - r0 * r0),
                Box::new(move |u, v| {
                    let r = (r0 * r0 + u * (r1 * r1 - r0 * r0)).sqrt();
                    let a = 2.0 * PI * v;
                    DVec3::new(r * a.cos(), r * a.sin(), z)
                }),
            )
        };
        let side = |r: f64, z0: f64, z1: f64| -> Piece<'_> {
            (
                2.0 * PI * r * (z1 - z0),
                Box::new(move |u, v| {
                    let a = 2.0 * PI * v;
                    DVec3::new(r * a.cos(), r * a.sin(), z0 + u * (z1 - z0))
                }),
            )
        };
        let pieces: Vec<Piece<'_>> = match self {
            Solid::Box { half } => {
                let h = *half;
                let mut v: Vec<Piece<'_>> = Vec::new();
                for axis in 0..3 {
                    let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                    for sign in [-1.0, 1.0] {
                        v.push((
                            4.0 * h[a] * h[b],
                            Box::new(move |u, w| {
                                let mut p = DVec3::ZERO;
                                p[axis] = sign * h[axis];
                                p[a] = (2.0 * u - 1.0) * h[a];
                                p[b] = (2.0 * w - 1.0) * h[b];
                                p
                            }),
                        ));
                    }
                }
                v
            }
            Solid::Cylinder { radius, half_height } => {
                vec![disc(0.0, *radius, -half_height), disc(0.0, *radius, *half_height), side(*radius, -half_height, *half_height)]
            }
            Solid::Sphere { radius } => {
                let r = *radius;
                vec![(
                    4.0 * PI * r * r,
                    Box::new(move |u, v| {
                        let z = 2.0 * u - 1.0;
                        let s = (1.0 - z * z).max(0.0).sqrt();
                        let a = 2.0 * PI * v;
                        DVec3::new(r * s * a.cos(), r * s * a.sin(), r * z)
                    }),
                )]
            }
            Solid::Cup { radius, half_height, wall, bottom } => {
                let (r, hh, ri) = (*radius, *half_height, radius - wall);
                vec![side(r, -hh, hh), disc(0.0, r, -hh), disc(ri, r, hh), side(ri, -hh + bottom, hh), disc(0.0, ri, -hh + bottom)]
            }
            Solid::Mesh { triangles, .. } => triangles
                .iter()
                .map(|[a, b, c]| -> Piece<'_> {
                    let (a, b, c) = (*a, *b, *c);
                    (
                        0.5 * (b - a).cross(c - a).length(),
                        Box::new(move |u, v| {
                            let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
                            a + (b - a) * u + (c - a) * v
                        }),
                    )
                })
                .collect(),
        };
        let total: f64 = pieces.iter().map(|p| p.0).sum();
        if total <= 0.0 || n == 0 {
            return Vec::new();
        }
        // Each piece gets its area's share of the points (at least one), on an R2 sequence.
        let (g1, g2) = (0.754_877_666_246_692_8, 0.569_840_290_998_053_3);
        let mut out = Vec::with_capacity(n + pieces.len());
        for (area, at) in &pieces {
            let m = ((area / total) * n as f64).round().max(1.0) as usize;
            for i in 0..m {
                let (u, v) = ((0.5 + g1 * i as f64).fract(), (0.5 + g2 * i as f64).fract());
                out.push((at(u, v), area / m as f64));
            }
        }
        out
    }

    /// Local-frame bounds.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        match self {
            Solid::Box { half } => (-*half, *half),
            Solid::Cylinder { radius, half_height } | Solid::Cup { radius, half_height, .. } => {
                let h = DVec3::new(*radius, *radius, *half_height);
                (-h, h)
            }
            Solid::Sphere { radius } => (DVec3::splat(-radius), DVec3::splat(*radius)),
            Solid::Mesh { lo, hi, .. } => (*lo, *hi),
        }
    }

    /// The nearest hit at t > `t_min` of a local-frame ray: distance and outward normal.
    pub fn intersect(&self, o: DVec3, d: DVec3, t_min: f64) -> Option<(f64, DVec3)> {
        let first = |s: Span| {
            if s.t0 > t_min {
                Some((s.t0, s.n0))
            } else if s.t1 > t_min {
                // Starting inside: the exit, seen from inside (only for rays born inside).
                Some((s.t1, s.n1))
            } else {
                None
            }
        };
        match self {
            Solid::Box { half } => first(box_span(o, d, -*half, *half)?),
            Solid::Cylinder { radius, half_height } => first(cylinder_span(o, d, *radius, -half_height, *half_height)?),
            Solid::Sphere { radius } => first(sphere_span(o, d, *radius)?),
            Solid::Cup { radius, half_height, wall, bottom } => {
                // Outer cylinder minus the cavity, which extends past the rim.
                let outer = cylinder_span(o, d, *radius, -half_height, *half_height)?;
                let cavity = cylinder_span(o, d, radius - wall, -half_height + bottom, half_height + 1.0);
                let mut pieces: Vec<Span> = Vec::with_capacity(2);
                match cavity {
                    Some(c) if c.t1 > outer.t0 && c.t0 < outer.t1 => {
                        if c.t0 > outer.t0 {
                            pieces.push(Span { t0: outer.t0, n0: outer.n0, t1: c.t0, n1: -c.n0 });
                        }
                        if c.t1 < outer.t1 {
                            pieces.push(Span { t0: c.t1, n0: -c.n1, t1: outer.t1, n1: outer.n1 });
                        }
                    }
                    _ => pieces.push(outer),
                }
                pieces.into_iter().filter_map(first).min_by(|a, b| a.0.total_cmp(&b.0))
            }
            Solid::Mesh { triangles, lo, hi } => {
                let bb = box_span(o, d, *lo, *hi)?;
                if bb.t1 <= t_min {
                    return None;
                }
                let mut best: Option<(f64, DVec3)> = None;
                for [a, b, c] in triangles {
                    if let Some(t) = ray_triangle(o, d, *a, *b, *c)
                        && t > t_min
                        && best.is_none_or(|(bt, _)| t < bt)
                    {
                        let mut n = (*b - *a).cross(*c - *a).normalize();
                        if n.dot(d) > 0.0 {
                            n = -n;
                        }
                        best = Some((t, n));
                    }
                }
                best
            }
        }
    }
}

fn ray_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(q) * inv)
}

/// Rotation about X, then Y, then Z (degrees).
pub fn rotation_xyz_deg(r: (f64, f64, f64)) -> DMat3 {
    DMat3::from_rotation_z(r.2.to_radians()) * DMat3::from_rotation_y(r.1.to_radians()) * DMat3::from_rotation_x(r.0.to_radians())
}

/// Triangles of an OBJ file's faces (fan-triangulated); `v` and `f` lines only.
pub fn parse_obj(text: &str) -> Result<Vec<[DVec3; 3]>, String> {
    let mut verts = Vec::new();
    let mut tris = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => {
                let c: Vec<f64> =
                    w.take(3).map(|s| s.parse().map_err(|_| format!("line {}: bad vertex", ln + 1))).collect::<Result<_, _>>()?;
                if c.len() != 3 {
                    return Err(format!("line {}: a vertex needs x y z", ln + 1));
                }
                verts.push(DVec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<usize> = w
                    .map(|s| {
                        let i: i64 =
                            s.split('/').next().unwrap_or("").parse().map_err(|_| format!("line {}: bad face index `{s}`", ln + 1))?;
                        let i = if i < 0 { verts.len() as i64 + i } else { i - 1 };
                        usize::try_from(i)
                            .ok()
                            .filter(|i| *i < verts.len())
                            .ok_or_else(|| format!("line {}: face index `{s}` out of range", ln + 1))
                    })
                    .collect::<Result<_, _>>()?;
                for k in 1..idx.len().saturating_sub(1) {
                    tris.push([verts[idx[0]], verts[idx[k]], verts[idx[k + 1]]]);
                }
            }
            _ => {}
        }
    }
    Ok(tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volumes_are_exact() {
        let b = Solid::Box { half: DVec3::new(0.5, 1.0, 1.5) };
        assert!((b.volume(None).expect("v") - 6.0).abs() < 1e-12);
        assert!((b.volume(Some(0.1)).expect("v") - (6.0 - 0.8 * 1.8 * 2.8)).abs() < 1e-12);
        let cup = Solid::Cup { radius: 0.05, half_height: 0.05, wall: 0.005, bottom: 0.01 };
        let want = std::f64::consts::PI * (0.05f64.powi(2) * 0.1 - 0.045f64.powi(2) * 0.09);
        assert!((cup.volume(None).expect("v") - want).abs() < 1e-15);
        let cube = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n").expect("obj");
        let m = Solid::Mesh { lo: DVec3::ZERO, hi: DVec3::ONE, triangles: cube };
        assert!((m.volume(None).expect("v") - 1.0).abs() < 1e-12);
    }

    #[test]
    fn enclosed_volumes_and_areas_match_closed_forms() {
        use std::f64::consts::PI;
        // A closed box shell encloses its whole outline; its area is the outer faces.
        let b = Solid::Box { half: DVec3::new(0.2, 0.15, 0.1) };
        assert!(b.is_shell(Some(0.002)) && !b.is_shell(None));
        assert!((b.enclosed_volume() - 0.4 * 0.3 * 0.2).abs() < 1e-15);
        assert!((b.surface_area() - 2.0 * (0.4 * 0.3 + 0.3 * 0.2 + 0.2 * 0.4)).abs() < 1e-15);
        // An open cylinder (a cup): the material alone, and both faces of its wall.
        let (r, h, w, bottom) = (0.05, 0.1, 0.004, 0.006);
        let cup = Solid::Cup { radius: r, half_height: h / 2.0, wall: w, bottom };
        let ri = r - w;
        assert!(cup.is_shell(None));
        assert!((cup.enclosed_volume() - PI * (r * r * h - ri * ri * (h - bottom))).abs() < 1e-15);
        let area = 2.0 * PI * r * h + PI * r * r + PI * (r * r - ri * ri) + 2.0 * PI * ri * (h - bottom) + PI * ri * ri;
        assert!((cup.surface_area() - area).abs() < 1e-15);
        let s = Solid::Sphere { radius: 0.07 };
        assert!((s.enclosed_volume() - 4.0 / 3.0 * PI * 0.07f64.powi(3)).abs() < 1e-15);
        assert!((s.surface_area() - 4.0 * PI * 0.0049).abs() < 1e-15);
        // The samples stand for the whole boundary and lie on it.
        for solid in [b, cup.clone(), s, Solid::Cylinder { radius: 0.03, half_height: 0.2 }] {
            let samples = solid.surface_samples(5000);
            let total: f64 = samples.iter().map(|(_, w)| w).sum();
            assert!((total - solid.surface_area()).abs() < 1e-9 * solid.surface_area(), "{solid:?}");
            assert!(samples.iter().all(|(p, _)| solid.contains(*p, 1e-9)), "{solid:?}");
        }
        // The cup's bowl is outside it, its wall inside.
        assert!(!cup.contains(DVec3::new(0.0, 0.0, 0.0), 0.0));
        assert!(cup.contains(DVec3::new(r - w / 2.0, 0.0, 0.0), 0.0));
    }

    #[test]
    fn rays_hit_where_expected() {
        let o = DVec3::new(0.0, 0.0, 5.0);
        let d = DVec3::NEG_Z;
        let (t, n) = Solid::Box { half: DVec3::splat(1.0) }.intersect(o, d, 0.0).expect("hit");
        assert!((t - 4.0).abs() < 1e-12 && n == DVec3::Z);
        let (t, _) = Solid::Sphere { radius: 2.0 }.intersect(o, d, 0.0).expect("hit");
        assert!((t - 3.0).abs() < 1e-12);
        let (t, n) =
            Solid::Cylinder { radius: 1.0, half_height: 1.0 }.intersect(DVec3::new(5.0, 0.0, 0.0), DVec3::NEG_X, 0.0).expect("hit");
        assert!((t - 4.0).abs() < 1e-12 && (n - DVec3::X).length() < 1e-12);
        // Looking into a cup from above: the ray passes the open top and hits the inner bottom.
        let cup = Solid::Cup { radius: 1.0, half_height: 1.0, wall: 0.1, bottom: 0.2 };
        let (t, n) = cup.intersect(o, d, 0.0).expect("hit");
        assert!((t - (5.0 - (-1.0 + 0.2))).abs() < 1e-12, "{t}");
        assert!((n - DVec3::Z).length() < 1e-12);
        // Through the rim wall from above.
        let (t, _) = cup.intersect(DVec3::new(0.95, 0.0, 5.0), d, 0.0).expect("hit");
        assert!((t - 4.0).abs() < 1e-12);
        assert!(Solid::Sphere { radius: 1.0 }.intersect(DVec3::new(3.0, 0.0, 5.0), d, 0.0).is_none());
    }
}
