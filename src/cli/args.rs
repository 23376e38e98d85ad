//! The command line's arguments (clap). Lengths are in millimetres.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

pub use super::arg_values::*;

/// Tomography scan to conformal multi-region tetrahedral mesh.
#[derive(Parser)]
#[command(name = "tomomesh", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Shape, sample type, voxel size, statistics and a histogram of a volume.
    // Values such as `--voxel-size -1` reach the checks that name them.
    #[command(allow_negative_numbers = true)]
    Info {
        /// A .tif/.tiff stack, a folder of TIFF slices, .npy, .npz or raw file.
        file: PathBuf,
        #[command(flatten)]
        raw: RawArgs,
    },
    /// Prints every parameter of the mesh and label jobs with its default, as TOML
    /// for `--config`; with --preset, that preset's file (its settings and what
    /// they stand for).
    Config {
        /// seed-workflow1 or seed-workflow2.
        #[arg(long)]
        preset: Option<String>,
        /// A job file for `tomomesh run` with every key at its default: `[input]`
        /// and `[output]`, then the stage tables.
        #[arg(long, conflicts_with = "preset")]
        job: bool,
    },
    /// The batch summary (batch.csv, batch.html) of runs made apart, e.g. a
    /// workflow engine's `run --scan` jobs: a row per JSON summary.
    Gather {
        /// The runs' JSON summaries (DIR/mesh.json).
        #[arg(required = true)]
        summaries: Vec<PathBuf>,
        /// The folder for batch.csv and batch.html.
        #[arg(long)]
        out: PathBuf,
    },
    /// Writes the HTML report of a finished mesh run again from its JSON summary
    /// (OUT.json): one self-contained page, nothing fetched when it is opened.
    Report {
        /// The run's JSON summary.
        summary: PathBuf,
        /// The page to write (default: the summary with `.html`).
        #[arg(long, short)]
        output: Option<PathBuf>,
    },
    /// Runs a job file (`tomomesh config --job` prints one): its scan, or each scan
    /// of a batch into a folder of its own with batch.csv and batch.html beside
    /// them. Exits with the first failed scan's code; a batch goes on past it.
    Run {
        /// The job file (TOML); its paths are relative to its folder.
        job: PathBuf,
        /// Mesh this scan instead of the job file's `[input]` (one job of a
        /// workflow engine's batch); as given, not relative to the job file.
        #[arg(long)]
        scan: Option<PathBuf>,
        /// Write into this folder instead of `output.dir`; as given.
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress on stderr (on a terminal a bar, else a line per stage).
        #[arg(long, short)]
        quiet: bool,
    },
    /// Writes a synthetic concrete scan with ground truth: scan.tif, truth_labels.tif, truth.json.
    #[command(allow_negative_numbers = true)]
    Phantom(PhantomArgs),
    /// Phantom plus the whole pipeline with defaults; prints the summary.
    #[command(allow_negative_numbers = true)]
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
    /// From a grey scan to a mesh: writes OUT.msh (Gmsh 2.2), OUT.vtu, OUT_faces.vtu
    /// and OUT.json (other formats with --format).
    #[command(allow_negative_numbers = true)]
    Mesh(MeshArgs),
    /// From a label volume (0 outside, 1 matrix, particles from 2, as `label` writes
    /// it) to the smoothed surface complex: writes SURF.ply (label pair and tag per
    /// face), SURF.json (the report) and, with --stl-dir, one closed STL per particle.
    #[command(allow_negative_numbers = true)]
    Surface(SurfaceArgs),
    /// From a grey scan to labelled particles: writes LABELS.tif (u16 or u32, on the
    /// scan's grid), LABELS.csv (measures per particle), LABELS.json (the report),
    /// LABELS_sieve.csv/.svg (size distribution before and after sieving) and
    /// LABELS_histogram.csv/.svg (grey values in the sample with the thresholds).
    #[command(allow_negative_numbers = true)]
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
    /// Holds mesh B against mesh A (e.g. tomomesh's against another workflow's):
    /// particles matched by overlap, volumes, centroids, IoU, interface distances,
    /// aggregate fractions and quality side by side. Reads .msh (Gmsh 2.2 ASCII,
    /// 4.1 ASCII/binary), .vtu, .inp, .mesh (MEDIT) and .xdmf. Exits 0 whatever the
    /// differences; non-zero only for unreadable input.
    #[command(allow_negative_numbers = true)]
    Compare(CompareArgs),
    /// Random phantoms (48-160 voxels, both contrasts, containers, granular boxes,
    /// cut and touching particles, pores, ITZ and cohesive options) through the
    /// whole pipeline, each command in a child process with a time limit: prints a
    /// row per case and exits 70 if any crashed, hung or lost a particle.
    Sweep(SweepArgs),
}

