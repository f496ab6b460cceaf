//! The volumetric mass integral: density times volume over the object's solid cells, limited to
//! the material's thickness below the surface. Unlike the paper's surface cuboids it does not
//! grow with the number of surface samples or their noise, and a part thinner than twice the
//! thickness is counted once, at its real thickness.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use crate::artifacts::PropertyField;
use n2p_scene::geometry::{CellSpan, Knn, Solid, SurfaceFace};

/// Low and high mass (kg) and volume (m^3) of the counted cells, and the mass distribution at
/// the centres of the ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumetricMass {
    pub mass: (f64, f64),
    pub volume: (f64, f64),
    pub moments: Moments,
    /// Per material of the field: the volume counted at its low, middle and high thickness.
    pub material_volumes: Vec<[f64; 3]>,
}

/// Mass, centre of mass and inertia about it (world axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    pub mass: f64,
    pub com: DVec3,
    pub inertia: DMat3,
}

/// Running sums over cells: low/high mass and volume, and the mid mass's first and second
/// moments.
#[derive(Debug, Clone)]
struct Sums {
    m_lo: f64,
    m_hi: f64,
    v_lo: f64,
    v_hi: f64,
    m_mid: f64,
    first: DVec3,
    second: DMat3,
    per_material: Vec<[f64; 3]>,
}

impl Sums {
    // Not `Default`: glam's matrices default to the identity, and the materials need a count.
    fn zero(materials: usize) -> Self {
        Self {
            m_lo: 0.0,
            m_hi: 0.0,
            v_lo: 0.0,
            v_hi: 0.0,
            m_mid: 0.0,
            first: DVec3::ZERO,
            second: DMat3::ZERO,
            per_material: vec![[0.0; 3]; materials],
        }
    }

    /// The mass, its centre and its inertia about it (I = tr(S) 1 - S of the second moment S
    /// about the centre), plus, for cells of side `cell`, each cube's own h^2/6.
    fn into_mass(self, cell: Option<f64>) -> VolumetricMass {
        let s = self;
        let com = s.first / s.m_mid;
        let centred = s.second - outer(com, com) * s.m_mid;
        let trace = centred.x_axis.x + centred.y_axis.y + centred.z_axis.z;
        let inertia = match cell {
            Some(h) => DMat3::IDENTITY * (trace + s.m_mid * h * h / 6.0) - centred,
            None => DMat3::IDENTITY * trace - centred,
        };
        VolumetricMass {
            mass: (s.m_lo, s.m_hi),
            volume: (s.v_lo, s.v_hi),
            moments: Moments { mass: s.m_mid, com, inertia },
            material_volumes: s.per_material,
        }
    }

    fn add(mut self, o: Sums) -> Sums {
        for (a, b) in self.per_material.iter_mut().zip(&o.per_material) {
            for i in 0..3 {
                a[i] += b[i];
            }
        }
        self.m_lo += o.m_lo;
        self.m_hi += o.m_hi;
        self.v_lo += o.v_lo;
        self.v_hi += o.v_hi;
        self.m_mid += o.m_mid;
        self.first += o.first;
        self.second += o.second;
        self
    }
}

/// The share of a cell (of side `cell`) whose inside part spans `[shallow, deep]` below the
/// surface that lies within `thickness` of it.
pub fn within_thickness(span: &CellSpan, cell: f64, thickness: f64) -> f64 {
    ((thickness.min(span.deep) - span.shallow) / cell).clamp(0.0, 1.0)
}

/// Where a cell's depth below the surface comes from (see [`Solid::spans`] and
/// [`Solid::spans_below_surface`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellDepth {
    /// The fused signed distance near the surface, the distance transform deeper.
    Fused,
    /// The Euclidean distance to the surface mesh near it, the distance transform deeper.
    Surface,
}

/// How deep below the surface a cell's depth is its distance to the surface mesh, in cells;
/// deeper, the distance transform's (which agrees to within half a cell there).
const SURFACE_REACH_CELLS: f64 = 8.0;

