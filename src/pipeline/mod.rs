//! The order of stages, from a grey scan to a labelled tet mesh, with a report of
//! what every stage changed and how long it took.

use std::borrow::Cow;
use std::time::Instant;

use ndarray::{Array3, Zip};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::imageops::{
    apply_flattening, blur_in_place, class_stats, fit_sample, gaussian_blur_within, histogram,
    measure_flattening, median_filter, multi_otsu3, otsu, Cylinder, Flattening, SampleFit,
    ShapeKind,
};
use crate::labelling::{self, SieveReport};
use crate::mesh::{mesh_complex, mesh_quality, tetgen::Tetgen, MeshOptions, MeshQuality};
use crate::model::{
    Grid, LabelVolume, SampleBox, SampleShape, TetMesh, Volume, MATRIX_LABEL, OUTSIDE_LABEL,
};
use crate::repair::{check_topology, ComplexCheck};
use crate::surface::{build_surface, SurfaceOptions, SurfaceReport};

/// Which phase the aggregates are, relative to the mortar.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Aggregates darker than mortar (neutron imaging of concrete).
    Dark,
    /// Aggregates brighter than mortar (x-ray imaging).
    Bright,
}

/// How touching particles are told apart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Separation {
    /// 6-connected components: touching particles stay one.
    Components,
    /// Watershed of the distance map (see [`labelling::watershed`]): two particles
    /// stay apart if both rise `h_mm` above their saddle (None: half a voxel edge),
    /// or if the saddle is below `neck_ratio` times the smaller peak (a neck
    /// narrower than that fraction of the smaller grain; default 0: off).
    Watershed {
        h_mm: Option<f64>,
        #[serde(default)]
        neck_ratio: f64,
    },
}

/// The aggregate/mortar threshold; in TOML `"auto"` or a number.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "ThresholdRepr", into = "ThresholdRepr")]
pub enum Threshold {
    /// Otsu on the smoothed values inside the fitted sample.
    Auto,
    /// A grey value in the scan's own units.
    Value(f64),
}

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum ThresholdRepr {
    Word(AutoWord),
    Value(f64),
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum AutoWord {
    Auto,
}

impl From<ThresholdRepr> for Threshold {
    fn from(r: ThresholdRepr) -> Self {
        match r {
            ThresholdRepr::Word(AutoWord::Auto) => Threshold::Auto,
            ThresholdRepr::Value(v) => Threshold::Value(v),
        }
    }
}

impl From<Threshold> for ThresholdRepr {
    fn from(t: Threshold) -> Self {
        match t {
            Threshold::Auto => ThresholdRepr::Word(AutoWord::Auto),
            Threshold::Value(v) => ThresholdRepr::Value(v),
        }
    }
}

/// Where the sample is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleSpec {
    /// Fitted to the scan (see [`fit_sample`]): a z-axis cylinder or an axis-aligned
    /// box, whichever covers the sample's footprint better.
    Fit,
    FitCylinder,
    FitBox,
    /// A given cylinder, in mm.
    Cylinder(Cylinder),
    /// A given box, in mm.
    Box(SampleBox),
}