// The arguments of `tomomesh phantom` (its help is the variant's).
#[derive(clap::Args)]
pub struct PhantomArgs {
    /// Edge of the cubic volume in voxels.
    #[arg(long, default_value_t = 128)]
    pub size: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// X-ray contrast (aggregates brighter than mortar); default neutron-like.
    #[arg(long)]
    pub xray: bool,
    /// Voxel edge in mm (default 48 / size, a sample about 40 mm across).
    #[arg(long)]
    pub voxel_size: Option<f64>,
    /// Let the sample fill the whole height (no air above and below).
    #[arg(long)]
    pub no_air_caps: bool,
    /// A granular packing: touching grains in air filling the whole field of
    /// view (implies --no-air-caps; no sand or pores).
    #[arg(long, conflicts_with_all = ["container_wall", "pores"])]
    pub granular: bool,
    /// A homogeneous container tube this many voxels thick around the sample.
    #[arg(long, default_value_t = 0.0)]
    pub container_wall: f64,
    /// Air between the sample and the container, in voxels (0: touching).
    #[arg(long, default_value_t = 0.0)]
    pub container_gap: f64,
    /// Container grey level as a multiple of the mortar's (e.g. 1.25 for a bright
    /// mould) [default: between air and the phases].
    #[arg(long)]
    pub container_grey: Option<f64>,
    /// Aggregate/mortar contrast as a fraction of the mortar-air step (e.g. 0.1
    /// for low-contrast x-ray) [default: 0.5 neutron, 0.67 x-ray].
    #[arg(long)]
    pub contrast: Option<f64>,
    /// Noise deviation as a fraction of the mortar-air step [default: 0.025 of
    /// full scale].
    #[arg(long)]
    pub noise: Option<f64>,
    /// Correlation length of the noise in voxels (0: white).
    #[arg(long, default_value_t = 0.0)]
    pub noise_correlation: f64,
    /// Dark pores in the mortar.
    #[arg(long, default_value_t = 12)]
    pub pores: usize,
    /// Range of the pores' diameters in voxels, as MIN,MAX [default: 2,5, at
    /// most 5 % of the size].
    #[arg(long, value_delimiter = ',')]
    pub pore_diameter: Option<Vec<f64>>,
    /// Sigma in voxels of the scan's point-spread function.
    #[arg(long, default_value_t = 0.8)]
    pub blur: f64,
    /// Partial volume from K^3 sub-samples per boundary voxel (2..8) [default:
    /// the signed distance's ramp].
    #[arg(long)]
    pub supersample: Option<usize>,
    /// Grey texture inside the phases (correlated over two voxels), as a fraction
    /// of the mortar-air step.
    #[arg(long, default_value_t = 0.0)]
    pub texture: f64,
    /// Cupping: how much darker the sample's axis is than its surface.
    #[arg(long, default_value_t = 0.06)]
    pub cupping: f64,
    /// Ring artefacts about the axis, as a fraction of the mortar-air step.
    #[arg(long, default_value_t = 0.0)]
    pub rings: f64,
}

