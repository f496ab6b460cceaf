//! A solid voxel model of an object from its views, for integrals over its volume: the depth maps
//! fused into a truncated signed distance (TSDF) inside the silhouette hull, then each inside
//! cell's exact Euclidean distance to the outside (Felzenszwalb and Huttenlocher's transform).
//!
//! A cell is inside when its centre is (1) inside the object mask in every view it projects into,
//! and it projects into at least half of the images, (2) nowhere seen through, that is, in no view in front of the observed surface by more than
//! the carving tolerance (the nearest surface its pixel's neighbourhood observes, so a depth edge
//! does not carve the near side's last fraction of a pixel), and (3) behind the surface on average over the views that see it
//! within the truncation band (the TSDF's sign); a cell that no view sees within the band (deep
//! inside, or hidden) is inside when (1) and (2) hold. Averaging (3) over views is what makes
//! the surface's position robust to per-view depth noise, where carving alone keeps the
//! worst view's error.

use glam::DVec3;
use rayon::prelude::*;

use super::carve::{CarveView, Grid};
use super::smooth::smooth_finite;

/// How depth maps are fused into cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionOptions {
    /// Half-width of the TSDF band: a view votes on a cell only if the cell is at most this far
    /// behind the surface it observes (grid units, e.g. metres).
    pub truncation: f64,
    /// A cell in front of an observed surface by more than this was seen through: outside.
    pub carve_tolerance: f64,
    /// The fused signed distance is smoothed with a Gaussian of this standard deviation (world
    /// units, as `truncation`; 0: not at all) before it decides which voted cells are inside. Fixed in world
    /// units, it keeps a finer grid from resolving depth noise (a NeRF's) as surface.
    pub smoothing: f64,
}

/// Inside cells of a grid, and their distance to the nearest outside cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Solid {
    pub grid: Grid,
    /// x-fastest, as [`Grid::centre`]'s indices.
    pub inside: Vec<bool>,
    /// Per inside cell, the Euclidean distance from its centre to the nearest outside cell's
    /// centre (at least one cell); 0 for outside cells. The cell spans depths `[D - cell, D]`
    /// below the surface, which lies between the two centres.
    pub distance: Vec<f32>,
    /// The fused signed distance (positive outside) where views voted on the cell, else NaN.
    pub sdf: Vec<f32>,
}

/// Where the surface's sub-cell position comes from the fused signed distance rather than the
/// binary distance transform: within this many cells of the surface.
const SDF_BAND_CELLS: f64 = 1.5;

/// One triangle of the solid's surface mesh, in world space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceFace {
    pub centroid: DVec3,
    /// Outward, unit length.
    pub normal: DVec3,
    pub area: f64,
}

/// A cell holding some of the object's volume: its centre and the depths below the surface
/// that its inside part spans (`deep - shallow` is its inside share of one cell side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellSpan {
    pub centre: DVec3,
    pub shallow: f64,
    pub deep: f64,
}

