//! Where the object stands on the floor: a grid in the floor's plane under its lowest points,
//! with what a foot encloses filled.

use glam::{DVec2, DVec3};

use super::Plane;

/// The object's footprint on the floor: the cells of a grid in the floor's plane under the
/// object's lowest layer of points (its foot: a mug's bottom ring, a table's four feet), with
/// the holes a foot encloses filled (the ring's inside, where a vessel's bottom lies). The floor
/// between a table's legs is no hole: it reaches the grid's edge.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    origin: DVec3,
    u: DVec3,
    v: DVec3,
    cell: f64,
    width: usize,
    cells: Vec<bool>,
}

impl Footprint {
    /// The footprint of `foot` (points just above the floor) on `floor`, at grid cell `cell`;
    /// `None` without points.
    pub fn of(foot: &[DVec3], floor: &Plane, cell: f64) -> Option<Self> {
        let first = *foot.first()?;
        let u = floor.normal.any_orthonormal_vector();
        let v = floor.normal.cross(u);
        let origin = first - floor.normal * floor.height(first);
        let uv = |p: DVec3| DVec2::new((p - origin).dot(u), (p - origin).dot(v)) / cell;
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for p in foot {
            lo = lo.min(uv(*p));
            hi = hi.max(uv(*p));
        }
        // A border of empty cells around the foot, from which the floor's flood starts.
        let lo = lo.floor() - 2.0;
        let (width, height) = ((hi.x.floor() - lo.x) as usize + 3, (hi.y.floor() - lo.y) as usize + 3);
        if width.saturating_mul(height) > 16 << 20 {
            return None;
        }
        let origin = origin + (u * lo.x + v * lo.y) * cell;
        let mut grid = Footprint { origin, u, v, cell, width, cells: vec![false; width * height] };
        for p in foot {
            if let Some(i) = grid.index(*p) {
                grid.cells[i] = true;
            }
        }
        grid.fill_enclosed(height);
        Some(grid)
    }

    /// The grid cell `p` projects into, as (column, row); off the grid when either is out of range.
    fn cell_of(&self, p: DVec3) -> (i64, i64) {
        let q = p - self.origin;
        ((q.dot(self.u) / self.cell).floor() as i64, (q.dot(self.v) / self.cell).floor() as i64)
    }

    /// The index of cell (x, y), when it is on the grid.
    fn index_at(&self, x: i64, y: i64) -> Option<usize> {
        let height = (self.cells.len() / self.width) as i64;
        (x >= 0 && y >= 0 && x < self.width as i64 && y < height).then(|| (y * self.width as i64 + x) as usize)
    }

    fn index(&self, p: DVec3) -> Option<usize> {
        let (x, y) = self.cell_of(p);
        self.index_at(x, y)
    }

    /// Whether `p` projects onto the footprint (a cell of it or one next to it, for the noise of
    /// the points that drew it).
    pub fn covers(&self, p: DVec3) -> bool {
        let (x, y) = self.cell_of(p);
        (-1..=1).any(|dy| (-1..=1).any(|dx| self.index_at(x + dx, y + dy).is_some_and(|i| self.cells[i])))
    }

    /// Empty cells that no path of empty cells joins to the grid's edge become footprint.
    fn fill_enclosed(&mut self, height: usize) {
        let w = self.width;
        let mut outside = vec![false; self.cells.len()];
        let mut stack: Vec<usize> =
            (0..w).flat_map(|x| [x, (height - 1) * w + x]).chain((0..height).flat_map(|y| [y * w, y * w + w - 1])).collect();
        while let Some(i) = stack.pop() {
            if self.cells[i] || outside[i] {
                continue;
            }
            outside[i] = true;
            let (x, y) = (i % w, i / w);
            if x > 0 {
                stack.push(i - 1);
            }
            if x + 1 < w {
                stack.push(i + 1);
            }
            if y > 0 {
                stack.push(i - w);
            }
            if y + 1 < height {
                stack.push(i + w);
            }
        }
        for (c, out) in self.cells.iter_mut().zip(outside) {
            *c = *c || !out;
        }
    }
}
