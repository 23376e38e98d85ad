//! Jobs on files: read the input, run the stages, write every output (each through
//! a temporary name) and return what the command line prints.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::{Job, Labelled, LabellingReport, MeshSummary, StageTime};
use crate::error::{Error, Result};
use crate::imageops::{SampleSpec, ShapeKind};
use crate::io::{read_volume, ReadOptions, Scan};
use crate::model::{AnyVolume, Grid, SampleShape, Volume};
use crate::phantom::Phantom;
use crate::shared::atomic::check_writable;
use crate::shared::histogram::{histogram, Histogram};
use crate::shared::write_atomic;
use crate::surface::{ComplexCheck, SurfaceOptions, SurfaceReport};

/// A volume on disk and how to read it.
#[derive(Debug, Clone, Default)]
pub struct ScanSource {
    pub path: PathBuf,
    pub read: ReadOptions,
    /// Voxel edge in mm; wins over the file's metadata (required without it).
    pub voxel_size: Option<f64>,
}

impl ScanSource {
    pub fn new(path: impl Into<PathBuf>) -> Self {
        ScanSource {
            path: path.into(),
            ..ScanSource::default()
        }
    }

    fn read(&self) -> Result<(Scan, Grid)> {
        let scan = read_volume(&self.path, &self.read)?;
        let grid = scan.grid(self.voxel_size)?;
        Ok((scan, grid))
    }

    /// The grey scan as f32 on its grid; NaN or infinite samples are refused (a
    /// mask written as NaN, a broken reconstruction), as no grey level they stand for
    /// can be guessed.
    fn grey(&self) -> Result<Volume<f32>> {
        let (scan, grid) = self.read()?;
        let data = scan.data.into_f32();
        let mut bad = data.indexed_iter().filter(|(_, v)| !v.is_finite());
        if let Some(((z, y, x), v)) = bad.next() {
            return Err(Error::input(
                &self.path,
                format!(
                    "{} samples are not finite numbers, the first {v} at z {z}, y {y}, x {x}",
                    1 + bad.count()
                ),
                "replace NaN and infinite samples by a grey value before meshing, e.g. the \
                 air's: numpy.nan_to_num(v, nan=a, posinf=a, neginf=a)",
            ));
        }
        Ok(Volume::new(grid, data))
    }
}

/// What a mesh job on files wrote.
pub struct MeshRun {
    pub summary: MeshSummary,
    /// The mesh files, then the JSON summary.
    pub written: Vec<PathBuf>,
    pub seconds: f64,
}

/// What a labelling job on files wrote.
pub struct LabelRun {
    pub report: LabellingReport,
    pub particles: usize,
    pub aggregate_volume_fraction: f64,
    /// Pores labelled apart (0 when pores are matrix).
    pub pores: usize,
    pub seconds: f64,
    pub written: Vec<PathBuf>,
}

/// What a surface job on files wrote.
pub struct SurfaceRun {
    pub report: SurfaceReport,
    pub check: ComplexCheck,
    pub options: SurfaceOptions,
    pub seconds: f64,
    pub written: Vec<PathBuf>,
    /// Per-particle STL files, when asked for.
    pub stls: Vec<PathBuf>,
}

/// The sample `spec` gives, fitted to the labelled voxels (labels other than 0)
/// when it is to be fitted; None when no voxel is labelled.
fn sample_of_labels(spec: SampleSpec, labels: &Volume<u32>) -> Option<SampleShape> {
    if let Some(given) = spec.given() {
        return Some(given);
    }
    let in_sample = labels.data.mapv(|l| l != 0);
    let grid = &labels.grid;
    match spec.fit_kind()? {
        ShapeKind::Cylinder => {
            crate::imageops::fit_cylinder(&in_sample, grid).map(SampleShape::Cylinder)
        }
        ShapeKind::Box => crate::imageops::bounding_box(&in_sample, grid).map(SampleShape::Box),
        ShapeKind::Auto => {
            let inside = in_sample.mapv(f32::from);
            crate::imageops::fit_sample(&inside, 0.5, grid, ShapeKind::Auto, false).map(|f| f.shape)
        }
    }
}