impl Solid {
    /// Fuses `views` over `grid`. Cells on the grid's outer layer are outside (the grid is meant
    /// to be the object's bounds grown by one cell), so every inside cell has a finite distance.
    pub fn fuse(grid: Grid, views: &[CarveView<'_>], options: FusionOptions) -> Self {
        let [nx, ny, nz] = grid.dims;
        let cells: Vec<(bool, f32)> = (0..nz)
            .into_par_iter()
            .flat_map_iter(|z| {
                let mut slice = Vec::with_capacity(nx * ny);
                for y in 0..ny {
                    for x in 0..nx {
                        let border = x == 0 || y == 0 || z == 0 || x + 1 == nx || y + 1 == ny || z + 1 == nz;
                        slice.push(if border { (false, f32::NAN) } else { classify(grid.centre(x, y, z), views, options) });
                    }
                }
                slice
            })
            .collect();
        let (mut inside, mut sdf): (Vec<bool>, Vec<f32>) = cells.into_iter().unzip();
        if options.smoothing > 0.0 {
            smooth_finite(grid.dims, &mut sdf, options.smoothing / grid.cell);
            for (i, d) in inside.iter_mut().zip(&sdf) {
                if d.is_finite() {
                    *i = *d <= 0.0;
                }
            }
        }
        fill_cavities(grid.dims, &mut inside, &mut sdf);
        let mut solid = Self::from_occupancy(grid, inside);
        solid.sdf = sdf;
        solid
    }

    /// The distances for a given occupancy (cells beyond the grid count as outside), with no
    /// fused signed distance.
    pub fn from_occupancy(grid: Grid, inside: Vec<bool>) -> Self {
        let squared = squared_distance_to_outside(grid.dims, &inside);
        let distance = squared.iter().map(|&d2| (d2.sqrt() * grid.cell) as f32).collect();
        let sdf = vec![f32::NAN; inside.len()];
        Self { grid, inside, distance, sdf }
    }

    /// Every cell with some inside volume. Near the surface (within 1.5 cells, by the fused
    /// signed distance) a cell's inside part is where the signed distance puts the surface, so
    /// thin parts keep their sub-cell thickness; deeper cells, and cells no view voted on, span
    /// `[D - cell, D]` by the distance transform.
    pub fn spans(&self) -> impl Iterator<Item = CellSpan> + '_ {
        let [nx, ny, _] = self.grid.dims;
        let h = self.grid.cell;
        (0..self.inside.len()).filter_map(move |idx| {
            let centre = || self.grid.centre(idx % nx, (idx / nx) % ny, idx / (nx * ny));
            let sdf = self.sdf[idx] as f64;
            if sdf.is_finite() && sdf.abs() <= SDF_BAND_CELLS * h {
                let (shallow, deep) = ((-sdf - 0.5 * h).max(0.0), -sdf + 0.5 * h);
                return (deep > shallow).then(|| CellSpan { centre: centre(), shallow, deep });
            }
            if !self.inside[idx] {
                return None;
            }
            let d = self.distance[idx] as f64;
            Some(CellSpan { centre: centre(), shallow: d - h, deep: d })
        })
    }

    /// Every cell with some inside volume, its depth below the surface measured as the Euclidean
    /// distance from its centre to the surface mesh (negative outside), for cells within `reach`
    /// of the surface; deeper cells span `[D - cell, D]` by the distance transform. A view's
    /// distance runs along its ray, so the fused signed distance overstates depth below an
    /// obliquely seen face, and a mask sampled at pixel centres rules out cells that straddle the
    /// silhouette; the mesh places the surface at the fused distance's zero, where both are
    /// right, so a wall thinner than a cell keeps its thickness at any cell.
    pub fn spans_below_surface(&self, reach: f64) -> Vec<CellSpan> {
        let h = self.grid.cell;
        let triangles = self.surface_triangles();
        if triangles.is_empty() {
            return Vec::new();
        }
        let centroids: Vec<[f32; 3]> = triangles
            .iter()
            .map(|t| {
                let c = (t[0] + t[1] + t[2]) / 3.0;
                [c.x as f32, c.y as f32, c.z as f32]
            })
            .collect();
        let knn = super::Knn::new(&centroids);
        let [nx, ny, nz] = self.grid.dims;
        let near_inside = |idx: usize| {
            let (x, y, z) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
            (z.saturating_sub(1)..=(z + 1).min(nz - 1)).any(|zz| {
                (y.saturating_sub(1)..=(y + 1).min(ny - 1))
                    .any(|yy| (x.saturating_sub(1)..=(x + 1).min(nx - 1)).any(|xx| self.inside[(zz * ny + yy) * nx + xx]))
            })
        };
        (0..self.inside.len())
            .into_par_iter()
            .filter_map(|idx| {
                let inside = self.inside[idx];
                let centre = self.grid.centre(idx % nx, (idx / nx) % ny, idx / (nx * ny));
                if inside && self.distance[idx] as f64 > reach + h {
                    let d = self.distance[idx] as f64;
                    return Some(CellSpan { centre, shallow: d - h, deep: d });
                }
                if !inside && !near_inside(idx) {
                    return None;
                }
                let q = [centre.x as f32, centre.y as f32, centre.z as f32];
                // Surface-nets triangles are about a cell across: the nearest few centroids hold
                // the nearest triangle.
                let nearest = knn
                    .nearest(&q, MESH_CANDIDATES)
                    .into_iter()
                    .map(|(i, _)| point_triangle_distance(centre, &triangles[i]))
                    .fold(f64::INFINITY, f64::min);
                let depth = if inside { nearest } else { -nearest };
                let (shallow, deep) = ((depth - 0.5 * h).max(0.0), depth + 0.5 * h);
                // The mesh's vertices are single precision: an outside cell against a face would
                // otherwise keep a share of its rounding.
                (deep - shallow > 1e-6 * h).then_some(CellSpan { centre, shallow, deep })
            })
            .collect()
    }

