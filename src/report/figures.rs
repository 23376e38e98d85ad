//! What the HTML report shows that the JSON summary does not hold: the pictures
//! (slices, the mesh cut open), the grey histogram and the size distributions.
//! Kept in the summary under `figures`, so that `tomomesh report` can draw the
//! page again from a finished run.

use serde::{Deserialize, Serialize};

use super::cut_view::cut_view;
use super::picture::Palette;
use super::slices::{slice_figures, GreySlices, SliceFigure};
use super::tables::FittedPhase;
use crate::error::Result;
use crate::model::{LabelVolume, SampleShape, TetMesh, MATRIX_LABEL};
use crate::shared::histogram::Histogram;
use crate::shared::measures::{passing_by_volume, size_distribution, LabelMeasure};

/// Pixels along the longer side of the mesh picture.
const CUT_VIEW_PIXELS: usize = 720;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Figures {
    /// The mid-slices normal to z, y and x (none when the grey scan was not kept:
    /// a mesh made from labels).
    pub slices: Vec<SliceFigure>,
    pub histogram: Option<HistogramFigure>,
    pub sieve: SieveFigure,
    pub cut_view: ImageFigure,
}

/// The grey values inside the sample, with the thresholds and fitted phases.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HistogramFigure {
    pub lo: f64,
    pub hi: f64,
    pub counts: Vec<u64>,
    pub thresholds: Vec<(f64, String)>,
    pub phases: Vec<FittedPhase>,
}

impl HistogramFigure {
    pub fn histogram(&self) -> Histogram {
        Histogram {
            lo: self.lo,
            hi: self.hi,
            counts: self.counts.clone(),
        }
    }
}

/// Size distributions by volume, (equivalent diameter mm, fraction passing):
/// the labels before and after sieving, and the particles' regions in the mesh.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SieveFigure {
    pub cutoff_radius_mm: f64,
    pub before: Vec<(f64, f64)>,
    pub after: Vec<(f64, f64)>,
    pub meshed: Vec<(f64, f64)>,
}

/// A PNG picture, base64.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ImageFigure {
    pub width: usize,
    pub height: usize,
    pub png: String,
}

/// What the figures are made from.
pub struct FigureInputs<'a> {
    /// The scan's mid-slices, when the run started from a grey scan.
    pub grey: Option<&'a GreySlices>,
    pub labels: &'a LabelVolume,
    pub sample: Option<SampleShape>,
    pub histogram: Option<HistogramFigure>,
    pub before_sieve: &'a [LabelMeasure],
    pub after_sieve: &'a [LabelMeasure],
    pub cutoff_radius_mm: f64,
    pub mesh: &'a TetMesh,
    /// Where the worst tets are (centroids), ringed in the mesh picture.
    pub worst_tets: Vec<[f64; 3]>,
}

impl Figures {
    pub fn of(inputs: FigureInputs) -> Result<Figures> {
        let palette = Palette::of(&inputs.mesh.tags);
        let slices = match inputs.grey {
            Some(grey) => slice_figures(grey, inputs.labels, inputs.sample.as_ref(), &palette)?,
            None => Vec::new(),
        };
        let picture = cut_view(inputs.mesh, &palette, CUT_VIEW_PIXELS, &inputs.worst_tets);
        Ok(Figures {
            slices,
            histogram: inputs.histogram,
            sieve: SieveFigure {
                cutoff_radius_mm: inputs.cutoff_radius_mm,
                before: size_distribution(inputs.before_sieve),
                after: size_distribution(inputs.after_sieve),
                meshed: meshed_distribution(inputs.mesh),
            },
            cut_view: ImageFigure {
                width: picture.width,
                height: picture.height,
                png: picture.to_png_base64()?,
            },
        })
    }
}

/// The particles' size distribution from their regions' volumes in the mesh.
fn meshed_distribution(mesh: &TetMesh) -> Vec<(f64, f64)> {
    let mut volume = std::collections::BTreeMap::<u32, f64>::new();
    for (t, &region) in mesh.tet_region.iter().enumerate() {
        let particle =
            region > MATRIX_LABEL && !mesh.tags.is_pore(region) && Some(region) != mesh.tags.itz();
        if particle {
            *volume.entry(region).or_default() += mesh.tet_volume(t);
        }
    }
    passing_by_volume(
        volume
            .into_values()
            .map(|v| ((6.0 * v / std::f64::consts::PI).cbrt(), v))
            .collect(),
    )
}