/// Every parameter of the scan-to-mesh job, with documented defaults. Read from
/// TOML with `--config` (unknown keys are refused); `tomomesh config` prints it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshJob {
    pub threshold: Threshold,
    /// None: inferred (aggregates are the minority phase of the sample).
    pub polarity: Option<Polarity>,
    /// Particles with a smaller equivalent-sphere radius become matrix. Default:
    /// three voxel edges, which removes noise specks only.
    pub sieve_radius_mm: Option<f64>,
    /// Gaussian denoising before thresholding, in voxels (default 1; 0 for none).
    pub denoise_sigma_vox: f64,
    /// 3D median filter radius in voxels, applied before the Gaussian (default 0).
    pub median_radius_vox: usize,
    /// Restore particle extent from the scan smoothed with this sigma (voxels;
    /// 0, the default, for the raw scan; raise it for noisy scans): particles are
    /// found on the denoised image, then clipped to and grown (up to 3 voxels) into
    /// the sharper mask. None: keep the denoised extent, which is smaller (smoothing
    /// shrinks curved bodies: about 2 points of aggregate fraction on the phantoms).
    pub refine_sigma_vox: Option<f64>,
    /// How the particle mask becomes particles (default: watershed, h = half a voxel).
    pub separation: Separation,
    /// Also sieve particles smaller than this volume, in mm^3 (default 0).
    pub sieve_volume_mm3: f64,
    /// Opening of every particle by a ball of this radius in mm, which cuts off thin
    /// appendages and small grains attached to large ones (default 0: none).
    pub opening_radius_mm: f64,
    /// Closing of every particle by a ball of this radius in mm, after the opening:
    /// fills notches, cracks and pits narrower than the ball, without making new
    /// contacts (default 0: none).
    pub closing_radius_mm: f64,
    /// Passes of a 3x3x3 majority vote of the label map (despeckle), which removes
    /// specks and spurs and fills pinholes; no particle is erased (default 0).
    pub despeckle_passes: usize,
    /// Leave at least this many voxels of matrix between any two particles (across
    /// faces, edges and corners); the smaller particle gives way (default 0: none).
    pub min_gap_vox: usize,
    /// The sample: fitted (default) or given.
    pub sample: SampleSpec,
    /// When fitting, find a homogeneous container wall (a tube, its floor or lid)
    /// inside the fitted shape and leave it out (default true).
    pub find_container_wall: bool,
    /// Removed from the sample's sides, in mm: a container wall the fit did not find,
    /// or a damaged skin (default 0).
    pub sample_margin_mm: f64,
    /// Correct cupping and the partial-volume rim at the sample surface by gains
    /// measured on the scan's mean profiles (see [`Flattening`]) before denoising and
    /// thresholding; the Gaussian denoising then ignores the air around the sample
    /// (default true).
    pub flatten: bool,
    /// Integer downscaling of the labels before surface extraction (default 1).
    pub downscale: usize,
    /// Integer downscaling of the grey scan (block mean) before everything else,
    /// for scans larger than the mesh needs; lengths in voxels then count coarse
    /// voxels (default 1).
    pub grey_downscale: usize,
    /// Surface extraction and smoothing.
    pub surface: SurfaceOptions,
    pub mesh: MeshOptions,
}

impl Default for MeshJob {
    fn default() -> Self {
        MeshJob {
            threshold: Threshold::Auto,
            polarity: None,
            sieve_radius_mm: None,
            denoise_sigma_vox: 1.0,
            median_radius_vox: 0,
            refine_sigma_vox: Some(0.0),
            separation: Separation::Watershed {
                h_mm: None,
                neck_ratio: 0.0,
            },
            sieve_volume_mm3: 0.0,
            opening_radius_mm: 0.0,
            closing_radius_mm: 0.0,
            min_gap_vox: 0,
            despeckle_passes: 0,
            sample: SampleSpec::Fit,
            find_container_wall: true,
            sample_margin_mm: 0.0,
            flatten: true,
            downscale: 1,
            grey_downscale: 1,
            surface: SurfaceOptions::default(),
            mesh: MeshOptions::default(),
        }
    }
}

/// Seconds spent in one stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// Per region: volume in the label image and in the mesh.
#[derive(Debug, Clone, Serialize)]
pub struct RegionVolume {
    pub id: u32,
    pub name: String,
    pub voxel_volume_mm3: f64,
    pub mesh_volume_mm3: f64,
}