    /// The surface mesh's triangles in world space.
    fn surface_triangles(&self) -> Vec<[DVec3; 3]> {
        let Some(mesh) = self.surface_mesh() else {
            return Vec::new();
        };
        let h = self.grid.cell;
        // Sample i of the padded field is cell i - 1, whose centre is min + (i - 0.5) h.
        let world = |i: u32| {
            let p = mesh.positions[i as usize];
            self.grid.min + (DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - 0.5) * h
        };
        mesh.indices.chunks_exact(3).map(|t| [world(t[0]), world(t[1]), world(t[2])]).collect()
    }

    /// The area of the solid's surface (grid units squared): a surface-nets mesh of the fused
    /// signed distance where views voted on a cell, of the occupancy elsewhere, so a surface
    /// seen by the views sits at its sub-cell position and a filled cavity's at the midpoint of
    /// its cells. A staircase of cells would overcount a slanted face by up to sqrt(3); the mesh
    /// does not. Both faces of a wall one cell thin count.
    pub fn surface_area(&self) -> f64 {
        let Some(mesh) = self.surface_mesh() else {
            return 0.0;
        };
        let at = |i: u32| {
            let p = mesh.positions[i as usize];
            DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
        };
        let cells2: f64 = mesh.indices.chunks_exact(3).map(|t| 0.5 * (at(t[1]) - at(t[0])).cross(at(t[2]) - at(t[0])).length()).sum();
        cells2 * self.grid.cell * self.grid.cell
    }

    /// The surface mesh's triangles (see [`Solid::surface_area`]), in world space, each with its
    /// outward normal.
    pub fn surface_faces(&self) -> Vec<SurfaceFace> {
        let h = self.grid.cell;
        self.surface_triangles()
            .into_iter()
            .filter_map(|[a, b, c]| {
                let cross = (b - a).cross(c - a);
                let area = 0.5 * cross.length();
                (area > 0.0).then(|| {
                    let centroid = (a + b + c) / 3.0;
                    let mut normal = cross.normalize();
                    // The winding says nothing of which side is inside; the occupancy does.
                    if self.inside_at(centroid + normal * (0.5 * h)) && !self.inside_at(centroid - normal * (0.5 * h)) {
                        normal = -normal;
                    }
                    SurfaceFace { centroid, normal, area }
                })
            })
            .collect()
    }