/// Cells per task: fixed, so the sums (and the cached mass) do not depend on the thread count.
const CELLS_PER_TASK: usize = 4096;

/// Integrates `field`'s densities over `solid`: each inside cell takes the material distribution
/// of the nearest surface point, and counts, per material, the share of its volume within that
/// material's thickness (`thickness[k]` low and high, metres) of the surface, its depth measured
/// as `depth` says.
pub fn volumetric_mass(field: &PropertyField, thickness: &[(f64, f64)], solid: &Solid, depth: CellDepth) -> Result<VolumetricMass, String> {
    if field.positions.is_empty() {
        return Err("the density field has no points".into());
    }
    let h = solid.grid.cell;
    let deepest = thickness.iter().map(|t| t.0.max(t.1)).fold(0.0, f64::max);
    // Only cells whose top lies within the thickest material's reach can count.
    let cells: Vec<CellSpan> = match depth {
        CellDepth::Fused => solid.spans().filter(|c| c.shallow < deepest).collect(),
        CellDepth::Surface => {
            solid.spans_below_surface(deepest.min(SURFACE_REACH_CELLS * h)).into_iter().filter(|c| c.shallow < deepest).collect()
        }
    };
    let knn = Knn::new(&field.positions);
    let rho: Vec<(f64, f64)> = field.materials.iter().map(|e| (e.low, e.high)).collect();
    let cell_volume = solid.grid.cell_volume();
    let partials: Vec<Sums> = cells
        .par_chunks(CELLS_PER_TASK)
        .map(|chunk| {
            let mut s = Sums::zero(rho.len());
            for span in chunk {
                let p = span.centre;
                let q = [p.x as f32, p.y as f32, p.z as f32];
                let Some((nearest, _)) = knn.nearest_one(&q) else {
                    continue;
                };
                let mut mid = 0.0;
                for (k, &prob) in field.probs(nearest).iter().enumerate() {
                    let prob = prob as f64;
                    if prob == 0.0 {
                        continue;
                    }
                    let (t_lo, t_hi) = thickness[k];
                    let (w_lo, w_hi) = (within_thickness(span, h, t_lo), within_thickness(span, h, t_hi));
                    s.m_lo += prob * rho[k].0 * w_lo * cell_volume;
                    s.m_hi += prob * rho[k].1 * w_hi * cell_volume;
                    s.v_lo += prob * w_lo * cell_volume;
                    s.v_hi += prob * w_hi * cell_volume;
                    let w_mid = within_thickness(span, h, 0.5 * (t_lo + t_hi));
                    mid += prob * 0.5 * (rho[k].0 + rho[k].1) * w_mid * cell_volume;
                    let per = &mut s.per_material[k];
                    per[0] += prob * w_lo * cell_volume;
                    per[1] += prob * w_mid * cell_volume;
                    per[2] += prob * w_hi * cell_volume;
                }
                s.m_mid += mid;
                s.first += p * mid;
                s.second += outer(p, p) * mid;
            }
            s
        })
        .collect();
    let s = partials.into_iter().fold(Sums::zero(rho.len()), Sums::add);
    if !s.m_mid.is_finite() || s.m_mid <= 0.0 {
        return Err(format!("no mass inside the fused volume ({} inside cells of {:.2e} m)", solid.count(), h));
    }
    Ok(s.into_mass(Some(h)))
}