/// Everything the job measured, written as the JSON summary.
#[derive(Debug, Clone, Serialize)]
pub struct MeshSummary {
    pub grid: Grid,
    #[serde(flatten)]
    pub labelling: LabellingReport,
    /// Particles that went into surface extraction (after sieving).
    pub particles_in: usize,
    /// Particles present as a region of their own in the mesh.
    pub particles_meshed: usize,
    pub downscale: usize,
    /// What extraction and smoothing did.
    pub surface_stage: SurfaceReport,
    /// The final checks of the complex that went to TetGen.
    pub surface: ComplexCheck,
    pub nodes: usize,
    pub tets: usize,
    pub boundary_faces: usize,
    pub regions: usize,
    pub quality: MeshQuality,
    pub sample_volume_mm3: f64,
    pub mesh_volume_mm3: f64,
    pub aggregate_volume_fraction: f64,
    pub region_volumes: Vec<RegionVolume>,
    pub face_tags: Vec<(u32, String)>,
    pub timings: Vec<StageTime>,
}

/// The result of the job.
pub struct MeshOutput {
    pub labels: LabelVolume,
    pub mesh: TetMesh,
    pub summary: MeshSummary,
}

struct Timer {
    times: Vec<StageTime>,
    start: Instant,
}

impl Timer {
    fn lap(&mut self, stage: &'static str) {
        let now = Instant::now();
        self.times.push(StageTime {
            stage,
            seconds: (now - self.start).as_secs_f64(),
        });
        self.start = now;
    }
}

/// Labels from a grey scan: sample fit, denoise, threshold, components, hole
/// filling, sieving, stable renumbering.
pub struct Labelling {
    pub labels: LabelVolume,
    pub report: LabellingReport,
    /// Particles as labelled, before sieving (for the sieve curve).
    pub measures_before_sieve: Vec<labelling::LabelMeasure>,
    /// The particles of `labels`, in label order.
    pub measures: Vec<labelling::LabelMeasure>,
    /// Denoised values inside the sample, where the aggregate threshold was chosen.
    pub sample_histogram: crate::imageops::Histogram,
}

/// What the labelling stages decided and changed, for the JSON reports.
#[derive(Debug, Clone, Serialize)]
pub struct LabellingReport {
    pub air_threshold: f64,
    pub aggregate_threshold: f64,
    pub polarity: Polarity,
    pub polarity_inferred: bool,
    /// The sample the labels fill.
    pub sample: SampleShape,
    /// How the sample was fitted (None: given).
    pub sample_fit: Option<SampleFit>,
    pub flattening: Flattening,
    pub particles_labelled: usize,
    pub opening: labelling::OpeningReport,
    pub closing: labelling::ClosingReport,
    pub gap: labelling::GapReport,
    pub despeckle: labelling::DespeckleReport,
    /// Fragments of particles given to a neighbour or to the matrix.
    pub islands: labelling::IslandReport,
    pub enclosed_voxels_filled: u64,
    pub sieve: SieveReport,
}

/// Rim of the sample (in voxels) where, without flattening, partial volume with the
/// air makes grey values meaningless; its voxels take the labels of their inner
/// neighbours.
const RIM_VOXELS: f64 = 2.0;
/// With flattening, the rim is where the flat-field gain is below this.
const RIM_GAIN: f64 = 0.3;
const ZONE_OUTSIDE: u8 = 0;
const ZONE_RIM: u8 = 1;
const ZONE_INNER: u8 = 2;

pub fn label_scan(scan: &Volume<f32>, job: &MeshJob) -> Result<Labelling> {
    label_cow(Cow::Borrowed(scan), job)
}

/// [`label_scan`] that takes the scan and frees it once the particle masks are
/// made, before the distance map and the watershed (the peak of the stage).
pub fn label_scan_owned(scan: Volume<f32>, job: &MeshJob) -> Result<Labelling> {
    label_cow(Cow::Owned(scan), job)
}

