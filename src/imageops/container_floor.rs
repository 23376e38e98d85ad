//! Floors and lids of a container told from the concrete's own mortar: both are
//! homogeneous against concrete, so a floor or lid must also lie apart from the
//! mortar's grey level.

use ndarray::Array3;

use crate::model::{Grid, SampleShape};

/// Whether the bins of a floor or lid lie apart from the mortar's level by three of
/// their own deviations. Mortar is homogeneous against concrete too, so a run of
/// mortar above or below the aggregates (a cast face's mortar-rich skin, a mortar
/// cap) would otherwise pass for a container; a floor at the mortar's own level is
/// told from it by nothing, and is left in.
/// `bins` hold the count, sum and sum of squares of their values.
pub(super) fn stands_apart(bins: &[[f64; 3]], mortar: f64) -> bool {
    let mut all = [0.0; 3];
    for b in bins {
        for k in 0..3 {
            all[k] += b[k];
        }
    }
    let Some(var) = (all[0] > 0.0).then(|| (all[2] / all[0] - (all[1] / all[0]).powi(2)).max(0.0))
    else {
        return false;
    };
    (all[1] / all[0] - mortar).abs() > 3.0 * var.sqrt()
}

/// The most frequent grey value inside the shape, more than `lateral_skip_mm` below
/// its lateral surface (clear of a tube): the mortar wherever it is the larger phase,
/// as in concrete. From a histogram of a strided sample, smoothed over three bins;
/// None where there are too few voxels.
pub(super) fn concrete_mode(
    values: &Array3<f32>,
    grid: &Grid,
    outer: &SampleShape,
    lateral_skip_mm: f64,
) -> Option<f64> {
    let (nz, ny, nx) = values.dim();
    let stride = ((nz * ny * nx) as f64 / 2e6).cbrt().ceil().max(1.0) as usize;
    let mut picked = Vec::new();
    for z in (0..nz).step_by(stride) {
        for y in (0..ny).step_by(stride) {
            for x in (0..nx).step_by(stride) {
                let p = grid.world([z, y, x]);
                if outer.contains(p) && outer.lateral_depth(p) > lateral_skip_mm {
                    picked.push(f64::from(values[[z, y, x]]));
                }
            }
        }
    }
    if picked.len() < 200 {
        return None;
    }
    picked.sort_by(f64::total_cmp);
    let (lo, hi) = (picked[picked.len() / 100], picked[picked.len() * 99 / 100]);
    const BINS: usize = 128;
    let width = (hi - lo).max(f64::MIN_POSITIVE) / BINS as f64;
    let mut counts = [0.0; BINS];
    for v in picked.iter().filter(|v| (lo..=hi).contains(*v)) {
        counts[(((v - lo) / width) as usize).min(BINS - 1)] += 1.0;
    }
    let smoothed = |b: usize| {
        counts[b.saturating_sub(1)..(b + 2).min(BINS)]
            .iter()
            .sum::<f64>()
    };
    let mode = (0..BINS).max_by(|&a, &b| smoothed(a).total_cmp(&smoothed(b)))?;
    Some(lo + (mode as f64 + 0.5) * width)
}