    /// The surface-nets mesh, in the cell units of the grid grown by one outside layer; `None`
    /// for a grid too thin to hold a surface.
    fn surface_mesh(&self) -> Option<fast_surface_nets::SurfaceNetsBuffer> {
        use fast_surface_nets::ndshape::RuntimeShape;
        use fast_surface_nets::{SurfaceNetsBuffer, surface_nets};
        let [nx, ny, nz] = self.grid.dims;
        if nx < 2 || ny < 2 || nz < 2 {
            return None;
        }
        let h = self.grid.cell;
        // Negative inside, in cells, within [-1, 1]: where the fused distance disagrees with the
        // final occupancy (a filled pocket), the occupancy wins.
        let value = |idx: usize| -> f32 {
            let (inside, sdf) = (self.inside[idx], self.sdf[idx]);
            let s = (sdf as f64 / h).clamp(-1.0, 1.0) as f32;
            match (inside, sdf.is_finite()) {
                (true, true) if s < 0.0 => s,
                (false, true) if s > 0.0 => s,
                (true, _) => -1.0,
                (false, _) => 1.0,
            }
        };
        // One outside layer around the grid: surface nets makes no faces on an extent's positive
        // boundary (chunks are meant to tile), so a face in the grid's last inside layer would
        // be dropped without it.
        let [px, py, pz] = [nx + 2, ny + 2, nz + 2];
        let mut field = vec![1.0f32; px * py * pz];
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    field[((z + 1) * py + y + 1) * px + x + 1] = value((z * ny + y) * nx + x);
                }
            }
        }
        let shape = RuntimeShape::<u32, 3>::new([px as u32, py as u32, pz as u32]);
        let mut mesh = SurfaceNetsBuffer::default();
        surface_nets(&field, &shape, [0; 3], [px as u32 - 1, py as u32 - 1, pz as u32 - 1], &mut mesh);
        Some(mesh)
    }

    /// Whether the cell holding `p` is inside (outside the grid: no).
    pub fn inside_at(&self, p: DVec3) -> bool {
        let q = (p - self.grid.min) / self.grid.cell;
        let [nx, ny, nz] = self.grid.dims;
        if q.x < 0.0 || q.y < 0.0 || q.z < 0.0 {
            return false;
        }
        let (x, y, z) = (q.x as usize, q.y as usize, q.z as usize);
        x < nx && y < ny && z < nz && self.inside[(z * ny + y) * nx + x]
    }

    /// How far inside the solid reaches below a surface face, along its inward normal, in steps
    /// of half a cell, up to `limit`: the thickness of the wall (or part) under it.
    pub fn depth_below(&self, face: &SurfaceFace, limit: f64) -> f64 {
        let step = 0.5 * self.grid.cell;
        let mut d = step;
        while d < limit && self.inside_at(face.centroid - face.normal * d) {
            d += step;
        }
        d.min(limit)
    }

    pub fn count(&self) -> usize {
        self.inside.iter().filter(|i| **i).count()
    }

    /// The inside volume, with the sub-cell shares near the surface.
    pub fn volume(&self) -> f64 {
        let h = self.grid.cell;
        self.spans().map(|s| ((s.deep - s.shallow) / h).min(1.0)).sum::<f64>() * self.grid.cell_volume()
    }
}

/// How many of the nearest triangle centroids a cell's distance to the surface mesh considers.
const MESH_CANDIDATES: usize = 8;

/// The distance from `p` to the triangle `t` (Ericson, Real-Time Collision Detection, 5.1.5).
fn point_triangle_distance(p: DVec3, t: &[DVec3; 3]) -> f64 {
    let [a, b, c] = *t;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).length();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).length();
    }
    let denom = va + vb + vc;
    if denom.abs() < f64::MIN_POSITIVE {
        // A degenerate triangle: its nearest vertex.
        return ap.length().min(bp.length()).min(cp.length());
    }
    let (v, w) = (vb / denom, vc / denom);
    (p - (a + ab * v + ac * w)).length()
}

