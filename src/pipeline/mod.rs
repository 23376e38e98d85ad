//! The front door of the library: a job's configuration ([`JobConfig`], one table
//! per stage), the order of stages ([`Job`]), their timings and the reports. The
//! command line, the benches, the tests and the C API all run stages through here.
//!
//! ```text
//! Volume<f32> --imageops::segment--> PhaseMasks --labelling::label--> LabelVolume
//!   --surface::build--> SurfaceComplex --mesh::mesh--> TetMesh --export::write--> files
//! ```

mod files;
mod summary;

use std::borrow::Cow;
use std::path::PathBuf;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::export::ExportOptions;
use crate::imageops::{ImagingOptions, ImagingReport, Segmented};
use crate::labelling::{LabelOptions, LabelReport};
use crate::mesh::{tetgen::Tetgen, MeshOptions};
use crate::model::{LabelVolume, SampleShape, SurfaceComplex, TetMesh, Volume};
use crate::repair::cgal::Cgal;
use crate::shared::histogram::Histogram;
use crate::shared::measures::LabelMeasure;
use crate::surface::{SurfaceOptions, SurfaceReport};

pub use files::{
    describe_scan, run_demo, write_phantom, DemoRun, LabelRun, MeshRun, ScanInfo, ScanSource,
    SurfaceRun, SurfaceSample,
};
pub use summary::{MeshSummary, RegionVolume, StageTime, VolumeErrors};

/// Every parameter of a job, one table per stage, with documented defaults. Read
/// from TOML (unknown keys are refused); `tomomesh config` prints it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobConfig {
    /// Integer downscaling of the grey scan (block mean) before imaging, when
    /// meshing a scan finer than the mesh needs; lengths in voxels then count
    /// coarse voxels (default 1).
    pub grey_downscale: usize,
    /// Integer downscaling of the labels (majority vote, no particle lost) before
    /// surface extraction, when meshing (default 1).
    pub downscale: usize,
    pub imaging: ImagingOptions,
    pub labelling: LabelOptions,
    pub surface: SurfaceOptions,
    pub mesh: MeshOptions,
    pub export: ExportOptions,
}

impl Default for JobConfig {
    fn default() -> Self {
        JobConfig {
            grey_downscale: 1,
            downscale: 1,
            imaging: ImagingOptions::default(),
            labelling: LabelOptions::default(),
            surface: SurfaceOptions::default(),
            mesh: MeshOptions::default(),
            export: ExportOptions::default(),
        }
    }
}

impl JobConfig {
    /// Reads a TOML job file.
    pub fn from_file(path: &std::path::Path) -> Result<JobConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            Error::input(
                path,
                format!("cannot read the job file: {e}"),
                "check the path",
            )
        })?;
        toml::from_str(&text).map_err(|e| {
            Error::input(
                path,
                format!("invalid job file: {}", e.to_string().trim()),
                "run `tomomesh config` for every key with its default",
            )
        })
    }

    /// The configuration as TOML, every key with its value.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("the job configuration serialises")
    }

    fn validate(&self) -> Result<()> {
        if self.downscale == 0 || self.grey_downscale == 0 {
            return Err(Error::parameter(
                "a downscaling factor of 0 is not a factor",
                "give `downscale` / `grey_downscale` 1 (none), 2, 3...",
            ));
        }
        Ok(())
    }
}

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
    /// Particles as labelled, before sieving (for the sieve curve).
    pub measures_before_sieve: Vec<LabelMeasure>,
    /// The particles of `labels`, in label order.
    pub measures: Vec<LabelMeasure>,
    /// Denoised values inside the sample, where the aggregate threshold was chosen.
    pub sample_histogram: Histogram,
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
#[derive(Debug, Clone)]
pub struct Job {
    config: JobConfig,
}

impl Job {
    /// A job with `config`, checked for values no stage can work with.
    pub fn new(config: JobConfig) -> Result<Job> {
        config.validate()?;
        Ok(Job { config })
    }

    pub fn config(&self) -> &JobConfig {
        &self.config
    }

    /// Imaging and labelling of a grey scan (no grey downscaling).
    pub fn label(&self, scan: &Volume<f32>) -> Result<Labelled> {
        self.label_cow(Cow::Borrowed(scan))
    }

    /// [`Job::label`] that takes the scan and frees it once the phase masks are
    /// made, before the distance map and the watershed (the peak of the stage).
    pub fn label_owned(&self, scan: Volume<f32>) -> Result<Labelled> {
        self.label_cow(Cow::Owned(scan))
    }