// The arguments of `tomomesh mesh` (its help is the variant's).
#[derive(clap::Args)]
pub struct MeshArgs {
    /// The grey scan: .tif/.tiff stack, folder of TIFF slices, .npy, .npz or raw.
    pub scan: PathBuf,
    /// Output mesh, e.g. sample.msh.
    #[arg(short, long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub imaging: ImagingArgs,
    /// Integer downscaling of the labels before meshing (majority vote) [default: 1].
    #[arg(long)]
    pub downscale: Option<usize>,
    /// Largest tet volume in mm^3 [default: no bound; tets grow away from the
    /// surfaces].
    #[arg(long)]
    pub max_tet_volume: Option<f64>,
    /// Mesh formats, comma separated: msh (Gmsh 2.2), msh41, msh41b (binary),
    /// vtu, inp (Abaqus/CalculiX), mesh (MEDIT), xdmf (FEniCSx, with .h5), dem
    /// (OUT_spheres.csv + LIGGGHTS OUT_spheres.data), stl (OUT_stl/, one per
    /// particle), ply (OUT_surface.ply, the faces with both regions and their tag)
    /// [default: msh,vtu]. The first Gmsh one goes to --output, the
    /// others beside it.
    #[arg(long, value_delimiter = ',')]
    pub format: Vec<String>,
    /// Element order: 1 (4-node tets) or 2 (10-node tets, mid-side nodes on the
    /// sample cylinder where an edge lies on it; Gmsh, VTU, Abaqus C3D10, XDMF)
    /// [default: 1].
    #[arg(long)]
    pub order: Option<u8>,
    /// With the DEM output: also fit every particle with at most N spheres
    /// (OUT_clumps.csv, with each particle's volume error); adds `dem` to the
    /// formats [default: 0, none].
    #[arg(long)]
    pub clumps: Option<usize>,
    /// Zero-thickness cohesive elements (6-node wedges, nodes duplicated so that
    /// each region keeps its own copy) on the matrix/particle interfaces, the
    /// particle/particle contacts, or all of them: Abaqus COH3D6, Gmsh 2.2 prisms,
    /// VTU wedges (OUT_cohesive.vtu) [default: none].
    #[arg(long, value_enum)]
    pub cohesive: Option<CohesiveArg>,
    /// An interfacial transition zone of this thickness (mm) around every
    /// particle, on the mortar side: one region `itz`, its faces with the mortar
    /// `itz_<l>_mortar` (particle faces stay `interface_<l>`); its tets, flat where
    /// it is thinner than the elements, are reported apart from the quality bound
    /// [default: none].
    #[arg(long, value_name = "MM")]
    pub itz: Option<f64>,
    /// Gmsh files: number the face groups after the regions, for readers that key
    /// physical names by id alone whatever their dimension (Akantu).
    #[arg(long)]
    pub gmsh_unique_ids: bool,
    /// Downscale the grey scan by this integer factor (block mean) before
    /// labelling, for scans finer than the mesh needs [default: 1].
    #[arg(long)]
    pub grey_downscale: Option<usize>,
    #[command(flatten)]
    pub remesh: RemeshArgs,
    #[command(flatten)]
    pub raw: RawArgs,
    /// No progress on stderr (on a terminal a bar, else a line per stage).
    #[arg(long, short)]
    pub quiet: bool,
}

