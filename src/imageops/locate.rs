//! Air and the sample in it: the air's grey level (the lowest of three classes in
//! the whole volume), the sample fitted where the grey value crosses halfway from
//! the air to the mortar, or given. A sample that fills the whole view (a region of
//! interest cropped inside it, or a packing whose pore space reaches every face)
//! leaves no air outside it: then no class is air, every voxel is the sample's, and
//! nothing is measured against an air level.

use std::borrow::Cow;

use ndarray::Array3;

use super::contrast::check_sample_contrast;
use super::options::ImagingOptions;
use super::sample::{fit_sample, SampleFit};
use super::sample_surface::refined_to_subvoxel;
use super::threshold::{class_stats, multi_otsu3};
use crate::error::{Error, Result};
use crate::model::{Grid, SampleShape};
use crate::shared::histogram::histogram;

/// Air, and the sample inside it.
pub(super) struct Located {
    /// Voxels at or below it are air (minus infinity: no air in view).
    pub air_threshold: f64,
    /// Mean grey value of the air; without air in view, of the lowest class, which
    /// is then a phase of the sample and is measured against nothing.
    pub air_level: f64,
    /// False when the sample fills the view: no voxel is air outside it.
    pub air_in_view: bool,
    pub sample: SampleShape,
    pub sample_fit: Option<SampleFit>,
}

impl Located {
    /// The options this scan allows: without air in view, no flattening (its gains
    /// are relative to the air).
    pub fn options_for<'a>(&self, options: &'a ImagingOptions) -> Cow<'a, ImagingOptions> {
        if self.air_in_view || !options.flatten {
            Cow::Borrowed(options)
        } else {
            Cow::Owned(ImagingOptions {
                flatten: false,
                ..options.clone()
            })
        }
    }

    /// The level the mixture's pore phase is held at: the air's (None without air
    /// in view: no pore phase).
    pub fn pore_anchor(&self) -> Option<f64> {
        self.air_in_view.then_some(self.air_level)
    }

    /// The air threshold as reported (None without air in view).
    pub fn reported_air_threshold(&self) -> Option<f64> {
        self.air_in_view.then_some(self.air_threshold)
    }

    /// The depth in voxels of the rim whose values say little, `usual` where air
    /// blurs the sample's surface; none where the sample fills the view: the view's
    /// faces cut it, and its outermost voxels are as good as any.
    pub fn rim_vox(&self, usual: f64) -> f64 {
        if self.air_in_view {
            usual
        } else {
            0.0
        }
    }
}

/// Air (three-class Otsu on the whole volume) and the sample: fitted where the
/// grey value crosses halfway from air to mortar, or given; less the margin. Pores
/// as a phase (`find_pores`) are refused where no air is in view.
pub(super) fn locate_sample(
    filtered: &Array3<f32>,
    grid: &Grid,
    options: &ImagingOptions,
    find_pores: bool,
) -> Result<Located> {
    // Air is the lowest of three classes in the whole volume, for either contrast;
    // the mortar is the more populous of the other two. The sample surface is where
    // the value crosses halfway from air to mortar, which is unbiased for a blurred
    // edge (the air/solid Otsu threshold is not: it sits near the air).
    let whole = histogram(filtered, None, 256);
    let (air_threshold, t2) = multi_otsu3(&whole);
    let classes = class_stats(&whole, &[air_threshold, t2]);
    let mortar_level = if classes[1].1 >= classes[2].1 {
        classes[1].0
    } else {
        classes[2].0
    };
    let air_level = classes[0].0;
    let (found, sample_fit) = match (options.sample.fit_kind(), options.sample.given()) {
        (Some(kind), _) => {
            check_sample_contrast(filtered, air_level, mortar_level)?;
            let fit = fit_sample(
                filtered,
                0.5 * (air_level + mortar_level),
                grid,
                kind,
                options.find_container_wall,
            )
            .ok_or_else(|| {
                Error::stage(
                    "sample mask",
                    "no voxel is brighter than the air threshold",
                    "check that the scan contains a sample",
                )
            })?;
            let fit = SampleFit {
                shape: refined_to_subvoxel(filtered, grid, &fit),
                ..fit
            };
            (fit.shape, Some(fit))
        }
        (None, Some(given)) => (given, None),
        (None, None) => unreachable!("a sample spec is fitted or given"),
    };
    let air_in_view = !fills_the_view(&found, grid);
    if find_pores && !air_in_view {
        return Err(no_air_for_pores(&found));
    }
    let sample = (options.sample_margin_mm >= 0.0)
        .then(|| found.shrunk(options.sample_margin_mm, 0.0))
        .flatten()
        .ok_or_else(|| {
            Error::parameter(
                format!(
                    "sample margin {} mm does not fit the sample ({})",
                    options.sample_margin_mm,
                    found.describe()
                ),
                "give a margin of 0 or more and below half the sample's width",
            )
        })?;
    Ok(Located {
        air_threshold: if air_in_view {
            air_threshold
        } else {
            f64::NEG_INFINITY
        },
        air_level,
        air_in_view,
        sample,
        sample_fit,
    })
}

