//! The front door of the library: a job's configuration ([`JobConfig`], one table
//! per stage), the order of stages ([`Job`]), their timings and the reports. The
//! command line, the benches, the tests and the C API all run stages through here.
//!
//! ```text
//! Volume<f32> --imageops::segment--> PhaseMasks --labelling::label--> LabelVolume
//!   --surface::build--> SurfaceComplex --mesh::mesh--> TetMesh --export::write--> files
//! ```

mod batch;
mod config;
mod files;
mod jobfile;
mod report;
mod summary;

use std::borrow::Cow;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::imageops::{ImagingReport, Segmented};
use crate::labelling::{LabelReport, Measures, PoreMode};
use crate::mesh::tetgen::Tetgen;
use crate::model::{LabelVolume, SampleShape, SurfaceComplex, TetMesh, Volume};
use crate::shared::histogram::Histogram;
use crate::surface::cgal::Cgal;
use crate::surface::SurfaceReport;

pub use batch::{gather, RunEvent, RunSummary, ScanOutcome};
pub use config::{JobConfig, PRESETS};
pub use files::{
    compare_files, describe_scan, run_demo, write_phantom, DemoRun, LabelRun, MeshRun, ScanInfo,
    ScanSource, SurfaceRun,
};
pub use jobfile::{InputSpec, JobFile, JobScan, OutputSpec, RawInput};
pub use report::report_file;
pub use summary::{
    ItzSummary, MeshSummary, PoreSummary, ReadTime, RegionVolume, StageTime, VolumeErrors,
};

/// What imaging and labelling decided and changed, for the JSON reports.
#[derive(Debug, Clone, Serialize)]
pub struct LabellingReport {
    #[serde(flatten)]
    pub imaging: ImagingReport,
    #[serde(flatten)]
    pub labels: LabelReport,
}

/// Labels from a grey scan, with what it took to make them.
pub struct Labelled {
    pub labels: LabelVolume,
    pub report: LabellingReport,
    pub measures: Measures,
    /// Denoised values inside the sample, where the aggregate threshold was chosen.
    pub sample_histogram: Histogram,
    /// The grey scan's mid-slices, for the report (a run that writes one).
    pub grey_slices: Option<crate::report::GreySlices>,
}

impl Labelled {
    /// The first pore label, when pores are labelled apart and there is one.
    pub fn first_pore_label(&self) -> Option<u32> {
        self.measures.pores.first().map(|m| m.label)
    }
}

/// The result of a whole job.
pub struct MeshOutput {
    /// The labels at the scan's resolution (before `downscale`).
    pub labels: LabelVolume,
    pub mesh: TetMesh,
    pub summary: MeshSummary,
}

/// A job: its configuration and the order of its stages. Every run takes its data
/// in memory or from files and returns plain `model` data with its report: the
/// whole chain ([`Job::run`], [`Job::mesh_file`]), from labels on
/// ([`Job::mesh_labelled`]), or one stage ([`Job::segment`], [`Job::label`],
/// [`Job::surface`], [`Job::tetrahedralize`], [`Job::export`], and on files
/// [`Job::label_file`], [`Job::surface_file`]).
///
/// ```no_run
/// use tomomesh::pipeline::{Job, JobConfig};
/// # fn scan() -> tomomesh::model::Volume<f32> { unimplemented!() }
/// let mut config = JobConfig::default();
/// config.labelling.sieve_radius_mm = Some(1.5);
/// let job = Job::new(config)?;
/// let out = job.run(&scan())?;
/// println!("{} tets in {} regions", out.mesh.tets.len(), out.summary.regions);
/// # Ok::<(), tomomesh::Error>(())
/// ```
#[derive(Clone)]
pub struct Job {
    config: JobConfig,
    progress: Option<Arc<dyn Progress>>,
}

impl std::fmt::Debug for Job {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Job")
            .field("config", &self.config)
            .field("progress", &self.progress.is_some())
            .finish()
    }
}

/// Told as each stage of a job ends: the stage's name and the fraction of the job
/// done, estimated from typical stage times (imaging and labelling 10 %, surface 30 %,
/// TetGen 45 %, sliver removal 14 %). Returning false cancels the job before the next
/// stage starts: the run returns [`Error::Cancelled`]. Called on the thread that runs
/// the job.
pub trait Progress: Send + Sync {
    fn stage_done(&self, stage: &str, fraction: f64) -> bool;

