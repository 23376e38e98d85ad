//! Block-mean downscaling of grey volumes.

use ndarray::{Array3, Zip};

use crate::model::Volume;

/// Integer downscaling of a grey volume by the mean of each `factor^3` block (blocks
/// at the far edges average the voxels they have), on [`crate::model::Grid::downscaled`].
/// Parallel; the result does not depend on the threads.
pub fn downscale_mean(volume: &Volume<f32>, factor: usize) -> Volume<f32> {
    if factor <= 1 {
        return volume.clone();
    }
    let (nz, ny, nx) = volume.data.dim();
    let grid = volume.grid.downscaled(factor);
    let shape = (grid.shape[0], grid.shape[1], grid.shape[2]);
    let data = Zip::indexed(&mut Array3::<f32>::zeros(shape)).par_map_collect(|(bz, by, bx), _| {
        let (mut sum, mut n) = (0.0f64, 0u32);
        for z in bz * factor..((bz + 1) * factor).min(nz) {
            for y in by * factor..((by + 1) * factor).min(ny) {
                for x in bx * factor..((bx + 1) * factor).min(nx) {
                    sum += f64::from(volume.data[[z, y, x]]);
                    n += 1;
                }
            }
        }
        (sum / f64::from(n)) as f32
    });
    Volume::new(grid, data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Grid;

    #[test]
    fn block_means_and_the_coarse_grid() {
        let grid = Grid::new([4, 4, 5], [0.5, 0.5, 1.0]);
        let data = Array3::from_shape_fn((4, 4, 5), |(z, y, x)| (z * 100 + y * 10 + x) as f32);
        let coarse = downscale_mean(&Volume::new(grid, data), 2);
        assert_eq!(coarse.data.dim(), (2, 2, 3));
        // Block (0, 0, 0): z, y, x in {0, 1}: mean 55.5; the edge block x = 4 alone: 59.
        assert_eq!(coarse.data[[0, 0, 0]], 55.5);
        assert_eq!(coarse.data[[0, 0, 2]], 59.0);
        assert_eq!(coarse.grid.spacing, [1.0, 1.0, 2.0]);
        // The coarse centre of block 0 is the mean of its voxel centres.
        assert_eq!(coarse.grid.world([0, 0, 0]), [0.25, 0.25, 0.5]);
    }
}
