use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};

use tomomesh::error::{Error, Result};
use tomomesh::imageops::{fit_cylinder, Cylinder};
use tomomesh::io::{read_volume, Endian, RawSpec, ReadOptions, Scan};
use tomomesh::model::{AnyVolume, LabelVolume, SampleBox, SampleShape, Volume};
use tomomesh::phantom::{self, PhantomOptions};
use tomomesh::pipeline::{self, MeshJob, MeshSummary, Polarity, SampleSpec, Separation, Threshold};
use tomomesh::surface::{build_surface, Smoothing, SurfaceOptions};

/// Tomography scan to conformal multi-region tetrahedral mesh.
#[derive(Parser)]
#[command(name = "tomomesh", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Shape, sample type, voxel size, statistics and a histogram of a volume.
    Info {
        /// A .tif/.tiff stack, a folder of TIFF slices, .npy, .npz or raw file.
        file: PathBuf,
        #[command(flatten)]
        raw: RawArgs,
    },
    /// Prints every parameter of the mesh and label jobs with its default, as TOML
    /// for `--config`.
    Config,
    /// Writes a synthetic concrete scan with ground truth: scan.tif, truth_labels.tif, truth.json.
    Phantom {
        /// Edge of the cubic volume in voxels.
        #[arg(long, default_value_t = 128)]
        size: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// X-ray contrast (aggregates brighter than mortar); default neutron-like.
        #[arg(long)]
        xray: bool,
        /// Voxel edge in mm (default 48 / size, a sample about 40 mm across).
        #[arg(long)]
        voxel_size: Option<f64>,
        /// Let the sample fill the whole height (no air above and below).
        #[arg(long)]
        no_air_caps: bool,
        /// A homogeneous container tube this many voxels thick around the sample.
        #[arg(long, default_value_t = 0.0)]
        container_wall: f64,
    },
    /// Phantom plus the whole pipeline with defaults; prints the summary.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "tomomesh-demo")]
        out: PathBuf,
        /// Phantom size in voxels.
        #[arg(long, default_value_t = 128)]
        size: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// From a grey scan to a mesh: writes OUT.msh (Gmsh 2.2), OUT.vtu and OUT.json.
    Mesh {
        /// The grey scan: .tif/.tiff stack, folder of TIFF slices, .npy, .npz or raw.
        scan: PathBuf,
        /// Output mesh, e.g. sample.msh.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        imaging: ImagingArgs,
        /// Integer downscaling of the labels before meshing (majority vote) [default: 1].
        #[arg(long)]
        downscale: Option<usize>,
        /// Largest tet volume in mm^3 [default: a regular tet of edge 3 voxels].
        #[arg(long)]
        max_tet_volume: Option<f64>,
        /// Downscale the grey scan by this integer factor (block mean) before
        /// labelling, for scans finer than the mesh needs [default: 1].
        #[arg(long)]
        grey_downscale: Option<usize>,
        /// Remesh the surface to this edge length in mm before TetGen (CGAL
        /// isotropic remeshing, junction curves kept) [default: none].
        #[arg(long)]
        edge_length: Option<f64>,
        #[command(flatten)]
        raw: RawArgs,
    },
    /// From a label volume (0 outside, 1 matrix, particles from 2, as `label` writes
    /// it) to the smoothed surface complex: writes SURF.ply (label pair and tag per
    /// face), SURF.json (the report) and, with --stl-dir, one closed STL per particle.
    Surface {
        /// The label volume: .tif/.tiff stack, folder of TIFF slices, .npy, .npz or raw.
        labels: PathBuf,
        /// Output surface, e.g. surface.ply.
        #[arg(short, long)]
        output: PathBuf,
        /// TOML file with the job's parameters; its [surface] table is used.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Voxel edge in mm; overrides the file's metadata.
        #[arg(long)]
        voxel_size: Option<f64>,
        /// Smoothing filter [default: taubin].
        #[arg(long, value_enum)]
        smooth: Option<SmoothArg>,
        /// Smoothing iterations [default: 10].
        #[arg(long)]
        iterations: Option<usize>,
        /// Smoothing step lambda in (0, 1] [default: 0.5].
        #[arg(long)]
        strength: Option<f64>,
        /// Remesh the surface to this edge length in mm (CGAL isotropic remeshing,
        /// junction curves kept) [default: none, one vertex per voxel corner].
        #[arg(long)]
        edge_length: Option<f64>,
        /// The analytic sample surface the outer faces are projected onto: a
        /// cylinder fitted to the labelled sample, its bounding box, or none.
        #[arg(long, value_enum, default_value = "cylinder")]
        sample: SampleArg,
        /// The sample cylinder in mm instead of fitting it: X,Y,RADIUS,ZMIN,ZMAX.
        #[arg(long, value_name = "X,Y,R,ZMIN,ZMAX", value_delimiter = ',')]
        cylinder: Option<Vec<f64>>,
        /// Also write every particle as DIR/particle_<label>.stl.
        #[arg(long)]
        stl_dir: Option<PathBuf>,
        #[command(flatten)]
        raw: RawArgs,
    },
    /// From a grey scan to labelled particles: writes LABELS.tif (u16 or u32, on the
    /// scan's grid), LABELS.csv (measures per particle), LABELS.json (the report),
    /// LABELS_sieve.csv/.svg (size distribution before and after sieving) and
    /// LABELS_histogram.csv/.svg (grey values in the sample with the thresholds).
    Label {
        /// The grey scan: .tif/.tiff stack, folder of TIFF slices, .npy, .npz or raw.
        scan: PathBuf,
        /// Output label volume, e.g. labels.tif.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        imaging: ImagingArgs,
        #[command(flatten)]
        raw: RawArgs,
    },
}