/// Outside cells that the grid's border cannot reach through outside cells become inside: every
/// camera sees a cell along a line of free space, so an enclosed pocket of "free" cells is depth
/// noise (a NeRF's, typically), not a cavity anyone observed. Their signed distance is dropped,
/// so their depth comes from the distance transform.
fn fill_cavities(dims: [usize; 3], inside: &mut [bool], sdf: &mut [f32]) {
    let [nx, ny, nz] = dims;
    let mut reached = vec![false; inside.len()];
    let mut stack: Vec<usize> = Vec::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                if x == 0 || y == 0 || z == 0 || x + 1 == nx || y + 1 == ny || z + 1 == nz {
                    let i = (z * ny + y) * nx + x;
                    if !inside[i] && !reached[i] {
                        reached[i] = true;
                        stack.push(i);
                    }
                }
            }
        }
    }
    while let Some(i) = stack.pop() {
        let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
        let mut visit = |j: usize| {
            if !inside[j] && !reached[j] {
                reached[j] = true;
                stack.push(j);
            }
        };
        if x > 0 {
            visit(i - 1);
        }
        if x + 1 < nx {
            visit(i + 1);
        }
        if y > 0 {
            visit(i - nx);
        }
        if y + 1 < ny {
            visit(i + nx);
        }
        if z > 0 {
            visit(i - nx * ny);
        }
        if z + 1 < nz {
            visit(i + nx * ny);
        }
    }
    for i in 0..inside.len() {
        if !inside[i] && !reached[i] {
            inside[i] = true;
            sdf[i] = f32::NAN;
        }
    }
}