/// The bytes of a file, or of the files in a folder (a stack of slices).
fn file_bytes(path: &Path) -> u64 {
    if path.is_dir() {
        std::fs::read_dir(path).map_or(0, |entries| {
            entries
                .filter_map(|e| e.ok()?.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
    } else {
        std::fs::metadata(path).map_or(0, |m| m.len())
    }
}

/// `base` with its extension replaced by `suffix` (which may carry one).
fn sibling(base: &Path, suffix: &str) -> PathBuf {
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    base.with_file_name(format!("{stem}{suffix}"))
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let json = serde_json::to_vec_pretty(value)
        .map_err(|e| Error::internal(format!("the report does not serialise: {e}")))?;
    write_atomic(path, |w| std::io::Write::write_all(w, &json))
}

impl Job {
    /// The whole job on a scan file, in memory: nothing is written.
    pub fn mesh_scan(&self, scan: &ScanSource) -> Result<super::MeshOutput> {
        self.mesh_scan_with(scan, false)
    }

    /// [`Job::mesh_scan`]; with `figures`, the summary keeps the report's.
    fn mesh_scan_with(&self, scan: &ScanSource, figures: bool) -> Result<super::MeshOutput> {
        let start = Instant::now();
        let volume = scan.grey()?;
        let seconds = start.elapsed().as_secs_f64();
        let megabytes = file_bytes(&scan.path) as f64 / 1e6;
        // The scan is handed over: the labelling frees it before its peak.
        let mut out = self.run_cow(std::borrow::Cow::Owned(volume), figures)?;
        out.summary.read = Some(super::summary::ReadTime {
            megabytes,
            seconds,
            megabytes_per_second: megabytes / seconds.max(1e-9),
        });
        Ok(out)
    }

    /// The whole job on a scan file: writes the mesh in every format of
    /// `export.formats` (the Gmsh file at `output`), `output` with `.json`, the
    /// summary, and with `export.report` the HTML report, `output` with `.html`.
    pub fn mesh_file(&self, scan: &ScanSource, output: &Path) -> Result<MeshRun> {
        self.mesh_file_reported(scan, output, &output.with_extension("html"))
    }

    /// [`Job::mesh_file`] with the HTML report at `report`.
    pub fn mesh_file_reported(
        &self,
        scan: &ScanSource,
        output: &Path,
        report: &Path,
    ) -> Result<MeshRun> {
        check_writable(output)?;
        if self.config.export.report {
            check_writable(report)?;
        }
        let start = Instant::now();
        let out = self.mesh_scan_with(scan, self.config.export.report)?;
        let mut summary = out.summary;
        summary.scan = Some(scan.path.clone());
        let write_start = Instant::now();
        let mut written = self.export(&out.mesh, output)?;
        let names: Vec<&str> = self
            .config
            .export
            .formats
            .iter()
            .map(|f| f.name())
            .collect();
        summary.timings.push(StageTime::ended(
            format!("export ({})", names.join(", ")),
            write_start.elapsed().as_secs_f64(),
        ));
        // One serialisation for the summary's file and the page drawn from it.
        let value = serde_json::to_value(&summary)
            .map_err(|e| Error::internal(format!("the report does not serialise: {e}")))?;
        let json = output.with_extension("json");
        write_json(&json, &value)?;
        written.push(json);
        if self.config.export.report {
            super::report::write_report(report, &value)?;
            written.push(report.to_path_buf());
        }
        Ok(MeshRun {
            summary,
            written,
            seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// Imaging and labelling of a scan file: writes the label volume at `output`
    /// (u16, or u32 beyond 65535 labels, on the scan's grid) and beside it `.csv`
    /// (measures), `.json` (the report), `_sieve.csv/.svg` and `_histogram.csv/.svg`.
    pub fn label_file(&self, scan: &ScanSource, output: &Path) -> Result<LabelRun> {
        check_writable(output)?;
        let volume = scan.grey()?;
        let grid = volume.grid;
        let start = Instant::now();
        let l: Labelled = self.label_owned(volume)?;
        let seconds = start.elapsed().as_secs_f64();
        let max = l.labels.data.iter().copied().max().unwrap_or(0);
        if max <= u32::from(u16::MAX) {
            crate::io::write_tiff_stack(output, &l.labels.data.mapv(|v| v as u16), grid.spacing)?;
        } else {
            crate::io::write_tiff_stack(output, &l.labels.data, grid.spacing)?;
        }
        let mut written = vec![output.to_path_buf()];
        let csv = sibling(output, ".csv");
        crate::report::write_measures_csv(&csv, &l.measures.particles)?;
        written.push(csv);
        let (sieve_csv, sieve_svg) = (sibling(output, "_sieve.csv"), sibling(output, "_sieve.svg"));
        crate::report::write_sieve_curve(
            &sieve_csv,
            &sieve_svg,
            &l.measures.before_sieve,
            &l.measures.particles,
            l.report.labels.sieve.cutoff_radius_mm,
            "Particle size distribution",
        )?;
        let (hist_csv, hist_svg) = (
            sibling(output, "_histogram.csv"),
            sibling(output, "_histogram.svg"),
        );
        let (thresholds, phases) = super::report::histogram_marks(&l.report.imaging);
        crate::report::write_histogram(
            &hist_csv,
            &hist_svg,
            &l.sample_histogram,
            &thresholds,
            &phases,
        )?;
        written.extend([sieve_csv, sieve_svg, hist_csv, hist_svg]);
        if let Some(pores) = &l.report.labels.pores {
            let pores_csv = sibling(output, "_pores.csv");
            crate::report::write_measures_csv(&pores_csv, &l.measures.pores)?;
            let (curve_csv, curve_svg) = (
                sibling(output, "_pores_size.csv"),
                sibling(output, "_pores_size.svg"),
            );
            crate::report::write_sieve_curve(
                &curve_csv,
                &curve_svg,
                &l.measures.pores_before_cutoff,
                &l.measures.pores,
                pores.cutoff_radius_mm,
                "Pore size distribution",
            )?;
            written.extend([pores_csv, curve_csv, curve_svg]);
        }
        let first_pore = l.first_pore_label().unwrap_or(u32::MAX);
        let sample_voxels = l.labels.data.iter().filter(|&&v| v != 0).count() as f64;
        let particle_voxels = l
            .labels
            .data
            .iter()
            .filter(|&&v| v >= 2 && v < first_pore)
            .count() as f64;
        let fraction = particle_voxels / sample_voxels.max(1.0);
        let json = sibling(output, ".json");
        write_json(
            &json,
            &serde_json::json!({
                "grid": grid,
                "labelling": &l.report,
                "particles": l.measures.particles.len(),
                "aggregate_volume_fraction": fraction,
                "pores": l.measures.pores.len(),
                "first_pore_label": l.first_pore_label(),
                "seconds": seconds,
            }),
        )?;
        written.push(json);
        Ok(LabelRun {
            report: l.report,
            particles: l.measures.particles.len(),
            aggregate_volume_fraction: fraction,
            pores: l.measures.pores.len(),
            seconds,
            written,
        })
    }

    /// The surface stage on a label volume file (0 outside, 1 matrix, particles
    /// from 2), its outer faces onto `sample` fitted to the labelled voxels (labels
    /// other than 0) or given (None: where the voxels put them): writes the complex as binary PLY at `output`, `output` with `.json`
    /// (the report), and with `stl_dir` one closed STL per particle.
    pub fn surface_file(
        &self,
        labels: &ScanSource,
        sample: Option<SampleSpec>,
        output: &Path,
        stl_dir: Option<&Path>,
    ) -> Result<SurfaceRun> {
        check_writable(output)?;
        let (scan, grid) = labels.read()?;
        // Lengths beyond the labels' extent (micrometres for mm) before any work.
        self.config.check_for_scan(&grid, false)?;
        let path = scan.path.clone();
        let labels = scan.into_labels(grid)?;
        let no_sample = || {
            Error::input(
                &path,
                "no voxel is in the sample (every label is 0)",
                "label the scan first with `tomomesh label`",
            )
        };
        let shape = match sample {
            Some(spec) => Some(sample_of_labels(spec, &labels).ok_or_else(no_sample)?),
            None => None,
        };
        let start = Instant::now();
        let (complex, report) = self.surface(&labels, shape)?;
        // The stage's last step was a CGAL check that found no intersecting or
        // degenerate triangle; what is left to check is the topology.
        let check = crate::surface::check_topology(&complex);
        let seconds = start.elapsed().as_secs_f64();
        crate::export::write_ply(output, &complex)?;
        let stls = match stl_dir {
            Some(dir) => crate::export::write_particle_stls(dir, &complex)?,
            None => Vec::new(),
        };
        let json = output.with_extension("json");
        write_json(
            &json,
            &serde_json::json!({
                "grid": labels.grid,
                "sample": shape,
                "surface": report,
                "check": check,
                "seconds": seconds,
            }),
        )?;
        Ok(SurfaceRun {
            report,
            check,
            options: self.config.surface.clone(),
            seconds,
            written: vec![output.to_path_buf(), json],
            stls,
        })
    }
}

/// What the demo made: the phantom's truth, where it went, and the mesh job's run.
pub struct DemoRun {
    pub truth: crate::phantom::Truth,
    pub phantom_seconds: f64,
    pub scan: PathBuf,
    pub mesh: MeshRun,
}

/// The demo: a phantom written to `dir`, read back and meshed with the defaults
/// (sieved at the phantom's sieve radius) to `dir/mesh.msh`.
pub fn run_demo(dir: &Path, options: &crate::phantom::PhantomOptions) -> Result<DemoRun> {
    let start = Instant::now();
    let phantom = crate::phantom::generate(options)?;
    let written = write_phantom(&phantom, dir)?;
    let phantom_seconds = start.elapsed().as_secs_f64();
    let mut config = super::JobConfig::default();
    config.labelling.sieve_radius_mm = Some(phantom.truth.sieve_radius_mm);
    // The phantom's volumes are freed before the mesh job.
    let truth = {
        let phantom = phantom;
        phantom.truth
    };
    let scan = written[0].clone();
    let mesh = Job::new(config)?.mesh_file(&ScanSource::new(&scan), &dir.join("mesh.msh"))?;
    Ok(DemoRun {
        truth,
        phantom_seconds,
        scan,
        mesh,
    })
}

/// Writes `scan.tif`, `truth_labels.tif` and `truth.json` of a phantom into `dir`.
pub fn write_phantom(phantom: &Phantom, dir: &Path) -> Result<Vec<PathBuf>> {
    crate::shared::atomic::create_output_dir(dir)?;
    let spacing = phantom.scan.grid.spacing;
    let scan = dir.join("scan.tif");
    crate::io::write_tiff_stack(&scan, &phantom.scan.data, spacing)?;
    let labels = dir.join("truth_labels.tif");
    let max_label = phantom.labels.data.iter().copied().max().unwrap_or(0);
    if max_label <= u32::from(u16::MAX) {
        crate::io::write_tiff_stack(&labels, &phantom.labels.data.mapv(|l| l as u16), spacing)?;
    } else {
        crate::io::write_tiff_stack(&labels, &phantom.labels.data, spacing)?;
    }
    let truth = dir.join("truth.json");
    write_json(&truth, &phantom.truth)?;
    Ok(vec![scan, labels, truth])
}

/// What `tomomesh info` prints about a volume file.
pub struct ScanInfo {
    pub path: PathBuf,
    pub format: &'static str,
    pub shape: [usize; 3],
    pub dtype: &'static str,
    /// From the file's metadata, `(x, y, z)` in mm.
    pub voxel_size: Option<[f64; 3]>,
    pub bytes_stored: usize,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    /// `(percent, value)`: exact for 8- and 16-bit data.
    pub percentiles: Vec<(u32, String)>,
    /// 32 bins over the value range.
    pub histogram: Histogram,
    /// NaN or infinite voxels of a float volume.
    pub non_finite: usize,
    /// How long reading the file took (seconds), for its rate.
    pub read_seconds: f64,
}

/// Shape, type, voxel size, statistics and a histogram of a volume file.
pub fn describe_scan(path: &Path, read: &ReadOptions) -> Result<ScanInfo> {
    let start = Instant::now();
    let scan = read_volume(path, read)?;
    let read_seconds = start.elapsed().as_secs_f64();
    let shape = scan.data.shape();
    let values = scan.data.to_f32();
    // 65536 bins: exact percentiles for 8- and 16-bit data.
    let fine = histogram(&values, None, 65536);
    let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / values.len() as f64;
    let quantiles = [0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99];
    let percentiles = quantiles
        .iter()
        .zip(crate::shared::histogram::percentiles(
            &scan.data, &fine, &quantiles,
        ))
        .map(|(&q, value)| ((q * 100.0) as u32, value))
        .collect();
    let non_finite = match &scan.data {
        AnyVolume::F32(a) => a.iter().filter(|v| !v.is_finite()).count(),
        _ => 0,
    };
    Ok(ScanInfo {
        path: path.to_path_buf(),
        format: scan.format,
        shape,
        dtype: scan.data.dtype(),
        voxel_size: scan.voxel_size,
        bytes_stored: shape.iter().product::<usize>() * scan.data.bytes_per_voxel(),
        min: fine.lo,
        max: fine.hi,
        mean,
        percentiles,
        histogram: histogram(&values, None, 32),
        non_finite,
        read_seconds,
    })
}

/// `tomomesh compare`: reads two meshes (any format [`crate::export::read_mesh`]
/// reads), holds `b` against `a` and, with `json`, writes the comparison there.
pub fn compare_files(
    a: &Path,
    b: &Path,
    options: &crate::report::CompareOptions,
    json: Option<&Path>,
) -> Result<crate::report::Comparison> {
    if let Some(path) = json {
        check_writable(path)?;
    }
    let mesh_a = crate::export::read_mesh(a)?;
    let mesh_b = crate::export::read_mesh(b)?;
    let comparison = crate::report::compare(&mesh_a, &mesh_b, options)?;
    if let Some(path) = json {
        write_json(path, &comparison)?;
    }
    Ok(comparison)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Labels filling a z-axis cylinder of radius 10 voxels in a 32^3 volume.
    fn cylinder_labels() -> Volume<u32> {
        let grid = Grid::new([32, 32, 32], [0.5; 3]);
        let data = ndarray::Array3::from_shape_fn((32, 32, 32), |(_, y, x)| {
            let (dy, dx) = (y as f64 - 15.5, x as f64 - 15.5);
            u32::from(dy * dy + dx * dx <= 100.0)
        });
        Volume::new(grid, data)
    }

    #[test]
    fn a_fitted_sample_follows_the_labels_and_a_given_one_is_kept() {
        let labels = cylinder_labels();
        // Auto picks the cylinder for a round footprint, as FitCylinder does.
        for spec in [SampleSpec::Fit, SampleSpec::FitCylinder] {
            match sample_of_labels(spec, &labels) {
                Some(SampleShape::Cylinder(c)) => {
                    assert!((c.radius - 5.0).abs() < 0.5, "{spec:?}: {c:?}")
                }
                other => panic!("{spec:?}: {other:?}"),
            }
        }
        match sample_of_labels(SampleSpec::FitBox, &labels) {
            Some(SampleShape::Box(b)) => assert!((b.max[0] - b.min[0] - 10.0).abs() < 1.0, "{b:?}"),
            other => panic!("{other:?}"),
        }
        let given = crate::model::Cylinder {
            centre: [1.0, 2.0],
            radius: 3.0,
            z_min: 0.0,
            z_max: 4.0,
        };
        assert_eq!(
            sample_of_labels(SampleSpec::Cylinder(given), &labels),
            Some(SampleShape::Cylinder(given))
        );
        let empty = Volume::new(labels.grid, labels.data.mapv(|_| 0));
        assert_eq!(sample_of_labels(SampleSpec::Fit, &empty), None);
    }
}