/// Imaging and labelling parameters shared by `mesh` and `label`. A flag given here
/// wins over the same key in `--config`; keys in neither take the defaults.
#[derive(clap::Args)]
struct ImagingArgs {
    /// TOML file with the job's parameters (`tomomesh config` prints every key).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Voxel edge in mm; overrides the file's metadata.
    #[arg(long)]
    voxel_size: Option<f64>,
    /// Aggregate/mortar threshold: auto (Otsu inside the sample) or a grey value [default: auto].
    #[arg(long)]
    threshold: Option<String>,
    /// Aggregates darker (neutrons) or brighter (x-rays) than mortar, or auto
    /// (inferred as the minority phase, and reported) [default: auto].
    #[arg(long, value_enum)]
    polarity: Option<PolarityArg>,
    /// Particles with a smaller equivalent-sphere radius (mm) become matrix [default: 3 voxels].
    #[arg(long)]
    sieve_radius: Option<f64>,
    /// Also sieve particles smaller than this volume in mm^3 [default: 0].
    #[arg(long)]
    sieve_volume: Option<f64>,
    /// Open every particle with a ball of this radius in mm, cutting off thin
    /// appendages and grains attached to larger ones [default: 0, none].
    #[arg(long)]
    open_radius: Option<f64>,
    /// Close every particle by a ball of this radius in mm (fills notches and cracks
    /// narrower than the ball; makes no new contact) [default: 0, none].
    #[arg(long)]
    close_radius: Option<f64>,
    /// Passes of a 3x3x3 majority vote of the labels (despeckle): removes specks and
    /// spurs, fills pinholes, never erases a particle [default: 0, none].
    #[arg(long)]
    despeckle: Option<usize>,
    /// Leave at least this many voxels of matrix between any two particles; the
    /// smaller one gives way [default: 0, none].
    #[arg(long)]
    min_gap: Option<usize>,
    /// Gaussian denoising sigma in voxels, 0 for none [default: 1].
    #[arg(long)]
    denoise_sigma: Option<f64>,
    /// 3D median filter radius in voxels before the Gaussian, 0 for none [default: 0].
    #[arg(long)]
    median_radius: Option<usize>,
    /// Particle extent from the scan smoothed with this sigma in voxels (0: raw scan;
    /// "none": keep the denoised extent). Raise it for noisy scans [default: 0].
    #[arg(long)]
    refine_sigma: Option<String>,
    /// Watershed depth in mm: touching particles stay apart if both rise this much
    /// above their contact on the distance map [default: half a voxel].
    #[arg(long)]
    watershed_h: Option<f64>,
    /// Watershed neck rule: touching particles also stay apart where the neck
    /// between them is narrower than this fraction of the smaller one's inscribed
    /// radius, e.g. 0.6 [default: 0, off].
    #[arg(long)]
    neck_ratio: Option<f64>,
    /// Plain connected components: touching particles stay one.
    #[arg(long, conflicts_with_all = ["watershed_h", "neck_ratio"])]
    no_watershed: bool,
    /// The shape fitted to the sample: the cylinder or the box that covers it
    /// better, or the one named [default: auto].
    #[arg(long, value_enum)]
    sample_shape: Option<ShapeArg>,
    /// The sample cylinder in mm instead of fitting it: X,Y,RADIUS,ZMIN,ZMAX.
    #[arg(long, value_name = "X,Y,R,ZMIN,ZMAX", value_delimiter = ',', conflicts_with_all = ["sample_shape", "sample_box"])]
    cylinder: Option<Vec<f64>>,
    /// The sample box in mm instead of fitting it: XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX.
    #[arg(
        long = "box",
        value_name = "X0,X1,Y0,Y1,Z0,Z1",
        value_delimiter = ',',
        conflicts_with = "sample_shape"
    )]
    sample_box: Option<Vec<f64>>,
    /// Keep a homogeneous container wall found around the sample as part of it.
    #[arg(long)]
    keep_container: bool,
    /// Removed from the sample's sides, in mm (e.g. a container wall the fit did
    /// not find) [default: 0].
    #[arg(long)]
    sample_margin: Option<f64>,
    /// Do not correct cupping and the blurred rim before thresholding.
    #[arg(long)]
    no_flatten: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ShapeArg {
    Auto,
    Cylinder,
    Box,
}