/// Pores are told by the air's grey level, which a scan without air in view does
/// not show.
fn no_air_for_pores(sample: &SampleShape) -> Error {
    Error::stage(
        "pores",
        format!(
            "the sample fills the whole view ({}): no air is in view, and pores are found \
             at the air's grey level",
            sample.describe()
        ),
        "mesh the pores as matrix (`--pores matrix`), or use a scan that shows air around \
         the sample",
    )
}

/// Whether the sample holds the centre of every corner voxel of the volume: then
/// no air surrounds it anywhere in the view (a box fitted to the whole volume, or a
/// cylinder wider than the view's diagonal).
pub(super) fn fills_the_view(sample: &SampleShape, grid: &Grid) -> bool {
    let last = grid.shape.map(|n| n.saturating_sub(1));
    (0..8).all(|corner: usize| {
        let index = [0, 1, 2].map(|axis| {
            if corner >> axis & 1 == 1 {
                last[axis]
            } else {
                0
            }
        });
        sample.contains(grid.world(index))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Cylinder, SampleBox};

    #[test]
    fn a_sample_fills_the_view_only_when_it_holds_every_corner() {
        let grid = Grid::new([10, 20, 30], [1.0; 3]);
        let whole = SampleShape::Box(SampleBox {
            min: [-0.5, -0.5, -0.5],
            max: [29.5, 19.5, 9.5],
        });
        assert!(fills_the_view(&whole, &grid));
        // One voxel less at the top: the top slice is air.
        let lower = whole.with_z_range(-0.5, 8.0);
        assert!(!fills_the_view(&lower, &grid));
        let inscribed = SampleShape::Cylinder(Cylinder {
            centre: [14.5, 9.5],
            radius: 9.5,
            z_min: -0.5,
            z_max: 9.5,
        });
        assert!(!fills_the_view(&inscribed, &grid));
        let wider = SampleShape::Cylinder(Cylinder {
            radius: 20.0,
            ..match inscribed {
                SampleShape::Cylinder(c) => c,
                SampleShape::Box(_) => unreachable!(),
            }
        });
        assert!(fills_the_view(&wider, &grid));
    }

    /// Two phases in cubes of 4 voxels, filling the view as a crop inside a
    /// sample does.
    fn crop(n: usize) -> Array3<f32> {
        Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let cell = (z / 4 * 7 + y / 4 * 3 + x / 4 * 5) % 3;
            if cell == 0 {
                0.5
            } else {
                0.8
            }
        })
    }

    #[test]
    fn a_crop_has_no_air_class_and_no_pores() {
        let grid = Grid::new([24; 3], [1.0; 3]);
        let options = ImagingOptions::default();
        let located = locate_sample(&crop(24), &grid, &options, false).expect("located");
        assert!(!located.air_in_view);
        assert_eq!(located.air_threshold, f64::NEG_INFINITY);
        assert_eq!(located.reported_air_threshold(), None);
        assert_eq!(located.pore_anchor(), None);
        assert!(!located.options_for(&options).flatten);
        assert_eq!(located.rim_vox(2.0), 0.0);
        let refused = locate_sample(&crop(24), &grid, &options, true).err();
        assert!(
            refused.is_some_and(|e| e.to_string().contains("--pores matrix")),
            "pores as a phase need air in view"
        );
    }
}