// The arguments of `tomomesh surface` (its help is the variant's).
#[derive(clap::Args)]
pub struct SurfaceArgs {
    /// The label volume: .tif/.tiff stack, folder of TIFF slices, .npy, .npz or raw.
    pub labels: PathBuf,
    /// Output surface, e.g. surface.ply.
    #[arg(short, long)]
    pub output: PathBuf,
    /// TOML file with the job's parameters; its [surface] table is used.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Voxel edge in mm; overrides the file's metadata.
    #[arg(long)]
    pub voxel_size: Option<f64>,
    /// Smoothing filter [default: taubin].
    #[arg(long, value_enum)]
    pub smooth: Option<SmoothArg>,
    /// Smoothing iterations [default: 10].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Smoothing step lambda in (0, 1] [default: 0.5].
    #[arg(long)]
    pub strength: Option<f64>,
    #[command(flatten)]
    pub remesh: RemeshArgs,
    /// The analytic sample surface the outer faces are projected onto: a
    /// cylinder fitted to the labelled sample, its bounding box, or none.
    #[arg(long, value_enum, default_value = "cylinder")]
    pub sample: SampleArg,
    /// The sample cylinder in mm instead of fitting it: X,Y,RADIUS,ZMIN,ZMAX.
    #[arg(long, value_name = "X,Y,R,ZMIN,ZMAX", value_delimiter = ',')]
    pub cylinder: Option<Vec<f64>>,
    /// Also write every particle as DIR/particle_<label>.stl.
    #[arg(long)]
    pub stl_dir: Option<PathBuf>,
    #[command(flatten)]
    pub raw: RawArgs,
}

// The arguments of `tomomesh compare` (its help is the variant's).
#[derive(clap::Args)]
pub struct CompareArgs {
    /// The reference mesh.
    pub a: PathBuf,
    /// The mesh held against it.
    pub b: PathBuf,
    /// Also write the comparison as JSON (keys `matched_fraction`,
    /// `aggregate_fraction_a`, `aggregate_fraction_b`, `interface_hausdorff_mm`, ...).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Edge of the common grid's cells in mm [default: longest side / 160].
    #[arg(long)]
    pub grid_step: Option<f64>,
    /// Least IoU for a 1:1 match [default: 0.5].
    #[arg(long, default_value_t = 0.5)]
    pub min_iou: f64,
    /// What a particle is: each non-matrix region, each connected piece of one,
    /// or auto (pieces when a mesh has a single aggregate region).
    #[arg(long, value_enum, default_value = "auto")]
    pub particles: ParticlesArg,
    /// Multiply B's coordinates by this: 1000 for a mesh in metres, the voxel
    /// size in mm for one in voxel units (a GIBBON mesh) [default: 1].
    #[arg(long, default_value_t = 1.0)]
    pub scale_b: f64,
    /// Then add this to B's coordinates, in mm: X,Y,Z [default: 0,0,0].
    #[arg(long, value_delimiter = ',')]
    pub offset_b: Option<Vec<f64>>,
}