    /// The imaging stage alone: sample, thresholds and phase masks of a grey scan.
    pub fn segment(&self, scan: &Volume<f32>) -> Result<Segmented> {
        crate::imageops::segment(Cow::Borrowed(scan), &self.config.imaging)
    }

    fn label_cow(&self, scan: Cow<'_, Volume<f32>>) -> Result<Labelled> {
        let segmented = crate::imageops::segment(scan, &self.config.imaging)?;
        let labels = crate::labelling::label(segmented.masks, &self.config.labelling)?;
        Ok(Labelled {
            labels: labels.labels,
            report: LabellingReport {
                imaging: segmented.report,
                labels: labels.report,
            },
            measures_before_sieve: labels.measures_before_sieve,
            measures: labels.measures,
            sample_histogram: segmented.sample_histogram,
        })
    }

    /// The surface stage on a label volume, its outer faces on `sample` when given,
    /// with CGAL's checks and remeshing.
    pub fn surface(
        &self,
        labels: &LabelVolume,
        sample: Option<SampleShape>,
    ) -> Result<(SurfaceComplex, SurfaceReport)> {
        crate::surface::build(labels, sample, &self.config.surface, &Cgal)
    }

    /// The whole job on a grey scan.
    pub fn run(&self, scan: &Volume<f32>) -> Result<MeshOutput> {
        self.run_cow(Cow::Borrowed(scan))
    }

    /// [`Job::run`] that takes the scan, to free it within the labelling.
    pub fn run_owned(&self, scan: Volume<f32>) -> Result<MeshOutput> {
        self.run_cow(Cow::Owned(scan))
    }

    fn run_cow(&self, scan: Cow<'_, Volume<f32>>) -> Result<MeshOutput> {
        let start = Instant::now();
        let factor = self.config.grey_downscale;
        let scan = if factor > 1 {
            Cow::Owned(crate::imageops::downscale_mean(&scan, factor))
        } else {
            scan
        };
        let labelled = self.label_cow(scan)?;
        let laps = vec![StageTime {
            stage: "imaging and labelling".into(),
            seconds: start.elapsed().as_secs_f64(),
        }];
        self.mesh_labelled(labelled, laps)
    }

    /// From labels to a checked surface complex and a tet mesh, with the summary;
    /// `laps` are the timings of what came before.
    pub fn mesh_labelled(&self, labelled: Labelled, laps: Vec<StageTime>) -> Result<MeshOutput> {
        let config = &self.config;
        let mut timer = Timer {
            times: laps,
            start: Instant::now(),
        };
        let particles_in = labelled.measures.len();
        let sample = labelled.report.imaging.sample;
        let meshed_labels = crate::labelling::downscale_labels_within(
            &labelled.labels,
            config.downscale,
            Some(&|p| sample.contains(p)),
        );
        timer.lap("downscale");
        let (complex, surface_stage) = self.surface(&meshed_labels, Some(sample))?;
        timer.lap("surface (extraction, smoothing, CGAL checks)");
        // The surface stage's last step was a CGAL check that found no intersecting or
        // degenerate triangle; what is left to check is the topology.
        let surface = crate::repair::check_topology(&complex);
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
        timer.lap("surface topology check");
        let crate::mesh::Meshed {
            mut mesh,
            pocket_tets_relabelled,
        } = self.tetrahedralize(&complex)?;
        timer.lap("tetrahedralization (TetGen)");
        let improvement = crate::mesh::improve(&mut mesh, &config.mesh.improve);
        timer.lap("sliver removal");
        let summary = summary::summarize(
            &labelled,
            &meshed_labels,
            &mesh,
            summary::MeshStages {
                surface_stage,
                surface,
                pocket_tets_relabelled,
                improvement,
            },
            config.downscale,
            timer.times,
        );
        if summary.particles_meshed != particles_in {
            return Err(Error::internal(format!(
                "{} particles went in but {} are regions of the mesh",
                particles_in, summary.particles_meshed
            )));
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

struct Timer {
    times: Vec<StageTime>,
    start: Instant,
}

impl Timer {
    fn lap(&mut self, stage: &'static str) {
        let now = Instant::now();
        self.times.push(StageTime {
            stage: stage.into(),
            seconds: (now - self.start).as_secs_f64(),
        });
        self.start = now;
    }
}