    /// Asked about every 0.2 s while TetGen's process works on `stage`, with the
    /// fraction done before it: false stops it at once (the process is killed) and
    /// the run returns [`Error::Cancelled`].
    fn running(&self, _stage: &str, _fraction: f64) -> bool {
        true
    }
}

/// The fraction of a whole job done when each stage ends (see [`Progress`]).
fn job_fraction(stage: &str) -> f64 {
    match stage {
        STAGE_LABELLING => 0.10,
        STAGE_DOWNSCALE => 0.11,
        STAGE_SURFACE => 0.40,
        STAGE_TOPOLOGY => 0.41,
        STAGE_TETGEN => 0.86,
        _ => 1.0,
    }
}

/// The stages of a mesh job in order, as [`Progress`] names them (the export, on
/// files, comes last and is not told).
pub const MESH_STAGES: [&str; 6] = [
    STAGE_LABELLING,
    STAGE_DOWNSCALE,
    STAGE_SURFACE,
    STAGE_TOPOLOGY,
    STAGE_TETGEN,
    STAGE_SLIVERS,
];

/// Memory the imaging and labelling take beyond the f32 scan, per voxel: their
/// peak is 25 B per voxel with the scan (measured at 200^3 and 300^3).
const IMAGING_BYTES_PER_VOXEL: u64 = 21;
/// TetGen's process per surface triangle, on the low side: the whole run's peak
/// was 4.3 kB per triangle at 200^3 (732 MB; 171 k triangles, 622 k tets), of
/// which a third is taken, so that what surely does not fit is refused, not what
/// might.
const TETGEN_BYTES_PER_TRIANGLE: u64 = 1500;
/// The surface stage's peak per voxel face between labels, on the low side:
/// 640 B on the real neutron scan (327 k faces, 209 MB), 540 B on a 160^3 phantom
/// (461 k faces, 250 MB), beyond what the labels take.
const SURFACE_BYTES_PER_FACE: u64 = 500;

const STAGE_LABELLING: &str = "imaging and labelling";
const STAGE_DOWNSCALE: &str = "downscale";
const STAGE_SURFACE: &str = "surface (extraction, smoothing, CGAL checks)";
const STAGE_TOPOLOGY: &str = "surface topology check";
const STAGE_TETGEN: &str = crate::mesh::tetgen::STAGE;
const STAGE_SLIVERS: &str = "sliver removal";

impl Job {
    /// A job with `config`, checked for values no stage can work with.
    pub fn new(config: JobConfig) -> Result<Job> {
        config.validate()?;
        Ok(Job {
            config,
            progress: None,
        })
    }

    /// The same job, telling `progress` as each stage ends (and letting it cancel).
    pub fn with_progress(mut self, progress: Arc<dyn Progress>) -> Job {
        self.progress = Some(progress);
        self
    }

    /// Tells the progress sink that `stage` ended; Err when it cancels the job.
    fn stage_done(&self, stage: &str) -> Result<()> {
        match &self.progress {
            Some(p) if !p.stage_done(stage, job_fraction(stage)) => Err(Error::Cancelled {
                after: stage.to_string(),
            }),
            _ => Ok(()),
        }
    }

    pub fn config(&self) -> &JobConfig {
        &self.config
    }

    /// Imaging and labelling of a grey scan (no grey downscaling).
    pub fn label(&self, scan: &Volume<f32>) -> Result<Labelled> {
        self.config.check_for_scan(&scan.grid, false)?;
        self.label_cow(Cow::Borrowed(scan), false)
    }

    /// [`Job::label`] that takes the scan and frees it once the phase masks are
    /// made, before the distance map and the watershed (the peak of the stage).
    pub fn label_owned(&self, scan: Volume<f32>) -> Result<Labelled> {
        self.config.check_for_scan(&scan.grid, false)?;
        self.label_cow(Cow::Owned(scan), false)
    }

    /// The imaging stage alone: sample, thresholds and phase masks of a grey scan.
    pub fn segment(&self, scan: &Volume<f32>) -> Result<Segmented> {
        crate::imageops::segment(
            Cow::Borrowed(scan),
            &self.config.imaging,
            self.pores_apart(),
            self.smallest_particle_vox(&scan.grid),
        )
    }

    /// The sieve radius in voxels of `grid` (the labelling's default: 3 voxels): the
    /// smallest particle the job keeps, which bounds the imaging's smoothing.
    fn smallest_particle_vox(&self, grid: &crate::model::Grid) -> Option<f64> {
        Some(self.config.labelling.sieve_radius_on(grid) / grid.spacing[0])
    }