/// Imaging and labelling parameters shared by `mesh` and `label`. A flag given here
/// wins over the same key in `--config`; keys in neither take the defaults.
#[derive(clap::Args)]
pub struct ImagingArgs {
    /// TOML file with the job's parameters (`tomomesh config` prints every key).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Start from a published workflow's parameters instead of the defaults:
    /// seed-workflow1 (MATLAB/GIBBON + TetGen) or seed-workflow2 (PyVista + Gmsh);
    /// flags still win. `tomomesh config --preset NAME` prints it.
    #[arg(long, conflicts_with = "config")]
    pub preset: Option<String>,
    /// Voxel edge in mm; overrides the file's metadata.
    #[arg(long)]
    pub voxel_size: Option<f64>,
    /// Aggregate/mortar threshold: auto (from the phases inside the sample, see
    /// --phases) or a grey value [default: auto].
    #[arg(long)]
    pub threshold: Option<String>,
    /// How the scan was made: neutron (aggregates darker than the paste) or xray
    /// (denser aggregates or grains brighter); sets the polarity [default: inferred].
    #[arg(long, value_enum)]
    pub modality: Option<ModalityArg>,
    /// Aggregates darker (neutrons) or brighter (x-rays) than mortar, or auto
    /// (inferred: the phase that forms separate bodies, and reported) [default:
    /// from --modality, else auto].
    #[arg(long, value_enum)]
    pub polarity: Option<PolarityArg>,
    /// Particles with a smaller equivalent-sphere radius (mm) become matrix [default: 3 voxels].
    #[arg(long)]
    pub sieve_radius: Option<f64>,
    /// Also sieve particles smaller than this volume in mm^3 [default: 0].
    #[arg(long)]
    pub sieve_volume: Option<f64>,
    /// Open every particle with a ball of this radius in mm, cutting off thin
    /// appendages and grains attached to larger ones [default: 0, none].
    #[arg(long)]
    pub open_radius: Option<f64>,
    /// Close every particle by a ball of this radius in mm (fills notches and cracks
    /// narrower than the ball; makes no new contact) [default: 0, none].
    #[arg(long)]
    pub close_radius: Option<f64>,
    /// Passes of a 3x3x3 majority vote of the labels (despeckle): removes specks and
    /// spurs, fills pinholes, never erases a particle [default: 0, none].
    #[arg(long)]
    pub despeckle: Option<usize>,
    /// Leave at least this many voxels of matrix between any two particles; the
    /// smaller one gives way [default: 0, none].
    #[arg(long)]
    pub min_gap: Option<usize>,
    /// Pores (air voids) inside the sample: part of the matrix, holes in the mesh
    /// (each bounded by faces tagged pore_<label>), or regions of their own
    /// (pore_<label>) [default: matrix].
    #[arg(long, value_enum)]
    pub pores: Option<PoresArg>,
    /// With --pores void or region: pores with a smaller equivalent-sphere radius
    /// (mm) stay matrix [default: 3 voxels].
    #[arg(long)]
    pub pore_min_radius: Option<f64>,
    /// Denoising: edge-preserving diffusion guided by a Gaussian (its strength set
    /// from the noise measured in the mortar), or the Gaussian alone [default: diffusion].
    #[arg(long, value_enum)]
    pub denoise: Option<DenoiseArg>,
    /// Gaussian sigma in voxels: the diffusion's guide, or the denoising itself with
    /// --denoise gaussian; 0 for none [default: 1].
    #[arg(long)]
    pub denoise_sigma: Option<f64>,
    /// How far the diffusion smooths within a phase, as a Gaussian sigma in voxels;
    /// raise it when the run warns of a low contrast-to-noise ratio [default: 1.5].
    #[arg(long)]
    pub diffusion_sigma: Option<f64>,
    /// Phases inside the sample: pores, mortar and aggregates as a mixture model
    /// (boundaries at half contrast, particles grown from confident seeds), or
    /// Otsu's two classes [default: mixture].
    #[arg(long, value_enum)]
    pub phases: Option<PhasesArg>,
    /// 3D median filter radius in voxels before the Gaussian, 0 for none [default: 0].
    #[arg(long)]
    pub median_radius: Option<usize>,
    /// Particle extent from the scan smoothed with this sigma in voxels (0: the raw
    /// scan, or the denoised one when the raw is too noisy, at a level corrected for
    /// curvature; "none": keep the denoised extent) [default: 0].
    #[arg(long)]
    pub refine_sigma: Option<String>,
    /// Watershed depth in mm: touching particles stay apart if both rise this much
    /// above their contact on the distance map [default: half a voxel].
    #[arg(long)]
    pub watershed_h: Option<f64>,
    /// Watershed neck rule: touching particles also stay apart where the neck
    /// between them is narrower than this fraction of the smaller one's inscribed
    /// radius, e.g. 0.6 [default: 0, off].
    #[arg(long)]
    pub neck_ratio: Option<f64>,
    /// Plain connected components: touching particles stay one.
    #[arg(long, conflicts_with_all = ["watershed_h", "neck_ratio"])]
    pub no_watershed: bool,
    /// The shape fitted to the sample: the cylinder or the box that covers it
    /// better, or the one named [default: auto].
    #[arg(long, value_enum)]
    pub sample_shape: Option<ShapeArg>,
    /// The sample cylinder in mm instead of fitting it: X,Y,RADIUS,ZMIN,ZMAX.
    #[arg(long, value_name = "X,Y,R,ZMIN,ZMAX", value_delimiter = ',', conflicts_with_all = ["sample_shape", "sample_box"])]
    pub cylinder: Option<Vec<f64>>,
    /// The sample box in mm instead of fitting it: XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX.
    #[arg(
        long = "box",
        value_name = "X0,X1,Y0,Y1,Z0,Z1",
        value_delimiter = ',',
        conflicts_with = "sample_shape"
    )]
    pub sample_box: Option<Vec<f64>>,
    /// Keep a homogeneous container wall found around the sample as part of it.
    #[arg(long)]
    pub keep_container: bool,
    /// Removed from the sample's sides, in mm (e.g. a container wall the fit did
    /// not find) [default: 0].
    #[arg(long)]
    pub sample_margin: Option<f64>,
    /// Do not correct cupping and the blurred rim before thresholding.
    #[arg(long)]
    pub no_flatten: bool,
}