impl ImagingArgs {
    fn job(&self) -> Result<MeshJob> {
        let mut job = match &self.config {
            Some(path) => read_config(path)?,
            None => MeshJob::default(),
        };
        if let Some(t) = &self.threshold {
            job.threshold = parse_threshold(t)?;
        }
        if let Some(p) = self.polarity {
            job.polarity = match p {
                PolarityArg::Dark => Some(Polarity::Dark),
                PolarityArg::Bright => Some(Polarity::Bright),
                PolarityArg::Auto => None,
            };
        }
        if self.sieve_radius.is_some() {
            job.sieve_radius_mm = self.sieve_radius;
        }
        if let Some(v) = self.sieve_volume {
            job.sieve_volume_mm3 = v;
        }
        if let Some(v) = self.open_radius {
            job.opening_radius_mm = v;
        }
        if let Some(v) = self.close_radius {
            job.closing_radius_mm = v;
        }
        if let Some(v) = self.despeckle {
            job.despeckle_passes = v;
        }
        if let Some(v) = self.min_gap {
            job.min_gap_vox = v;
        }
        if let Some(v) = self.denoise_sigma {
            job.denoise_sigma_vox = v;
        }
        if let Some(v) = self.median_radius {
            job.median_radius_vox = v;
        }
        if let Some(text) = &self.refine_sigma {
            job.refine_sigma_vox =
                match text.as_str() {
                    "none" => None,
                    text => Some(text.parse::<f64>().ok().filter(|v| *v >= 0.0).ok_or_else(
                        || {
                            Error::parameter(
                        format!("--refine-sigma '{text}' is neither 'none' nor a sigma in voxels"),
                        "use e.g. --refine-sigma 0.5",
                    )
                        },
                    )?),
                };
        }
        if self.no_watershed {
            job.separation = Separation::Components;
        } else if self.watershed_h.is_some() || self.neck_ratio.is_some() {
            let (h, neck) = match job.separation {
                Separation::Watershed { h_mm, neck_ratio } => (h_mm, neck_ratio),
                Separation::Components => (None, 0.0),
            };
            let neck_ratio = self.neck_ratio.unwrap_or(neck);
            if !(0.0..1.0).contains(&neck_ratio) {
                return Err(Error::parameter(
                    format!("--neck-ratio {neck_ratio} is not in 0..1"),
                    "give a fraction such as 0.6, or 0 to turn the neck rule off",
                ));
            }
            job.separation = Separation::Watershed {
                h_mm: self.watershed_h.or(h),
                neck_ratio,
            };
        }
        if let Some(shape) = self.sample_shape {
            job.sample = match shape {
                ShapeArg::Auto => SampleSpec::Fit,
                ShapeArg::Cylinder => SampleSpec::FitCylinder,
                ShapeArg::Box => SampleSpec::FitBox,
            };
        }
        if let Some(c) = &self.cylinder {
            job.sample = SampleSpec::Cylinder(parse_cylinder(c)?);
        }
        if let Some(b) = &self.sample_box {
            job.sample = SampleSpec::Box(parse_box(b)?);
        }
        if self.keep_container {
            job.find_container_wall = false;
        }
        if let Some(m) = self.sample_margin {
            job.sample_margin_mm = m;
        }
        if self.no_flatten {
            job.flatten = false;
        }
        Ok(job)
    }
}

fn parse_box(b: &[f64]) -> Result<SampleBox> {
    if b.len() != 6 {
        return Err(Error::parameter(
            format!("--box takes six numbers, got {}", b.len()),
            "pass --box XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX in mm",
        ));
    }
    let (min, max) = ([b[0], b[2], b[4]], [b[1], b[3], b[5]]);
    if (0..3).any(|k| !min[k].is_finite() || !max[k].is_finite() || min[k] >= max[k]) {
        return Err(Error::parameter(
            format!(
                "--box x {}..{}, y {}..{}, z {}..{} mm is not a box",
                b[0], b[1], b[2], b[3], b[4], b[5]
            ),
            "give each minimum below its maximum",
        ));
    }
    Ok(SampleBox { min, max })
}

fn parse_cylinder(c: &[f64]) -> Result<Cylinder> {
    let [x, y, radius, z_min, z_max] = c[..] else {
        return Err(Error::parameter(
            format!("--cylinder takes five numbers, got {}", c.len()),
            "pass --cylinder X,Y,RADIUS,ZMIN,ZMAX in mm",
        ));
    };
    if !(radius > 0.0 && z_max > z_min) {
        return Err(Error::parameter(
            format!(
                "--cylinder radius {radius} mm and z {z_min}..{z_max} mm do not make a cylinder"
            ),
            "give a positive radius and ZMIN < ZMAX",
        ));
    }
    Ok(Cylinder {
        centre: [x, y],
        radius,
        z_min,
        z_max,
    })
}

fn read_config(path: &Path) -> Result<MeshJob> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Error::input(
            path,
            format!("cannot read the config: {e}"),
            "check the path",
        )
    })?;
    toml::from_str(&text).map_err(|e| {
        Error::input(
            path,
            format!("invalid config: {}", e.to_string().trim()),
            "run `tomomesh config` for every key with its default",
        )
    })
}