/// Whether a point lies inside the object mask in every view it projects into: surface points
/// that fail are floaters, which must not stretch the grid's bounds.
pub fn inside_silhouettes(p: DVec3, views: &[CarveView<'_>]) -> bool {
    let mut seen = 0;
    for sighting in views.iter().filter_map(|v| v.sight(p)) {
        if !sighting.in_mask {
            return false;
        }
        seen += 1;
    }
    seen_by_enough(seen, views.len())
}

/// The object is what the cameras look at: a point in fewer than half of the images (near the
/// cameras, typically) is not part of it, whatever the few views that see it say. A NeRF's
/// floaters live there, and so does the far end of every visual hull.
fn seen_by_enough(seen: usize, views: usize) -> bool {
    2 * seen >= views
}

/// Whether a cell's centre is inside, and its fused signed distance where views voted on it.
fn classify(p: DVec3, views: &[CarveView<'_>], o: FusionOptions) -> (bool, f32) {
    const OUT: (bool, f32) = (false, f32::NAN);
    let (mut sum, mut votes, mut seen) = (0.0, 0u32, 0usize);
    for sighting in views.iter().filter_map(|v| v.sight(p)) {
        seen += 1;
        if !sighting.in_mask {
            return OUT;
        }
        let Some(depth) = sighting.depth else {
            continue;
        };
        // Seen through: in front of the nearest surface the pixel's neighbourhood observes.
        if depth.nearest > 0.0 && depth.nearest - depth.own > o.carve_tolerance {
            return OUT;
        }
        let observed = depth.observed;
        if observed <= 0.0 || !observed.is_finite() {
            continue;
        }
        // Positive in front of the observed surface (free space), negative behind it.
        let signed = observed - depth.own;
        if signed < -o.truncation {
            continue;
        }
        sum += signed.min(o.truncation);
        votes += 1;
    }
    if !seen_by_enough(seen, views.len()) {
        return OUT;
    }
    if votes == 0 {
        return (true, f32::NAN);
    }
    // The mean over voting views: positive outside, like each view's.
    let sdf = sum / votes as f64;
    (sdf <= 0.0, sdf as f32)
}

/// Squared distance, in cells, from every inside cell's centre to the nearest outside cell's
/// centre (0 for outside cells); exact, by three passes of the 1-D lower envelope of parabolas.
fn squared_distance_to_outside(dims: [usize; 3], inside: &[bool]) -> Vec<f64> {
    let [nx, ny, nz] = dims;
    // Beyond the grid is outside: a line with no outside cell measures to one cell past its ends.
    let mut f: Vec<f64> = inside.iter().map(|&i| if i { f64::INFINITY } else { 0.0 }).collect();
    // Along x: contiguous lines, padded at both ends with an outside cell.
    f.par_chunks_mut(nx).for_each(transform_padded);
    // Along y, then z: gather each line, transform, scatter back, one slice (or row) per task.
    f.par_chunks_mut(nx * ny).for_each(|slice| {
        let mut line = vec![0.0; ny];
        for x in 0..nx {
            for (y, l) in line.iter_mut().enumerate() {
                *l = slice[y * nx + x];
            }
            transform_padded(&mut line);
            for (y, l) in line.iter().enumerate() {
                slice[y * nx + x] = *l;
            }
        }
    });
    let columns: Vec<Vec<f64>> = (0..nx * ny)
        .into_par_iter()
        .map(|xy| {
            let mut line: Vec<f64> = (0..nz).map(|z| f[z * nx * ny + xy]).collect();
            transform_padded(&mut line);
            line
        })
        .collect();
    for (xy, line) in columns.into_iter().enumerate() {
        for (z, v) in line.into_iter().enumerate() {
            f[z * nx * ny + xy] = v;
        }
    }
    f
}

/// One pass over a line with an outside cell one step beyond each end.
fn transform_padded(line: &mut [f64]) {
    let mut padded = Vec::with_capacity(line.len() + 2);
    padded.push(0.0);
    padded.extend_from_slice(line);
    padded.push(0.0);
    let out = lower_envelope(&padded);
    line.copy_from_slice(&out[1..out.len() - 1]);
}

/// `out[q] = min_p (q - p)^2 + f[p]` (Felzenszwalb and Huttenlocher 2012); `f` may hold
/// infinities but not only infinities.
fn lower_envelope(f: &[f64]) -> Vec<f64> {
    let n = f.len();
    let mut out = vec![f64::INFINITY; n];
    let seeds: Vec<usize> = (0..n).filter(|&q| f[q].is_finite()).collect();
    if seeds.is_empty() {
        return out;
    }
    // v: the parabolas of the envelope; z: where each starts to be the lowest.
    let mut v = vec![0usize; seeds.len()];
    let mut z = vec![0.0f64; seeds.len() + 1];
    let intersect = |p: usize, q: usize| ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
    let mut k = 0usize;
    v[0] = seeds[0];
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for &q in &seeds[1..] {
        let mut s = intersect(v[k], q);
        while s <= z[k] {
            k -= 1;
            s = intersect(v[k], q);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0usize;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = d * d + f[v[k]];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_points_distance_to_a_triangle_is_to_its_nearest_face_edge_or_vertex() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let close = |p: DVec3, want: f64| {
            let got = point_triangle_distance(p, &t);
            assert!((got - want).abs() < 1e-12, "{p}: {got} against {want}");
        };
        close(DVec3::new(0.25, 0.25, 2.0), 2.0); // above the face
        close(DVec3::new(0.25, 0.25, -0.5), 0.5); // below it
        close(DVec3::new(-3.0, -4.0, 0.0), 5.0); // beyond vertex a
        close(DVec3::new(2.0, 0.0, 0.0), 1.0); // beyond vertex b
        close(DVec3::new(0.0, 1.0, 1.0), 1.0); // above vertex c
        close(DVec3::new(0.5, -1.0, 0.0), 1.0); // beyond edge ab
        close(DVec3::new(-2.0, 0.5, 0.0), 2.0); // beyond edge ac
        close(DVec3::new(1.0, 1.0, 0.0), 0.5f64.sqrt()); // beyond edge bc
        // A degenerate triangle, a point: the distance to it.
        assert!((point_triangle_distance(DVec3::new(0.0, 3.0, 4.0), &[DVec3::ZERO; 3]) - 5.0).abs() < 1e-12);
    }

    /// A cube's cells measured from its surface mesh: the binary occupancy's mesh lies on the
    /// cells' faces (chamfered at edges and corners), so a face's first layer spans one cell
    /// below it and the second the next, and a cell outside touching the cube spans nothing.
    #[test]
    fn cells_below_the_surface_mesh_span_their_depth_below_it() {
        let (n, h) = (6usize, 0.01);
        let solid = crate::testing::cube_of_cells(n, h, DVec3::ZERO);
        let spans = solid.spans_below_surface(10.0 * h);
        // The middle of a face: cell (1, 3, 3) in its first layer, (2, 3, 3) in the second.
        let at = |x: usize| spans.iter().find(|s| (s.centre - solid.grid.centre(x, 3, 3)).length() < 1e-9).copied();
        let first = at(1).expect("the first layer counts");
        assert!(first.shallow.abs() < 1e-9 && (first.deep - h).abs() < 1e-9, "{first:?}");
        let second = at(2).expect("the second layer counts");
        assert!((second.shallow - h).abs() < 1e-9 && (second.deep - 2.0 * h).abs() < 1e-9, "{second:?}");
        assert!(at(0).is_none(), "the outside cell against the face holds nothing");
        // Every inside cell, and nothing else, holds some volume.
        assert_eq!(spans.len(), n * n * n);
    }

    fn brute_force(dims: [usize; 3], inside: &[bool]) -> Vec<f64> {
        let [nx, ny, nz] = dims;
        let idx = |x: i64, y: i64, z: i64| -> bool {
            if x < 0 || y < 0 || z < 0 || x >= nx as i64 || y >= ny as i64 || z >= nz as i64 {
                return false;
            }
            inside[(z as usize * ny + y as usize) * nx + x as usize]
        };
        let mut out = vec![0.0; inside.len()];
        for z in 0..nz as i64 {
            for y in 0..ny as i64 {
                for x in 0..nx as i64 {
                    if !idx(x, y, z) {
                        continue;
                    }
                    let mut best = f64::INFINITY;
                    for c in -1..=nz as i64 {
                        for b in -1..=ny as i64 {
                            for a in -1..=nx as i64 {
                                if !idx(a, b, c) {
                                    best = best.min(((a - x).pow(2) + (b - y).pow(2) + (c - z).pow(2)) as f64);
                                }
                            }
                        }
                    }
                    out[(z as usize * ny + y as usize) * nx + x as usize] = best;
                }
            }
        }
        out
    }

    #[test]
    fn the_distance_transform_matches_brute_force() {
        let dims = [9, 7, 6];
        // A pseudo-random blob, a full grid (outside only beyond it) and an empty one.
        let mut state = 12345u64;
        let blob: Vec<bool> = (0..dims.iter().product::<usize>())
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                !(state >> 33).is_multiple_of(5)
            })
            .collect();
        for inside in [blob, vec![true; 9 * 7 * 6], vec![false; 9 * 7 * 6]] {
            assert_eq!(squared_distance_to_outside(dims, &inside), brute_force(dims, &inside));
        }
    }

    #[test]
    fn enclosed_pockets_are_filled_and_open_ones_are_not() {
        // A 7^3 grid: a solid 5^3 block with a one-cell pocket at its centre, and a notch open
        // to the border.
        let dims = [7, 7, 7];
        let at = |x: usize, y: usize, z: usize| (z * 7 + y) * 7 + x;
        let mut inside: Vec<bool> = (0..343).map(|i| [i % 7, (i / 7) % 7, i / 49].iter().all(|c| (1..6).contains(c))).collect();
        inside[at(3, 3, 3)] = false;
        inside[at(1, 3, 3)] = false;
        let mut sdf = vec![0.5f32; 343];
        fill_cavities(dims, &mut inside, &mut sdf);
        assert!(inside[at(3, 3, 3)] && sdf[at(3, 3, 3)].is_nan(), "the enclosed pocket is filled");
        assert!(!inside[at(1, 3, 3)] && sdf[at(1, 3, 3)] == 0.5, "the notch reaches the border");
        assert!(!inside[at(0, 0, 0)]);
    }

    #[test]
    fn the_surface_area_of_a_ball_of_cells_is_the_spheres() {
        // A ball of radius 12 cells with its exact signed distance near the surface, and the
        // same ball as occupancy alone: within 3% of 4 pi r^2 either way (a staircase would give
        // about 1.5 times that).
        let n = 32usize;
        let grid = Grid { min: DVec3::ZERO, cell: 0.01, dims: [n; 3] };
        let c = DVec3::splat(0.16);
        let r = 0.12;
        let dist: Vec<f64> = (0..n * n * n).map(|i| (grid.centre(i % n, (i / n) % n, i / (n * n)) - c).length() - r).collect();
        let inside: Vec<bool> = dist.iter().map(|d| *d <= 0.0).collect();
        let want = 4.0 * std::f64::consts::PI * r * r;
        let mut solid = Solid::from_occupancy(grid, inside);
        let binary = solid.surface_area();
        assert!((binary - want).abs() < 0.03 * want, "occupancy alone: {binary} vs {want}");
        solid.sdf = dist.iter().map(|d| if d.abs() < 0.02 { *d as f32 } else { f32::NAN }).collect();
        let fused = solid.surface_area();
        assert!((fused - want).abs() < 0.02 * want, "with the signed distance: {fused} vs {want}");
    }

    #[test]
    fn a_box_filling_the_grid_to_its_border_layer_keeps_every_face() {
        // Regression: surface nets makes no faces on an extent's positive boundary, so the
        // faces of a box in the last inside layer (the grid is the bounds grown by one cell)
        // went missing and a box measured about a third too little area. The same 10 x 8 x 6
        // cell box with one outside layer around it and with three measures the same.
        let area_with_margin = |margin: usize| {
            let dims = [10 + 2 * margin, 8 + 2 * margin, 6 + 2 * margin];
            let inside: Vec<bool> = (0..dims.iter().product::<usize>())
                .map(|i| {
                    let (x, y, z) = (i % dims[0], (i / dims[0]) % dims[1], i / (dims[0] * dims[1]));
                    [x, y, z].iter().zip(dims).all(|(&c, n)| c >= margin && c + margin < n)
                })
                .collect();
            Solid::from_occupancy(Grid { min: DVec3::ZERO, cell: 0.01, dims }, inside).surface_area()
        };
        let (tight, loose) = (area_with_margin(1), area_with_margin(3));
        assert!((tight - loose).abs() < 1e-6 * loose, "{tight} vs {loose}");
        // Vertices sit midway between inside and outside centres; the edges are chamfered by
        // about half a cell, which costs a box this small some 11%.
        let want = 2.0 * (10.0 * 8.0 + 8.0 * 6.0 + 10.0 * 6.0) * 1e-4;
        assert!(tight < want && tight > 0.85 * want, "{tight} vs {want}");
    }

    #[test]
    fn a_slab_of_cells_measures_its_depth_from_both_faces() {
        let dims = [5, 5, 8];
        let inside: Vec<bool> = (0..200).map(|i| (1..7).contains(&(i / 25))).collect();
        let grid = Grid { min: DVec3::ZERO, cell: 0.01, dims };
        let solid = Solid::from_occupancy(grid, inside);
        let column: Vec<f32> = (0..8).map(|z| solid.distance[z * 25 + 12]).collect();
        let want = [0.0, 0.01, 0.02, 0.03, 0.03, 0.02, 0.01, 0.0];
        for (got, want) in column.iter().zip(want) {
            assert!((*got as f64 - want).abs() < 1e-7, "{column:?}");
        }
        assert!((solid.volume() - 150.0 * 1e-6).abs() < 1e-12);
    }
}