/// How the surface is remeshed (`[surface.remesh]`): graded (the default) with
/// these sizes, uniformly to one edge length, or not at all.
#[derive(clap::Args)]
pub struct RemeshArgs {
    /// Remesh the surface uniformly to this edge length in mm (CGAL isotropic
    /// remeshing, junction curves kept) instead of to graded sizes.
    #[arg(long, conflicts_with = "no_remesh")]
    pub edge_length: Option<f64>,
    /// Keep one surface vertex per voxel corner (no remeshing): meshes several
    /// times larger.
    #[arg(long)]
    pub no_remesh: bool,
    /// Graded remeshing (the default) with sizes up to MM, down to MM / 4 near
    /// junction curves, thin gaps between particles and high curvature
    /// (`max_size_mm`, `min_size_mm`) [default: four voxels].
    #[arg(long, value_name = "MM", conflicts_with_all = ["edge_length", "no_remesh"])]
    pub size: Option<f64>,
    /// Graded remeshing: the smallest edge in mm [default: one voxel, or --size / 4].
    #[arg(long, value_name = "MM", conflicts_with_all = ["edge_length", "no_remesh"])]
    pub min_size: Option<f64>,
    /// Graded remeshing: the largest edge in mm [default: four voxels, or --size].
    #[arg(long, value_name = "MM", conflicts_with_all = ["edge_length", "no_remesh"])]
    pub max_size: Option<f64>,
    /// Graded remeshing: the largest growth of the size per mm along the surface
    /// [default: 0.3].
    #[arg(long, conflicts_with_all = ["edge_length", "no_remesh"])]
    pub grading: Option<f64>,
}

#[derive(clap::Args)]
pub struct RawArgs {
    /// Raw files: dimensions as Z,Y,X (slices, rows, columns).
    #[arg(long, value_name = "Z,Y,X", value_delimiter = ',')]
    pub dims: Option<Vec<usize>>,
    /// Raw files: sample type u8, u16 or f32.
    #[arg(long)]
    pub dtype: Option<String>,
    /// Raw files: byte order little or big.
    #[arg(long, default_value = "little")]
    pub endian: String,
    /// Raw files: bytes to skip before the data.
    #[arg(long, default_value_t = 0)]
    pub header_bytes: u64,
}

#[derive(clap::Args)]
pub struct SweepArgs {
    /// Number of random cases.
    #[arg(long, default_value_t = 100)]
    pub cases: usize,
    /// Seed of the cases (the same seed gives the same cases).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Smallest phantom edge in voxels.
    #[arg(long, default_value_t = 48)]
    pub min_size: usize,
    /// Largest phantom edge in voxels.
    #[arg(long, default_value_t = 160)]
    pub max_size: usize,
    /// Seconds each command (phantom, mesh) may take before it counts as hung.
    #[arg(long, default_value_t = 900)]
    pub timeout: u64,
    /// Folder for the cases' files [default: a temporary folder, removed when
    /// every case meshed].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep every case's files, not only the failed ones'.
    #[arg(long)]
    pub keep: bool,
}