#[derive(Clone, Copy, ValueEnum)]
enum SmoothArg {
    Taubin,
    Hc,
    Laplace,
    None,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum SampleArg {
    Cylinder,
    Box,
    None,
}

#[derive(Clone, Copy, ValueEnum)]
enum PolarityArg {
    Dark,
    Bright,
    Auto,
}

#[derive(clap::Args)]
struct RawArgs {
    /// Raw files: dimensions as Z,Y,X (slices, rows, columns).
    #[arg(long, value_name = "Z,Y,X", value_delimiter = ',')]
    dims: Option<Vec<usize>>,
    /// Raw files: sample type u8, u16 or f32.
    #[arg(long)]
    dtype: Option<String>,
    /// Raw files: byte order little or big.
    #[arg(long, default_value = "little")]
    endian: String,
    /// Raw files: bytes to skip before the data.
    #[arg(long, default_value_t = 0)]
    header_bytes: u64,
}

impl RawArgs {
    fn read_options(&self) -> Result<ReadOptions> {
        let raw = match (&self.dims, &self.dtype) {
            (None, None) => None,
            (Some(d), _) if d.len() != 3 => {
                return Err(Error::parameter(
                    format!("--dims takes three sizes, got {}", d.len()),
                    "pass --dims Z,Y,X, e.g. --dims 512,512,512",
                ))
            }
            (Some(d), Some(t)) => Some(RawSpec {
                dims: [d[0], d[1], d[2]],
                dtype: t.clone(),
                endian: match self.endian.as_str() {
                    "little" => Endian::Little,
                    "big" => Endian::Big,
                    other => {
                        return Err(Error::parameter(
                            format!("unknown byte order '{other}'"),
                            "use --endian little or --endian big",
                        ))
                    }
                },
                header_bytes: self.header_bytes,
            }),
            _ => {
                return Err(Error::parameter(
                    "raw input needs both --dims and --dtype",
                    "pass --dims Z,Y,X --dtype u8|u16|f32",
                ))
            }
        };
        Ok(ReadOptions { raw })
    }
}

/// Appends a line to a report string.
macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($out, $($arg)*);
    }};
}

