use crate::model::{Cylinder, Grid};
use ndarray::{Array2, Array3, Axis};

/// Fits a z-axis cylinder to a mask of sample voxels (anything denser than air).
///
/// The z extent is the run of slices holding at least half the largest slice area;
/// within it, a column belongs to the sample if it is sample in at least half of
/// those slices, which ignores pores and noise. The radius is that of the disc with
/// the columns' area; the centre is their centroid. Returns None for an empty mask.
pub fn fit_cylinder(sample: &Array3<bool>, grid: &Grid) -> Option<Cylinder> {
    let per_slice: Vec<usize> = sample
        .axis_iter(Axis(0))
        .map(|s| s.iter().filter(|&&v| v).count())
        .collect();
    let max = *per_slice.iter().max()?;
    if max == 0 {
        return None;
    }
    let z_first = per_slice.iter().position(|&c| 2 * c >= max)?;
    let z_last = per_slice.iter().rposition(|&c| 2 * c >= max)?;
    let nslices = z_last - z_first + 1;
    let (_, ny, nx) = sample.dim();
    let mut columns = Array2::<u32>::zeros((ny, nx));
    for z in z_first..=z_last {
        ndarray::Zip::from(&mut columns)
            .and(sample.index_axis(Axis(0), z))
            .for_each(|c, &s| *c += u32::from(s));
    }
    let (mut n, mut sy, mut sx) = (0.0f64, 0.0f64, 0.0f64);
    for ((y, x), &c) in columns.indexed_iter() {
        if 2 * c as usize >= nslices {
            n += 1.0;
            sy += y as f64;
            sx += x as f64;
        }
    }
    if n == 0.0 {
        return None;
    }
    let centre = grid.world_f([0.0, sy / n, sx / n]);
    let area = n * grid.spacing[0] * grid.spacing[1];
    let half = 0.5 * grid.spacing[2];
    Some(Cylinder {
        centre: [centre[0], centre[1]],
        radius: (area / std::f64::consts::PI).sqrt(),
        z_min: grid.world([z_first, 0, 0])[2] - half,
        z_max: grid.world([z_last, 0, 0])[2] + half,
    })
}
