//! Tets on a regular grid of cell centres: which cells each tet holds (for
//! comparing meshes and for fitting spheres inside particles).

use crate::model::mesh_math::{cross, dot, sub};

/// A regular grid: cell `(x, y, z)` has its centre at `min + (i + 0.5) * step`.
#[derive(Debug, Clone, Copy)]
pub struct CellGrid {
    pub min: [f64; 3],
    pub step: f64,
    /// Cells along x, y, z; a cell's index is `(z * ny + y) * nx + x`.
    pub dims: [usize; 3],
}

impl CellGrid {
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The centre of cell `(x, y, z)`.
    pub fn centre(&self, cell: [usize; 3]) -> [f64; 3] {
        [0, 1, 2].map(|k| self.min[k] + (cell[k] as f64 + 0.5) * self.step)
    }

    /// The cells whose centres lie in the tet `p` (a little tolerant, so that a
    /// centre on a face shared by two tets is in both), by index, in raster order.
    pub fn tet_cells(&self, p: [[f64; 3]; 4]) -> Vec<usize> {
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for k in 0..3 {
            let (a, b) = p
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
                    (a.min(q[k]), b.max(q[k]))
                });
            lo[k] = ((a - self.min[k]) / self.step - 0.5).ceil().max(0.0) as usize;
            hi[k] = (((b - self.min[k]) / self.step - 0.5).floor().max(-1.0) + 1.0) as usize;
            hi[k] = hi[k].min(self.dims[k]);
        }
        let [nx, ny, _] = self.dims;
        let inside = Barycentric::new(p);
        let mut cells = Vec::new();
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    if inside.contains(self.centre([x, y, z])) {
                        cells.push((z * ny + y) * nx + x);
                    }
                }
            }
        }
        cells
    }
}

/// Point-in-tet by barycentric coordinates.
struct Barycentric {
    origin: [f64; 3],
    inverse: [[f64; 3]; 3],
    ok: bool,
}

impl Barycentric {
    fn new(p: [[f64; 3]; 4]) -> Self {
        let (a, b, c) = (sub(p[1], p[0]), sub(p[2], p[0]), sub(p[3], p[0]));
        let det = dot(a, cross(b, c));
        let ok = det.abs() > 0.0;
        let inv = |u: [f64; 3]| u.map(|x| if ok { x / det } else { 0.0 });
        Barycentric {
            origin: p[0],
            inverse: [inv(cross(b, c)), inv(cross(c, a)), inv(cross(a, b))],
            ok,
        }
    }

    fn contains(&self, q: [f64; 3]) -> bool {
        if !self.ok {
            return false;
        }
        const EPS: f64 = 1e-12;
        let d = sub(q, self.origin);
        let l = self.inverse.map(|row| dot(row, d));
        l.iter().all(|&x| x >= -EPS) && l[0] + l[1] + l[2] <= 1.0 + EPS
    }
}