    /// Pores are a phase of their own, not matrix.
    fn pores_apart(&self) -> bool {
        self.config.labelling.pores != PoreMode::Matrix
    }

    /// Imaging and labelling; with `figures`, the grey mid-slices the report draws
    /// are kept.
    fn label_cow(&self, scan: Cow<'_, Volume<f32>>, figures: bool) -> Result<Labelled> {
        let voxels = scan.grid.len() as u64;
        crate::shared::memory::check_fits(
            STAGE_LABELLING,
            voxels.saturating_mul(IMAGING_BYTES_PER_VOXEL),
            &format!("the imaging and labelling of {voxels} voxels"),
            "downscale the grey scan by 2 (`grey_downscale`: an eighth of the memory), crop it, \
             or use a machine with more memory",
        )?;
        let smallest = self.smallest_particle_vox(&scan.grid);
        let grey_slices = figures.then(|| crate::report::GreySlices::of(&scan));
        let segmented =
            crate::imageops::segment(scan, &self.config.imaging, self.pores_apart(), smallest)?;
        let labels = crate::labelling::label(segmented.masks, &self.config.labelling)?;
        Ok(Labelled {
            labels: labels.labels,
            report: LabellingReport {
                imaging: segmented.report,
                labels: labels.report,
            },
            measures: labels.measures,
            sample_histogram: segmented.sample_histogram,
            grey_slices,
        })
    }

    /// The surface stage on a label volume, its outer faces on `sample` when given,
    /// with CGAL's checks and remeshing.
    pub fn surface(
        &self,
        labels: &LabelVolume,
        sample: Option<SampleShape>,
    ) -> Result<(SurfaceComplex, SurfaceReport)> {
        let faces = crate::shared::measures::interface_faces(&labels.data);
        crate::shared::memory::check_fits(
            STAGE_SURFACE,
            faces.saturating_mul(SURFACE_BYTES_PER_FACE),
            &format!("the surfaces of {faces} voxel faces between labels"),
            crate::shared::memory::MESHING_MEMORY_FIX,
        )?;
        // Job::new validated the options.
        crate::surface::build_validated(labels, sample, &self.config.surface, &Cgal)
    }

    /// The whole job on a grey scan.
    pub fn run(&self, scan: &Volume<f32>) -> Result<MeshOutput> {
        self.run_cow(Cow::Borrowed(scan), false)
    }

    /// [`Job::run`] that takes the scan, to free it within the labelling.
    pub fn run_owned(&self, scan: Volume<f32>) -> Result<MeshOutput> {
        self.run_cow(Cow::Owned(scan), false)
    }

    /// The whole job; with `figures`, the summary keeps what the HTML report draws
    /// (only a run that writes the report needs them).
    pub(super) fn run_cow(&self, scan: Cow<'_, Volume<f32>>, figures: bool) -> Result<MeshOutput> {
        self.config.check_for_scan(&scan.grid, true)?;
        let start = Instant::now();
        let factor = self.config.grey_downscale;
        let scan = if factor > 1 {
            Cow::Owned(crate::imageops::downscale_mean(&scan, factor))
        } else {
            scan
        };
        let labelled = self.label_cow(scan, figures)?;
        let laps = vec![StageTime::ended(
            STAGE_LABELLING,
            start.elapsed().as_secs_f64(),
        )];
        self.stage_done(STAGE_LABELLING)?;
        self.mesh_labelled_with(labelled, laps, figures)
    }

    /// From labels to a checked surface complex and a tet mesh, with the summary;
    /// `laps` are the timings of what came before.
    pub fn mesh_labelled(&self, labelled: Labelled, laps: Vec<StageTime>) -> Result<MeshOutput> {
        self.mesh_labelled_with(labelled, laps, false)
    }