/// The shell integral: density times each surface face's area times the material's thickness,
/// capped by half the depth of the solid below the face (so a wall seen from both sides counts
/// its real thickness once, and a part thinner than twice the thickness counts whole). Unlike
/// counting cells, a wall thinner than a cell keeps its thickness, so the mass follows the
/// surface's area, which does not depend on the grid cell the way cell shares do. Where the
/// thickness reaches the middle of a part (a solid), faces' columns overlap (a cube's six
/// columns hold three cubes), so each material's volume is capped by the solid volume that
/// material's cells hold.
pub fn shell_mass(field: &PropertyField, thickness: &[(f64, f64)], solid: &Solid) -> Result<VolumetricMass, String> {
    if field.positions.is_empty() {
        return Err("the density field has no points".into());
    }
    let deepest = thickness.iter().map(|t| t.0.max(t.1)).fold(0.0, f64::max);
    let faces = solid.surface_faces();
    let whole = volumetric_mass(field, &vec![(f64::INFINITY, f64::INFINITY); thickness.len()], solid, CellDepth::Fused)?;
    let uncapped = shell_sums(field, thickness, solid, &faces, deepest, &vec![1.0; thickness.len()]);
    let scale: Vec<f64> = uncapped
        .per_material
        .iter()
        .zip(&whole.material_volumes)
        .map(|(shell, cells)| if shell[1] > cells[1] && shell[1] > 0.0 { cells[1] / shell[1] } else { 1.0 })
        .collect();
    let s = shell_sums(field, thickness, solid, &faces, deepest, &scale);
    if !s.m_mid.is_finite() || s.m_mid <= 0.0 {
        return Err(format!("no mass on the fused surface ({} faces)", faces.len()));
    }
    // Thin elements: no inertia of their own.
    Ok(s.into_mass(None))
}