fn label_cow(scan: Cow<'_, Volume<f32>>, job: &MeshJob) -> Result<Labelling> {
    let grid = scan.grid;
    // Intermediate volumes are dropped as soon as they are used: peak memory matters
    // at 512^3 and beyond.
    let median =
        (job.median_radius_vox > 0).then(|| median_filter(&scan.data, job.median_radius_vox));
    let filtered = median.as_ref().unwrap_or(&scan.data);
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
    let edge_threshold = 0.5 * (air_level + mortar_level);
    let fit_kind = match job.sample {
        SampleSpec::Fit => Some(ShapeKind::Auto),
        SampleSpec::FitCylinder => Some(ShapeKind::Cylinder),
        SampleSpec::FitBox => Some(ShapeKind::Box),
        SampleSpec::Cylinder(_) | SampleSpec::Box(_) => None,
    };
    let (found, sample_fit) = match (fit_kind, job.sample) {
        (Some(kind), _) => {
            let fit = fit_sample(
                filtered,
                edge_threshold,
                &grid,
                kind,
                job.find_container_wall,
            )
            .ok_or_else(|| {
                Error::stage(
                    "sample mask",
                    "no voxel is brighter than the air threshold",
                    "check that the scan contains a sample",
                )
            })?;
            (fit.shape, Some(fit))
        }
        (None, SampleSpec::Cylinder(c)) => (SampleShape::Cylinder(c), None),
        (None, SampleSpec::Box(b)) => (SampleShape::Box(b), None),
        (None, _) => unreachable!("every fitted spec has a kind"),
    };
    let sample = (job.sample_margin_mm >= 0.0)
        .then(|| found.shrunk(job.sample_margin_mm, 0.0))
        .flatten()
        .ok_or_else(|| {
            Error::parameter(
                format!(
                    "sample margin {} mm does not fit the sample ({})",
                    job.sample_margin_mm,
                    found.describe()
                ),
                "give a margin of 0 or more and below half the sample's width",
            )
        })?;
    let flattening = if job.flatten {
        measure_flattening(filtered, &grid, &sample, air_level)
    } else {
        Flattening::none(sample, &grid)
    };
    // Flattened (and, when flattening, set to air outside), then denoised; when
    // flattening the blur averages sample voxels only.
    let prepare = |mut v: Array3<f32>, sigma: f64| {
        if job.flatten {
            apply_flattening(&mut v, &grid, &flattening);
        }
        match (sigma > 0.0, job.flatten) {
            (false, _) => v,
            (true, true) => gaussian_blur_within(v, &grid, &sample, [sigma; 3], air_level as f32),
            (true, false) => {
                blur_in_place(&mut v, [sigma; 3]);
                v
            }
        }
    };
    // The median is worked on in place; the scan itself is needed again for the
    // particles' extent.
    let smooth = prepare(
        median.unwrap_or_else(|| scan.data.clone()),
        job.denoise_sigma_vox,
    );
    // The rim: voxels whose grey value says little (the outermost, mixed with air,
    // where the flat-field gain is below 0.3; two voxels deep without flattening)
    // take the labels of their inner neighbours.
    let geometric_inner = sample.shrunk(RIM_VOXELS * grid.spacing[0], RIM_VOXELS * grid.spacing[2]);
    let Some(geometric_inner) = geometric_inner else {
        return Err(Error::stage(
            "sample mask",
            "the fitted sample is only a few voxels across",
            "check the scan and its contrast",
        ));
    };
    // One byte per voxel for where it is: outside, rim, or inside the rim.
    let zone = Zip::indexed(&smooth).par_map_collect(|(z, y, x), _| {
        let p = grid.world([z, y, x]);
        let inner = if job.flatten {
            flattening.rim_gain(p) >= RIM_GAIN
        } else {
            geometric_inner.contains(p)
        };
        match (sample.contains(p), inner) {
            (false, _) => ZONE_OUTSIDE,
            (true, false) => ZONE_RIM,
            (true, true) => ZONE_INNER,
        }
    });
    let solid = Zip::from(&smooth)
        .and(&zone)
        .par_map_collect(|&v, &z| z == ZONE_INNER && f64::from(v) > air_threshold);
    let hist = histogram(&smooth, Some(&solid), 256);
    let (aggregate_threshold, polarity, polarity_inferred) = {
        let t = match job.threshold {
            Threshold::Auto => otsu(&hist),
            Threshold::Value(v) => v,
        };
        let below = Zip::from(&smooth)
            .and(&solid)
            .fold(0u64, |n, &v, &s| n + u64::from(s && f64::from(v) < t));
        let total = solid.iter().filter(|&&s| s).count() as u64;
        match job.polarity {
            Some(p) => (t, p, false),
            None => (
                t,
                if 2 * below < total {
                    Polarity::Dark
                } else {
                    Polarity::Bright
                },
                true,
            ),
        }
    };
    let particle = aggregate_mask(&smooth, &solid, polarity, aggregate_threshold);
    drop(smooth);
    // The smoothed image decides which particles exist and where they touch; a less
    // smoothed one decides their extent (smoothing shrinks curved bodies).
    let fine = job.refine_sigma_vox.map(|sigma| {
        if sigma > 0.0 {
            aggregate_mask(
                &prepare(scan.data.clone(), sigma),
                &solid,
                polarity,
                aggregate_threshold,
            )
        } else {
            Zip::indexed(&scan.data)
                .and(&solid)
                .par_map_collect(|(z, y, x), &v, &s| {
                    let v = if job.flatten {
                        flattening.apply(v, grid.world([z, y, x]))
                    } else {
                        v
                    };
                    s && is_aggregate(v, polarity, aggregate_threshold)
                })
        }
    });
    drop(solid);
    drop(scan);
    let comps = match job.separation {
        Separation::Watershed { h_mm, neck_ratio } => {
            let distance = labelling::distance_transform(&particle, grid.spacing);
            // The distance map says which voxels are particle.
            drop(particle);
            let h =
                h_mm.unwrap_or(0.5 * grid.spacing.iter().copied().fold(f64::INFINITY, f64::min));
            labelling::watershed(&distance, h as f32, neck_ratio as f32)
        }
        Separation::Components => {
            labelling::connected_components(&particle, labelling::Connectivity::Six)
        }
    };
    let particles_labelled = comps.count as usize;
    // The component ids become the labels in place.
    let mut data = comps.ids;
    Zip::from(&mut data).and(&zone).par_for_each(|l, &z| {
        let c = *l;
        *l = match z {
            ZONE_OUTSIDE => OUTSIDE_LABEL,
            ZONE_RIM => u32::MAX, // decided from the inside
            _ if c == 0 => MATRIX_LABEL,
            _ => c + 1,
        };
    });
    if let Some(fine) = fine {
        // Clip each particle to the sharper mask, unless nothing of it would remain:
        // a particle is never lost here.
        let mut retained = vec![false; particles_labelled + 2];
        Zip::from(&data).and(&fine).for_each(|&l, &f| {
            if f && l > MATRIX_LABEL && l != u32::MAX {
                retained[l as usize] = true;
            }
        });
        Zip::from(&mut data)
            .and(&fine)
            .and(&zone)
            .for_each(|l, &f, &z| {
                let inner = z == ZONE_INNER;
                if inner && !f && *l > MATRIX_LABEL && *l != u32::MAX && retained[*l as usize] {
                    *l = MATRIX_LABEL;
                }
            });
        labelling::grow_particles(&mut data, &fine, 3);
    }
    drop(zone);
    labelling::fill_undecided(&mut data, u32::MAX);
    let despeckle = labelling::despeckle(&mut data, job.despeckle_passes);
    let opening = labelling::open_particles(&mut data, grid.spacing, job.opening_radius_mm);
    let closing = labelling::close_particles(&mut data, grid.spacing, job.closing_radius_mm);
    let gap = labelling::enforce_gap(&mut data, job.min_gap_vox);
    let islands = labelling::remove_islands(&mut data);
    let mut labels = LabelVolume::new(grid, data);
    let enclosed_voxels_filled = labelling::fill_enclosed_matrix(&mut labels);
    let measures_before_sieve = labelling::measure_labels(&labels);
    let sieve_radius = job.sieve_radius_mm.unwrap_or(3.0 * grid.spacing[0]);
    let (sieve, kept) = labelling::sieve(
        &mut labels,
        &measures_before_sieve,
        sieve_radius,
        job.sieve_volume_mm3,
    );
    let measures = labelling::renumber_by_volume(&mut labels, kept);
    Ok(Labelling {
        labels,
        report: LabellingReport {
            air_threshold,
            aggregate_threshold,
            polarity,
            polarity_inferred,
            sample,
            sample_fit,
            flattening,
            particles_labelled,
            opening,
            closing,
            gap,
            despeckle,
            islands,
            enclosed_voxels_filled,
            sieve,
        },
        measures_before_sieve,
        measures,
        sample_histogram: hist,
    })
}

