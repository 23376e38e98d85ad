//! A uniform grid of cubic buckets over a bounding box: the cell geometry of the
//! closest-triangle search ([`super::triangle_search`]) and of the sizing field's
//! nearest-point search.

use crate::model::mesh_math::bounding_box;

pub struct BucketGrid {
    pub origin: [f64; 3],
    pub cell: f64,
    pub dims: [usize; 3],
}

impl BucketGrid {
    /// Over the bounding box of `points`, cells of edge `cell` or, where that
    /// would make more than `max_per_axis` along an axis, wider.
    pub fn over(points: &[[f64; 3]], cell: f64, max_per_axis: usize) -> BucketGrid {
        let (lo, hi) = bounding_box(points);
        let origin = lo.map(|x| if x.is_finite() { x } else { 0.0 });
        let span = |k: usize| (hi[k] - origin[k]).max(0.0);
        let extent = (0..3).map(span).fold(0.0, f64::max);
        let cell = cell.max(extent / max_per_axis as f64).max(1e-9);
        BucketGrid {
            origin,
            cell,
            dims: [0, 1, 2].map(|k| (span(k) / cell) as usize + 1),
        }
    }

    #[allow(clippy::len_without_is_empty)]
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// The cell holding `p`; points outside the box go to the nearest cell.
    pub fn coords(&self, p: [f64; 3]) -> [usize; 3] {
        [0, 1, 2].map(|k| {
            (((p[k] - self.origin[k]) / self.cell).max(0.0) as usize).min(self.dims[k] - 1)
        })
    }

    pub fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }
}