/// The shell sums over `faces`, each material's share scaled by `scale`.
fn shell_sums(field: &PropertyField, thickness: &[(f64, f64)], solid: &Solid, faces: &[SurfaceFace], deepest: f64, scale: &[f64]) -> Sums {
    let knn = Knn::new(&field.positions);
    let rho: Vec<(f64, f64)> = field.materials.iter().map(|e| (e.low, e.high)).collect();
    let partials: Vec<Sums> = faces
        .par_chunks(CELLS_PER_TASK)
        .map(|chunk| {
            let mut s = Sums::zero(rho.len());
            for face in chunk {
                let q = [face.centroid.x as f32, face.centroid.y as f32, face.centroid.z as f32];
                let Some((nearest, _)) = knn.nearest_one(&q) else {
                    continue;
                };
                // Half the depth below: the other half belongs to the face on the far side.
                let half = 0.5 * solid.depth_below(face, 2.0 * deepest + solid.grid.cell);
                let mut mid = 0.0;
                let mut depth_mid = 0.0;
                for (k, &prob) in field.probs(nearest).iter().enumerate() {
                    let prob = prob as f64 * scale[k];
                    if prob == 0.0 {
                        continue;
                    }
                    let (t_lo, t_hi) = thickness[k];
                    let t_mid = 0.5 * (t_lo + t_hi);
                    let (v_lo, v_mid, v_hi) = (face.area * t_lo.min(half), face.area * t_mid.min(half), face.area * t_hi.min(half));
                    s.m_lo += prob * rho[k].0 * v_lo;
                    s.m_hi += prob * rho[k].1 * v_hi;
                    s.v_lo += prob * v_lo;
                    s.v_hi += prob * v_hi;
                    mid += prob * 0.5 * (rho[k].0 + rho[k].1) * v_mid;
                    depth_mid += prob * t_mid.min(half);
                    let per = &mut s.per_material[k];
                    per[0] += prob * v_lo;
                    per[1] += prob * v_mid;
                    per[2] += prob * v_hi;
                }
                // The element's mass sits half its thickness below the face.
                let p = face.centroid - face.normal * (0.5 * depth_mid);
                s.m_mid += mid;
                s.first += p * mid;
                s.second += outer(p, p) * mid;
            }
            s
        })
        .collect();
    partials.into_iter().fold(Sums::zero(rho.len()), Sums::add)
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_counts_the_share_of_its_depth_within_the_thickness() {
        let span = |shallow, deep| CellSpan { centre: DVec3::ZERO, shallow, deep };
        // A first layer spans [0, h]; one that the surface crosses a third of the way, [0, h/3].
        assert!((within_thickness(&span(0.0, 0.01), 0.01, 0.003) - 0.3).abs() < 1e-12);
        assert_eq!(within_thickness(&span(0.0, 0.01), 0.01, 0.05), 1.0);
        assert!((within_thickness(&span(0.0, 0.01 / 3.0), 0.01, 0.05) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(within_thickness(&span(0.02, 0.03), 0.01, 0.015), 0.0);
        assert!((within_thickness(&span(0.01, 0.02), 0.01, 0.015) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_solid_cube_of_cells_has_the_moments_of_a_cube() {
        // 10^3 inside cells of 1 cm in a grid with one outside layer around them.
        let solid = cube(0.1, 0.01);
        let field = PropertyField::single_material("density", "kg/m^3", "water", vec![[0.0, 0.0, 0.0]], vec![1000.0]);
        let m = volumetric_mass(&field, &[(1.0, 1.0)], &solid, CellDepth::Fused).expect("integrates");
        assert!((m.mass.0 - 1.0).abs() < 1e-9, "{m:?}");
        assert!(m.moments.com.length() < 1e-12);
        // A cube of side a: I = m a^2 / 6 on each axis, 0 off the diagonal.
        for a in 0..3 {
            assert!((m.moments.inertia.col(a)[a] - 0.1 * 0.1 / 6.0).abs() < 1e-9, "{:?}", m.moments.inertia);
            assert!(m.moments.inertia.col(a)[(a + 1) % 3].abs() < 1e-12);
        }
        // 1 cm of thickness keeps the outer layer only: 1000 - 8^3 cells.
        let shell = volumetric_mass(&field, &[(0.01, 0.01)], &solid, CellDepth::Fused).expect("integrates");
        assert!((shell.volume.0 - 488e-6).abs() < 1e-9, "{shell:?}");
    }

    /// A cube of side `side` metres in cells of `cell`, with one outside layer around it.
    fn cube(side: f64, cell: f64) -> Solid {
        n2p_scene::testing::cube_of_cells((side / cell).round() as usize, cell, DVec3::splat(-0.5 * side - cell))
    }

    #[test]
    fn a_thin_shell_counts_its_area_times_its_thickness_at_any_cell() {
        let field = PropertyField::single_material("density", "kg/m^3", "water", vec![[0.0, 0.0, 0.0]], vec![1000.0]);
        // 2 mm of a 10 cm cube's 0.06 m^2 surface: 1.2e-4 m^3, whether the cell is 1 cm or 5 mm.
        // The mesh of a binary occupancy chamfers each edge by about half a cell (12 edges of
        // 10 cm: about 7% of the area at 1 cm, half that at 5 mm); the fused distance of real
        // views puts the surface at its sub-cell place instead.
        let at = |cell: f64| shell_mass(&field, &[(0.002, 0.002)], &cube(0.1, cell)).expect("integrates").volume.0;
        let (coarse, fine) = (at(0.01), at(0.005));
        assert!((coarse / 1.2e-4 - 1.0).abs() < 0.1, "coarse {coarse:e}");
        assert!((fine / 1.2e-4 - 1.0).abs() < 0.05, "fine {fine:e}");
        assert!(coarse < fine && fine / coarse < 1.06, "{coarse:e} against {fine:e}");
    }

    #[test]
    fn a_solid_part_counts_its_volume_once() {
        // A thickness beyond the middle: the faces' columns would hold three cubes; the cap
        // keeps the cube's own volume and mass.
        let field = PropertyField::single_material("density", "kg/m^3", "water", vec![[0.0, 0.0, 0.0]], vec![1000.0]);
        let m = shell_mass(&field, &[(1.0, 1.0)], &cube(0.1, 0.01)).expect("integrates");
        assert!((m.mass.0 - 1.0).abs() < 1e-9 && (m.mass.1 - 1.0).abs() < 1e-9, "{m:?}");
        assert!(m.moments.com.length() < 1e-3, "{:?}", m.moments.com);
    }
}