/// Prints a report; a closed pipe (`| head`) is not an error.
fn print_out(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

/// Runs the CLI and returns the process exit code.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    match dispatch(cli.command) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Info { file, raw } => info(&file, &raw.read_options()?),
        Command::Phantom {
            size,
            seed,
            out,
            xray,
            voxel_size,
            no_air_caps,
            container_wall,
        } => {
            let start = Instant::now();
            let p = phantom::generate(&PhantomOptions {
                size,
                seed,
                xray,
                voxel_size,
                air_caps: !no_air_caps,
                container_wall_vox: container_wall,
            })?;
            phantom::write(&p, &out)?;
            let t = &p.truth;
            println!(
                "phantom {size}^3, seed {seed}, {} contrast, voxel {:.4} mm: {} aggregates ({} above the {} mm sieve radius), aggregate fraction {:.3}, {} near-touching pairs, {} pores -> {} ({:.1} s)",
                t.contrast,
                t.voxel_size_mm,
                t.aggregates.len(),
                t.aggregates.iter().filter(|a| a.above_sieve).count(),
                t.sieve_radius_mm,
                t.volume_fractions.aggregates,
                t.near_touching_pairs.len(),
                t.pores,
                out.display(),
                start.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Demo { out, size, seed } => demo(&out, size, seed),
        Command::Config => {
            let text = toml::to_string_pretty(&MeshJob::default()).expect("the job serialises");
            print_out(&format!(
                "# tomomesh job parameters with their defaults (lengths in mm).\n\
                 # threshold: \"auto\" or a grey value; polarity: \"dark\" or \"bright\" (omit to infer);\n\
                 # sieve_radius_mm: omit for 3 voxels; separation: \"components\" or {{ watershed = {{ h_mm = 0.1 }} }};\n\
                 # sample: \"fit\" (cylinder or box), \"fit_cylinder\", \"fit_box\",\n\
                 #   {{ cylinder = {{ centre = [x, y], radius = r, z_min = a, z_max = b }} }} or {{ box = {{ min = [x, y, z], max = [x, y, z] }} }};\n\
                 # [surface] smoothing: \"taubin\", \"hc\", \"laplace\" or \"none\"; edge_length_mm: omit for no remeshing;\n\
                 # [mesh] max_tet_volume: omit for a regular tet of edge 3 voxels.\n{text}"
            ));
            Ok(())
        }
        Command::Mesh {
            scan,
            output,
            imaging,
            downscale,
            max_tet_volume,
            grey_downscale,
            edge_length,
            raw,
        } => {
            let mut job = imaging.job()?;
            if let Some(g) = grey_downscale {
                job.grey_downscale = g;
            }
            if edge_length.is_some() {
                job.surface.edge_length_mm = edge_length;
            }
            if let Some(d) = downscale {
                job.downscale = d;
            }
            if max_tet_volume.is_some() {
                job.mesh.max_tet_volume = max_tet_volume;
            }
            let scan = read_volume(&scan, &raw.read_options()?)?;
            mesh(scan, imaging.voxel_size, &job, &output)
        }
        Command::Surface {
            labels,
            output,
            config,
            voxel_size,
            smooth,
            iterations,
            strength,
            edge_length,
            sample,
            cylinder,
            stl_dir,
            raw,
        } => {
            let mut options = match &config {
                Some(path) => read_config(path)?.surface,
                None => SurfaceOptions::default(),
            };
            if let Some(s) = smooth {
                options.smoothing = match s {
                    SmoothArg::Taubin => Smoothing::Taubin,
                    SmoothArg::Hc => Smoothing::Hc,
                    SmoothArg::Laplace => Smoothing::Laplace,
                    SmoothArg::None => Smoothing::None,
                };
            }
            if let Some(n) = iterations {
                options.iterations = n;
            }
            if let Some(v) = strength {
                options.strength = v;
            }
            if edge_length.is_some() {
                options.edge_length_mm = edge_length;
            }
            let cylinder = cylinder.as_deref().map(parse_cylinder).transpose()?;
            if cylinder.is_some() && sample != SampleArg::Cylinder {
                return Err(Error::parameter(
                    "--cylinder goes with --sample cylinder",
                    "drop --sample, or --cylinder",
                ));
            }
            let scan = read_volume(&labels, &raw.read_options()?)?;
            let grid = scan.grid(voxel_size)?;
            let labels = label_volume(&scan, grid)?;
            let shape = match (sample, cylinder) {
                (_, Some(c)) => Some(SampleShape::Cylinder(c)),
                (SampleArg::Cylinder, None) => Some(SampleShape::Cylinder(
                    fit_cylinder(&labels.data.mapv(|l| l != 0), &grid).ok_or_else(|| {
                        Error::input(
                            &scan.path,
                            "no voxel is in the sample (every label is 0)",
                            "label the scan first with `tomomesh label`",
                        )
                    })?,
                )),
                (SampleArg::Box, None) => {
                    Some(SampleShape::Box(labelled_box(&labels, &scan.path)?))
                }
                (SampleArg::None, None) => None,
            };
            surface(&labels, shape, &options, &output, stl_dir.as_deref())
        }
        Command::Label {
            scan,
            output,
            imaging,
            raw,
        } => {
            let job = imaging.job()?;
            let scan = read_volume(&scan, &raw.read_options()?)?;
            label(scan, imaging.voxel_size, &job, &output)
        }
    }
}

/// The labels of a label volume file (any integer-valued sample type).
fn label_volume(scan: &Scan, grid: tomomesh::model::Grid) -> Result<LabelVolume> {
    let data = match &scan.data {
        AnyVolume::U8(a) => a.mapv(u32::from),
        AnyVolume::U16(a) => a.mapv(u32::from),
        AnyVolume::F32(a) => {
            if let Some(v) = a
                .iter()
                .find(|v| !(v.fract() == 0.0 && **v >= 0.0 && **v < 16_777_216.0))
            {
                return Err(Error::input(
                    &scan.path,
                    format!("{v} is not a label: labels are whole numbers from 0"),
                    "give the label volume written by `tomomesh label`, not the grey scan",
                ));
            }
            a.mapv(|v| v as u32)
        }
    };
    if !data.iter().any(|&l| l == tomomesh::model::MATRIX_LABEL) {
        return Err(Error::input(
            &scan.path,
            "no voxel has label 1 (the matrix)",
            "labels must be 0 outside, 1 matrix, 2.. particles, as `tomomesh label` writes them",
        ));
    }
    Ok(LabelVolume::new(grid, data))
}

/// The box spanned by the voxels of the labelled sample (labels other than 0).
fn labelled_box(labels: &LabelVolume, path: &Path) -> Result<SampleBox> {
    let mut lo = [usize::MAX; 3];
    let mut hi = [0usize; 3];
    for ((z, y, x), &l) in labels.data.indexed_iter() {
        if l != 0 {
            for (k, i) in [z, y, x].into_iter().enumerate() {
                lo[k] = lo[k].min(i);
                hi[k] = hi[k].max(i);
            }
        }
    }
    if lo[0] == usize::MAX {
        return Err(Error::input(
            path,
            "no voxel is in the sample (every label is 0)",
            "label the scan first with `tomomesh label`",
        ));
    }
    let g = labels.grid;
    let min = g.world_f(lo.map(|i| i as f64 - 0.5));
    let max = g.world_f(hi.map(|i| i as f64 + 0.5));
    Ok(SampleBox { min, max })
}

fn surface(
    labels: &LabelVolume,
    shape: Option<SampleShape>,
    options: &SurfaceOptions,
    output: &Path,
    stl_dir: Option<&Path>,
) -> Result<()> {
    let start = Instant::now();
    let (complex, report) = build_surface(
        labels,
        shape,
        options,
        &tomomesh::repair::cgal::offending_triangles,
        Some(&tomomesh::repair::cgal::remesh_patches),
    )?;
    // The stage's last step was a CGAL check that found no intersecting or
    // degenerate triangle; what is left to check is the topology.
    let check = tomomesh::repair::check_topology(&complex);
    let seconds = start.elapsed().as_secs_f64();
    tomomesh::export::write_ply(output, &complex)?;
    let stls = match stl_dir {
        Some(dir) => tomomesh::export::write_particle_stls(dir, &complex)?,
        None => Vec::new(),
    };
    let json_path = output.with_extension("json");
    let json = serde_json::to_vec_pretty(&serde_json::json!({
        "grid": labels.grid,
        "sample": shape,
        "surface": report,
        "check": check,
        "seconds": seconds,
    }))
    .expect("report serialises");
    tomomesh::io::write_atomic(&json_path, |w| std::io::Write::write_all(w, &json))?;
    let s = &report.smoothing;
    let mut out = String::new();
    outln!(
        out,
        "surface: {} vertices, {} triangles, {} junction curves; {:?} x{}, largest move {:.2} voxel, particle volumes within {:.3} %, {} vertices backed off",
        report.vertices,
        report.triangles,
        report.junction_curves,
        options.smoothing,
        options.iterations,
        s.max_displacement_vox,
        100.0 * s.max_particle_volume_error,
        s.backed_off_vertices
    );
    let needles: usize = report.particles.iter().map(|p| p.needles).sum();
    let worst = report
        .particles
        .iter()
        .map(|p| p.min_angle_deg)
        .fold(180.0, f64::min);
    outln!(
        out,
        "particles: {} closed surfaces, smallest angle {:.1} deg, {} triangles below 5 deg (per particle in the JSON)",
        report.particles.len(),
        worst,
        needles
    );
    if let Some(r) = &report.remesh {
        match &r.failed {
            None => outln!(
                out,
                "remeshing: {} -> {} triangles at {:.3} mm edges ({} of {} patches kept smoothed), particle volumes within {:.3} %",
                r.triangles_before,
                r.triangles_after,
                r.used_edge_length_mm,
                r.patches_kept_smoothed,
                r.patches,
                100.0 * r.max_particle_volume_error
            ),
            Some(why) => outln!(out, "remeshing not applied: {why}"),
        }
    }
    outln!(
        out,
        "check: open regions {}, {} degenerate, {} duplicated, {} intersecting pairs ({:.1} s)",
        check.open_regions.len(),
        check.degenerate_triangles,
        check.duplicated_triangles,
        check.self_intersections,
        seconds
    );
    outln!(out, "wrote {}, {}", output.display(), json_path.display());
    if let Some(dir) = stl_dir {
        outln!(
            out,
            "wrote {} particle STL files to {}",
            stls.len(),
            dir.display()
        );
    }
    print_out(&out);
    Ok(())
}

fn parse_threshold(text: &str) -> Result<Threshold> {
    if text == "auto" {
        return Ok(Threshold::Auto);
    }
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .map(Threshold::Value)
        .ok_or_else(|| {
            Error::parameter(
                format!("threshold '{text}' is neither 'auto' nor a number"),
                "use --threshold auto or --threshold 21500",
            )
        })
}

fn mesh(scan: Scan, voxel_size: Option<f64>, job: &MeshJob, output: &Path) -> Result<()> {
    if job.downscale == 0 || job.grey_downscale == 0 {
        return Err(Error::parameter(
            "a downscaling factor of 0 is not a factor",
            "use --downscale / --grey-downscale 1 (none), 2, 3...",
        ));
    }
    let grid = scan.grid(voxel_size)?;
    let start = Instant::now();
    // The scan is handed over: the labelling frees it before its peak.
    let volume = Volume::new(grid, scan.data.into_f32());
    let out = pipeline::run_mesh_job_owned(volume, job)?;
    let mut summary = out.summary;
    let write_start = Instant::now();
    let vtu = output.with_extension("vtu");
    let json_path = output.with_extension("json");
    tomomesh::export::write_msh22(output, &out.mesh)?;
    tomomesh::export::write_vtu(&vtu, &out.mesh)?;
    summary.timings.push(pipeline::StageTime {
        stage: "export (msh, vtu)",
        seconds: write_start.elapsed().as_secs_f64(),
    });
    let json = serde_json::to_vec_pretty(&summary).expect("summary serialises");
    tomomesh::io::write_atomic(&json_path, |w| std::io::Write::write_all(w, &json))?;
    print_summary(&summary, start.elapsed().as_secs_f64());
    println!(
        "wrote {}, {}, {}",
        output.display(),
        vtu.display(),
        json_path.display()
    );
    Ok(())
}

/// `base` with its extension replaced by `suffix` (which may carry one).
fn sibling(base: &Path, suffix: &str) -> PathBuf {
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    base.with_file_name(format!("{stem}{suffix}"))
}

fn label(scan: Scan, voxel_size: Option<f64>, job: &MeshJob, output: &Path) -> Result<()> {
    let grid = scan.grid(voxel_size)?;
    let start = Instant::now();
    // The scan is handed over: the labelling frees it before its peak.
    let volume = Volume::new(grid, scan.data.into_f32());
    let l = pipeline::label_scan_owned(volume, job)?;
    let seconds = start.elapsed().as_secs_f64();
    let max = l.labels.data.iter().copied().max().unwrap_or(0);
    if max <= u32::from(u16::MAX) {
        tomomesh::io::write_tiff_stack(output, &l.labels.data.mapv(|v| v as u16), grid.spacing)?;
    } else {
        tomomesh::io::write_tiff_stack(output, &l.labels.data, grid.spacing)?;
    }
    let measures = &l.measures;
    tomomesh::report::write_measures_csv(&sibling(output, ".csv"), measures)?;
    tomomesh::report::write_sieve_curve(
        &sibling(output, "_sieve.csv"),
        &sibling(output, "_sieve.svg"),
        &l.measures_before_sieve,
        measures,
        l.report.sieve.cutoff_radius_mm,
    )?;
    tomomesh::report::write_histogram(
        &sibling(output, "_histogram.csv"),
        &sibling(output, "_histogram.svg"),
        &l.sample_histogram,
        &[(
            l.report.aggregate_threshold,
            format!(
                "aggregate {:.1} ({:?})",
                l.report.aggregate_threshold, l.report.polarity
            ),
        )],
    )?;
    let sample_voxels = l.labels.data.iter().filter(|&&v| v != 0).count() as f64;
    let particle_voxels = l.labels.data.iter().filter(|&&v| v >= 2).count() as f64;
    let r = &l.report;
    let report = serde_json::json!({
        "grid": grid,
        "labelling": r,
        "particles": measures.len(),
        "aggregate_volume_fraction": particle_voxels / sample_voxels.max(1.0),
        "seconds": seconds,
    });
    let json = serde_json::to_vec_pretty(&report).expect("report serialises");
    tomomesh::io::write_atomic(&sibling(output, ".json"), |w| {
        std::io::Write::write_all(w, &json)
    })?;
    let mut out = String::new();
    outln!(
        out,
        "sample: {}{}; polarity {:?}{}; aggregate threshold {:.1}",
        r.sample.describe(),
        fit_note(r),
        r.polarity,
        if r.polarity_inferred {
            " (inferred)"
        } else {
            ""
        },
        r.aggregate_threshold
    );
    outln!(
        out,
        "particles: {} labelled, {} fragments reassigned, {} removed by the {:.3} mm sieve, {} kept; aggregate fraction {:.4} ({:.1} s)",
        r.particles_labelled,
        r.islands.fragments,
        r.sieve.particles_removed,
        r.sieve.cutoff_radius_mm,
        measures.len(),
        particle_voxels / sample_voxels.max(1.0),
        seconds
    );
    outln!(
        out,
        "wrote {} and its .csv, .json, _sieve.csv/.svg, _histogram.csv/.svg",
        output.display()
    );
    print_out(&out);
    Ok(())
}

/// What the fit and the flat-field correction found, for the one-line summary.
fn fit_note(r: &pipeline::LabellingReport) -> String {
    let mut note = String::new();
    if let Some(f) = &r.sample_fit {
        let walls = [
            ("side", f.lateral_wall_mm),
            ("bottom", f.bottom_wall_mm),
            ("top", f.top_wall_mm),
        ];
        for (place, mm) in walls.iter().filter(|w| w.1 > 0.0) {
            note += &format!(", container wall {mm:.2} mm at the {place} left out");
        }
    }
    if r.flattening.cupping_percent != 0.0 {
        note += &format!(", cupping {:+.1} % corrected", r.flattening.cupping_percent);
    }
    note
}

fn options_smoothing(report: &tomomesh::surface::SurfaceReport) -> Smoothing {
    report.smoothing.smoothing.unwrap_or(Smoothing::None)
}

fn print_summary(s: &MeshSummary, seconds: f64) {
    let mut out = String::new();
    outln!(
        out,
        "sample: {}{}; polarity {:?}{}; thresholds air {:.1}, aggregate {:.1}",
        s.labelling.sample.describe(),
        fit_note(&s.labelling),
        s.labelling.polarity,
        if s.labelling.polarity_inferred {
            " (inferred)"
        } else {
            ""
        },
        s.labelling.air_threshold,
        s.labelling.aggregate_threshold
    );
    outln!(
        out,
        "particles: {} labelled, {} removed by the {:.3} mm sieve, {} in, {} meshed",
        s.labelling.particles_labelled,
        s.labelling.sieve.particles_removed,
        s.labelling.sieve.cutoff_radius_mm,
        s.particles_in,
        s.particles_meshed
    );
    let ss = &s.surface_stage;
    let volume_error = match &ss.remesh {
        Some(r) if r.failed.is_none() => r.max_particle_volume_error,
        _ => ss.smoothing.max_particle_volume_error,
    };
    let remeshed = match &ss.remesh {
        Some(r) if r.failed.is_none() => {
            format!(", remeshed to {:.3} mm edges", r.used_edge_length_mm)
        }
        Some(_) => ", remeshing not applied (see the JSON summary)".to_string(),
        None => String::new(),
    };
    outln!(
        out,
        "surface: {} triangles, {:?} smoothing, largest move {:.2} voxel, particle volumes within {:.3} %{}",
        ss.triangles,
        options_smoothing(ss),
        ss.smoothing.max_displacement_vox,
        100.0 * volume_error,
        remeshed
    );
    outln!(
        out,
        "mesh: {} nodes, {} tets, {} boundary/interface faces, {} regions, {} face tags",
        s.nodes,
        s.tets,
        s.boundary_faces,
        s.regions,
        s.face_tags.len()
    );
    outln!(
        out,
        "quality: dihedral {:.2}..{:.2} deg, min radius ratio {:.3}, {} tets below 5 deg, {} non-positive",
        s.quality.min_dihedral_deg, s.quality.max_dihedral_deg, s.quality.min_radius_ratio, s.quality.tets_below_5_deg, s.quality.non_positive_tets
    );
    outln!(
        out,
        "volume: mesh {:.1} mm^3, fitted cylinder {:.1} mm^3 ({:+.2} %), aggregate fraction {:.3}",
        s.mesh_volume_mm3,
        s.sample_volume_mm3,
        100.0 * (s.mesh_volume_mm3 / s.sample_volume_mm3 - 1.0),
        s.aggregate_volume_fraction
    );
    for r in s.region_volumes.iter().take(6) {
        outln!(
            out,
            "  {:<14} {:>10.2} mm^3 (voxels {:.2})",
            r.name,
            r.mesh_volume_mm3,
            r.voxel_volume_mm3
        );
    }
    if s.region_volumes.len() > 6 {
        outln!(
            out,
            "  ... {} more regions in the JSON summary",
            s.region_volumes.len() - 6
        );
    }
    let times: Vec<String> = s
        .timings
        .iter()
        .map(|t| format!("{} {:.2} s", t.stage, t.seconds))
        .collect();
    outln!(out, "time: {} (total {:.1} s)", times.join(", "), seconds);
    print_out(&out);
}

fn demo(out: &Path, size: usize, seed: u64) -> Result<()> {
    let start = Instant::now();
    let p = phantom::generate(&PhantomOptions {
        size,
        seed,
        ..PhantomOptions::default()
    })?;
    phantom::write(&p, out)?;
    println!(
        "phantom: {size}^3 voxels of {:.4} mm, {} aggregates ({} above the {} mm sieve radius) in {:.1} s -> {}",
        p.truth.voxel_size_mm,
        p.truth.aggregates.len(),
        p.truth.aggregates.iter().filter(|a| a.above_sieve).count(),
        p.truth.sieve_radius_mm,
        start.elapsed().as_secs_f64(),
        out.join("scan.tif").display()
    );
    let scan = read_volume(&out.join("scan.tif"), &ReadOptions::default())?;
    let job = MeshJob {
        sieve_radius_mm: Some(p.truth.sieve_radius_mm),
        ..MeshJob::default()
    };
    mesh(scan, None, &job, &out.join("mesh.msh"))
}

fn info(path: &Path, options: &ReadOptions) -> Result<()> {
    let mut out = String::new();
    let scan = read_volume(path, options)?;
    let [nz, ny, nx] = scan.data.shape();
    outln!(out, "{}: {}", path.display(), scan.format);
    outln!(
        out,
        "shape (z, y, x): {nz} x {ny} x {nx} = {} voxels, {}",
        nz * ny * nx,
        scan.data.dtype()
    );
    match scan.voxel_size {
        Some(v) => outln!(
            out,
            "voxel size (x, y, z): {:.6} x {:.6} x {:.6} mm (from the file)",
            v[0],
            v[1],
            v[2]
        ),
        None => outln!(
            out,
            "voxel size: unknown (not in the file); pass --voxel-size MM to the other commands"
        ),
    }
    let bytes = nz * ny * nx * scan.data.bytes_per_voxel();
    outln!(
        out,
        "memory: {:.1} MB as stored, {:.1} MB as f32",
        bytes as f64 / 1e6,
        (nz * ny * nx * 4) as f64 / 1e6
    );
    let values = scan.data.to_f32();
    // 65536 bins: exact percentiles for 8- and 16-bit data.
    let fine = tomomesh::imageops::histogram(&values, None, 65536);
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    outln!(out, "min {}, max {}, mean {:.4}", fine.lo, fine.hi, mean);
    let pct: Vec<String> = [0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99]
        .iter()
        .map(|&q| {
            format!(
                "p{} {}",
                (q * 100.0) as u32,
                tomomesh::imageops::percentile(&scan.data, &fine, q)
            )
        })
        .collect();
    outln!(out, "percentiles: {}", pct.join(", "));
    let h = tomomesh::imageops::histogram(&values, None, 32);
    let max = *h.counts.iter().max().unwrap_or(&1) as f64;
    for (i, &c) in h.counts.iter().enumerate() {
        let lo = h.lo + (h.hi - h.lo) * i as f64 / h.counts.len() as f64;
        let bar = "#".repeat(((c as f64 / max) * 50.0).round() as usize);
        outln!(out, "{lo:>12.3} | {bar} {c}");
    }
    if let AnyVolume::F32(a) = &scan.data {
        let bad = a.iter().filter(|v| !v.is_finite()).count();
        if bad > 0 {
            outln!(out, "warning: {bad} voxels are NaN or infinite");
        }
    }
    print_out(&out);
    Ok(())
}