    /// [`Job::mesh_labelled`]; with `figures`, the summary keeps the report's.
    fn mesh_labelled_with(
        &self,
        labelled: Labelled,
        laps: Vec<StageTime>,
        figures: bool,
    ) -> Result<MeshOutput> {
        let config = &self.config;
        let mut timer = Timer {
            job: self,
            times: laps,
            start: Instant::now(),
        };
        let particles_in = labelled.measures.particles.len();
        let sample = labelled.report.imaging.sample;
        let mut meshed_labels = crate::labelling::downscale_labels_within(
            &labelled.labels,
            config.downscale,
            Some(&|p| sample.contains(p)),
        );
        timer.lap(STAGE_DOWNSCALE)?;
        // Resolved here, in the surface stage's time, rather than inside it so that
        // the summary's voxel volumes are those of the labels meshed.
        let contacts = crate::surface::resolve_contacts(&mut meshed_labels);
        let (mut complex, mut surface_stage) = self.surface(&meshed_labels, Some(sample))?;
        surface_stage.contacts = contacts;
        complex.first_pore_label = labelled.first_pore_label();
        let mut itz = None;
        if let Some(thickness) = config.surface.itz_thickness_mm {
            let (with_itz, report) =
                crate::surface::add_itz(complex, thickness, Some(sample), &Cgal)?;
            complex = with_itz;
            itz = Some(report);
        }
        timer.lap(STAGE_SURFACE)?;
        // The surface stage's last step was a CGAL check that found no intersecting or
        // degenerate triangle; what is left to check is the topology.
        let surface = crate::surface::check_topology(&complex);
        if !surface.is_valid() {
            return Err(Error::internal(format!(
                "the surface complex is invalid: open regions {:?}, {} degenerate, {} duplicated, {} intersecting pairs (first {:?})",
                surface.open_regions,
                surface.degenerate_triangles,
                surface.duplicated_triangles,
                surface.self_intersections,
                surface.intersecting_pairs
            )));
        }
        timer.lap(STAGE_TOPOLOGY)?;
        let triangles = complex.triangles.len() as u64;
        crate::shared::memory::check_fits(
            STAGE_TETGEN,
            triangles.saturating_mul(TETGEN_BYTES_PER_TRIANGLE),
            &format!("meshing a surface of {triangles} triangles"),
            crate::shared::memory::MESHING_MEMORY_FIX,
        )?;
        let crate::mesh::Meshed {
            mut mesh,
            pocket_tets_relabelled,
        } = match &self.progress {
            Some(progress) => {
                let progress = Arc::clone(progress);
                let keep_going =
                    move || progress.running(STAGE_TETGEN, job_fraction(STAGE_TOPOLOGY));
                crate::shared::isolate::with_cancel_check(keep_going, || {
                    self.tetrahedralize(&complex)
                })?
            }
            None => self.tetrahedralize(&complex)?,
        };
        timer.lap(STAGE_TETGEN)?;
        // The improvement slides outer vertices on the sample surface.
        mesh.sample = Some(sample);
        let improvement = crate::mesh::improve(&mut mesh, &config.mesh.improve);
        let pore_holes = (config.labelling.pores == PoreMode::Void)
            .then(|| crate::mesh::remove_pores(&mut mesh));
        crate::mesh::check_closed(&mesh)?;
        timer.lap(STAGE_SLIVERS)?;
        let mut summary = summary::summarize(
            &labelled,
            &meshed_labels,
            &mesh,
            summary::MeshStages {
                surface_stage,
                surface,
                pocket_tets_relabelled,
                improvement,
                pore_holes,
                itz,
            },
            config.downscale,
            timer.times,
        );
        summary.parameters = config.to_toml();
        if figures {
            report::add_figures(&mut summary, &labelled, &mesh)?;
        }
        if summary.particles_meshed != particles_in {
            return Err(Error::internal(format!(
                "{} particles went in but {} are regions of the mesh",
                particles_in, summary.particles_meshed
            )));
        }
        if let Some(pores) = &summary.pores {
            if pores.meshed != pores.labelled {
                return Err(Error::internal(format!(
                    "{} pores went in but {} are in the mesh",
                    pores.labelled, pores.meshed
                )));
            }
        }
        Ok(MeshOutput {
            labels: labelled.labels,
            mesh,
            summary,
        })
    }

    /// The mesh stage alone (TetGen) on a surface complex.
    pub fn tetrahedralize(&self, complex: &SurfaceComplex) -> Result<crate::mesh::Meshed> {
        crate::mesh::mesh(complex, &self.config.mesh, &Tetgen)
    }

    /// The export stage alone: `mesh` in every format of `export.formats`.
    pub fn export(&self, mesh: &TetMesh, output: &std::path::Path) -> Result<Vec<PathBuf>> {
        crate::export::write(mesh, &self.config.export, output)
    }
}

struct Timer<'a> {
    job: &'a Job,
    times: Vec<StageTime>,
    start: Instant,
}

impl Timer<'_> {
    /// Records the time of `stage`, which just ended, and tells the job's progress.
    fn lap(&mut self, stage: &'static str) -> Result<()> {
        let now = Instant::now();
        self.times
            .push(StageTime::ended(stage, (now - self.start).as_secs_f64()));
        self.start = now;
        self.job.stage_done(stage)
    }
}