/// Voxels of `solid` on the aggregate side of `threshold`.
fn aggregate_mask(
    values: &Array3<f32>,
    solid: &Array3<bool>,
    polarity: Polarity,
    threshold: f64,
) -> Array3<bool> {
    Zip::from(values)
        .and(solid)
        .par_map_collect(|&v, &s| s && is_aggregate(v, polarity, threshold))
}

fn is_aggregate(v: f32, polarity: Polarity, threshold: f64) -> bool {
    match polarity {
        Polarity::Dark => f64::from(v) < threshold,
        Polarity::Bright => f64::from(v) > threshold,
    }
}

/// From labels to a checked surface complex and a tet mesh, with the summary.
pub fn mesh_labels(
    labelling: Labelling,
    job: &MeshJob,
    mut timer_laps: Vec<StageTime>,
) -> Result<MeshOutput> {
    let mut timer = Timer {
        times: std::mem::take(&mut timer_laps),
        start: Instant::now(),
    };
    let particles_in = labelling.measures.len();
    let sample = labelling.report.sample;
    let meshed_labels = labelling::downscale_labels_within(
        &labelling.labels,
        job.downscale.max(1),
        Some(&|p| sample.contains(p)),
    );
    timer.lap("downscale");
    let (complex, surface_stage) = build_surface(
        &meshed_labels,
        Some(sample),
        &job.surface,
        &crate::repair::cgal::offending_triangles,
        Some(&crate::repair::cgal::remesh_patches),
    )?;
    timer.lap("surface (extraction, smoothing, CGAL checks)");
    // The surface stage's last step was a CGAL check that found no intersecting or
    // degenerate triangle; what is left to check is the topology.
    let surface = check_topology(&complex);
    if !surface.is_valid() {
        return Err(Error::stage(
            "surface check",
            format!(
                "the surface complex is invalid: open regions {:?}, {} degenerate, {} duplicated, {} intersecting pairs (first {:?})",
                surface.open_regions, surface.degenerate_triangles, surface.duplicated_triangles, surface.self_intersections, surface.intersecting_pairs
            ),
            "this is a bug in surface extraction; please report it with the input",
        ));
    }
    timer.lap("surface topology check");
    let edge = 3.0 * meshed_labels.grid.spacing[0];
    let mut options = job.mesh.clone();
    // Default volume bound: a regular tet with edges of 3 (downscaled) voxels.
    options.max_tet_volume = Some(
        job.mesh
            .max_tet_volume
            .unwrap_or(edge.powi(3) / (6.0 * std::f64::consts::SQRT_2)),
    );
    let mesh = mesh_complex(&complex, &options, &Tetgen)?;
    timer.lap("tetrahedralization (TetGen)");
    let quality = mesh_quality(&mesh);
    let summary = summarize(
        &labelling,
        &meshed_labels,
        &mesh,
        quality,
        surface_stage,
        surface,
        particles_in,
        job,
        timer.times,
    );
    if summary.particles_meshed != particles_in {
        return Err(Error::stage(
            "mesh",
            format!(
                "{} particles went in but {} are regions of the mesh",
                particles_in, summary.particles_meshed
            ),
            "this is a bug; please report it with the input and parameters",
        ));
    }
    Ok(MeshOutput {
        labels: labelling.labels,
        mesh,
        summary,
    })
}

#[allow(clippy::too_many_arguments)]
fn summarize(
    labelling: &Labelling,
    meshed_labels: &LabelVolume,
    mesh: &TetMesh,
    quality: MeshQuality,
    surface_stage: SurfaceReport,
    surface: ComplexCheck,
    particles_in: usize,
    job: &MeshJob,
    timings: Vec<StageTime>,
) -> MeshSummary {
    let max_id = mesh.tet_region.iter().copied().max().unwrap_or(0) as usize;
    let mut mesh_volume = vec![0.0f64; max_id + 1];
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        mesh_volume[r as usize] += mesh.tet_volume(t);
    }
    let vv = meshed_labels.grid.voxel_volume();
    let mut voxel_count =
        vec![0u64; max_id.max(meshed_labels.data.iter().copied().max().unwrap_or(0) as usize) + 1];
    meshed_labels
        .data
        .iter()
        .for_each(|&l| voxel_count[l as usize] += 1);
    let region_volumes: Vec<RegionVolume> = mesh
        .tags
        .regions
        .iter()
        .map(|(id, name)| RegionVolume {
            id: *id,
            name: name.clone(),
            voxel_volume_mm3: voxel_count[*id as usize] as f64 * vv,
            mesh_volume_mm3: mesh_volume.get(*id as usize).copied().unwrap_or(0.0),
        })
        .collect();
    let particles_meshed = region_volumes
        .iter()
        .filter(|r| r.id > MATRIX_LABEL && r.mesh_volume_mm3 > 0.0)
        .count();
    let mesh_volume_total: f64 = mesh_volume.iter().sum();
    let particle_volume: f64 = region_volumes
        .iter()
        .filter(|r| r.id > MATRIX_LABEL)
        .map(|r| r.mesh_volume_mm3)
        .sum();
    MeshSummary {
        grid: labelling.labels.grid,
        labelling: labelling.report.clone(),
        particles_in,
        particles_meshed,
        downscale: job.downscale.max(1),
        surface_stage,
        surface,
        nodes: mesh.points.len(),
        tets: mesh.tets.len(),
        boundary_faces: mesh.faces.len(),
        regions: region_volumes.len(),
        quality,
        sample_volume_mm3: labelling.report.sample.volume(),
        mesh_volume_mm3: mesh_volume_total,
        aggregate_volume_fraction: particle_volume / mesh_volume_total.max(f64::MIN_POSITIVE),
        region_volumes,
        face_tags: mesh.tags.faces.clone(),
        timings,
    }
}

/// The whole job on a grey scan.
pub fn run_mesh_job(scan: &Volume<f32>, job: &MeshJob) -> Result<MeshOutput> {
    run_mesh_cow(Cow::Borrowed(scan), job)
}

/// [`run_mesh_job`] that takes the scan, to free it within the labelling stage.
pub fn run_mesh_job_owned(scan: Volume<f32>, job: &MeshJob) -> Result<MeshOutput> {
    run_mesh_cow(Cow::Owned(scan), job)
}

fn run_mesh_cow(scan: Cow<'_, Volume<f32>>, job: &MeshJob) -> Result<MeshOutput> {
    let start = Instant::now();
    let scan = if job.grey_downscale > 1 {
        Cow::Owned(crate::imageops::downscale_mean(&scan, job.grey_downscale))
    } else {
        scan
    };
    let labelling = label_cow(scan, job)?;
    let laps = vec![StageTime {
        stage: "imaging and labelling",
        seconds: start.elapsed().as_secs_f64(),
    }];
    mesh_labels(labelling, job, laps)
}
