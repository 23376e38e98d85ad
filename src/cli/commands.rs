//! What the long subcommands do with their arguments.

use std::sync::Arc;
use std::time::Instant;

use tomomesh::error::{Error, Result};
use tomomesh::imageops::SampleSpec;
use tomomesh::phantom::{ImageFormation, PhantomOptions};
use tomomesh::pipeline::{self, Job, JobConfig, ScanSource};
use tomomesh::surface::Smoothing;

use super::args::{
    CompareArgs, MeshArgs, ParticlesArg, PhantomArgs, SampleArg, SmoothArg, SurfaceArgs,
};
use super::progress::StageProgress;
use super::{config, print};

/// `tomomesh config`: the defaults as a job file, or a preset's file.
pub(super) fn print_config(preset: Option<String>, job: bool) -> Result<()> {
    if job {
        print::print_out(&pipeline::JobFile::template());
        return Ok(());
    }
    if let Some(name) = preset {
        JobConfig::preset(&name)?;
        let (_, text) = pipeline::PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .expect("checked");
        print::print_out(text);
        return Ok(());
    }
    print::print_out(&format!(
            "# tomomesh job parameters with their defaults (lengths in mm), for --config.\n\
             # [imaging] threshold: \"auto\" or a grey value; modality: \"neutron\" or \"xray\" (sets the polarity);\n\
             #   polarity: \"dark\" or \"bright\" (omit both to infer);\n\
             #   denoise: \"diffusion\" or \"gaussian\"; phases: \"mixture\" or \"otsu\";\n\
             #   sample: \"fit\" (cylinder or box), \"fit_cylinder\", \"fit_box\",\n\
             #   {{ cylinder = {{ centre = [x, y], radius = r, z_min = a, z_max = b }} }} or {{ box = {{ min = [x, y, z], max = [x, y, z] }} }};\n\
             # [labelling] sieve_radius_mm: omit for 3 voxels; separation: \"components\" or {{ watershed = {{ h_mm = 0.1 }} }};\n\
             # [surface] smoothing: \"taubin\", \"hc\", \"laplace\" or \"none\";\n\
             #   [surface.remesh] mode: \"graded\" (default), \"uniform\" (with edge_length_mm) or \"off\" (voxel-scale surfaces);\n\
             #   [surface.remesh.sizing] (graded only): min_size_mm, max_size_mm (omit: 1 and 4 voxels), grading, chord_error_vox;\n\
             #   itz_thickness_mm: omit for no interfacial transition zone;\n\
             # [mesh] max_tet_volume: omit for no bound (tets grow away from the surfaces);\n\
             # [export] formats: any of \"msh22\", \"msh41\", \"msh41b\", \"vtu\", \"inp\", \"mesh\", \"xdmf\", \"dem\", \"stl\", \"ply\".\n{}",
            JobConfig::default().to_toml()
        ));
    Ok(())
}

/// `tomomesh run JOB.toml`: the exit code of its first failed scan, 0 if none.
pub(super) fn run_job(
    path: &std::path::Path,
    scan: Option<std::path::PathBuf>,
    out: Option<std::path::PathBuf>,
    quiet: bool,
) -> Result<i32> {
    if let (None, Some(dir)) = (&scan, &out) {
        return Err(tomomesh::error::Error::parameter(
            format!("--out {} without --scan", dir.display()),
            "give --scan with --out (one scan into that folder), or set `output.dir` in the job file",
        ));
    }
    let file = pipeline::JobFile::read_for_scan(path, scan, out)?;
    let (job, progress) = with_progress(file.job()?, quiet);
    let count = file.scans.len();
    let summary = file.run(&job, |event| match event {
        pipeline::RunEvent::Starting { index, scan } => {
            if file.batch {
                print::print_out(&format!(
                    "== scan {} of {count}: {}\n",
                    index + 1,
                    scan.scan.display()
                ));
            }
            if let Some(p) = &progress {
                p.start();
            }
        }
        pipeline::RunEvent::Finished { run, .. } => {
            if let Some(p) = &progress {
                p.finish();
            }
            match run {
                Ok(run) => print::mesh(run),
                Err(e) => {
                    // A single scan's error is the run's, printed once by the caller.
                    if file.batch {
                        eprintln!("error: {e}");
                    }
                }
            }
        }
    })?;
    if file.batch {
        print::batch(&summary);
    }
    Ok(summary.exit_code())
}

/// `job` telling a [`StageProgress`] (none with `quiet`), and that progress.
fn with_progress(job: Job, quiet: bool) -> (Job, Option<Arc<StageProgress>>) {
    match StageProgress::new(quiet).map(Arc::new) {
        Some(p) => (job.with_progress(p.clone()), Some(p)),
        None => (job, None),
    }
}

/// `tomomesh phantom`.
pub(super) fn phantom(args: PhantomArgs) -> Result<()> {
    let PhantomArgs {
        size,
        seed,
        out,
        xray,
        voxel_size,
        no_air_caps,
        granular,
        container_wall,
        container_gap,
        container_grey,
        contrast,
        noise,
        noise_correlation,
        pores,
        pore_diameter,
        blur,
        supersample,
        texture,
        cupping,
        rings,
    } = args;
    let start = Instant::now();
    let pore_diameter_vox = match pore_diameter.as_deref() {
        None => None,
        Some(&[lo, hi]) if 0.0 < lo && lo <= hi => Some([lo, hi]),
        Some(other) => {
            return Err(Error::parameter(
                format!("--pore-diameter {other:?} is not MIN,MAX voxels"),
                "give two diameters in voxels, the smaller first: --pore-diameter 4,8",
            ))
        }
    };
    let p = tomomesh::phantom::generate(&PhantomOptions {
        size,
        seed,
        xray,
        voxel_size,
        air_caps: !no_air_caps && !granular,
        granular,
        container_wall_vox: container_wall,
        container_gap_vox: container_gap,
        container_grey,
        aggregate_contrast: contrast,
        noise,
        noise_correlation_vox: noise_correlation,
        pore_count: if granular { 0 } else { pores },
        pore_diameter_vox,
        formation: ImageFormation {
            blur_vox: blur,
            supersample: supersample.unwrap_or(0),
            texture,
            cupping,
            rings,
        },
    })?;
    pipeline::write_phantom(&p, &out)?;
    print::phantom(&p.truth, size, &out, start.elapsed().as_secs_f64());
    Ok(())
}

/// `tomomesh mesh`.
pub(super) fn mesh(args: MeshArgs) -> Result<()> {
    let MeshArgs {
        scan,
        output,
        imaging,
        downscale,
        max_tet_volume,
        format,
        order,
        clumps,
        cohesive,
        itz,
        gmsh_unique_ids,
        grey_downscale,
        remesh,
        raw,
        quiet,
    } = args;
    let mut config = imaging.config()?;
    if !format.is_empty() {
        config.export.formats = config::mesh_formats(&format)?;
    }
    if let Some(order) = order {
        config.export.order = order;
    }
    if let Some(c) = cohesive {
        config.export.cohesive = c.faces();
    }
    if gmsh_unique_ids {
        config.export.gmsh_unique_ids = true;
    }
    if itz.is_some() {
        config.surface.itz_thickness_mm = itz;
    }
    if let Some(n) = clumps {
        config.export.clump_spheres = n;
        if n > 0
            && !config
                .export
                .formats
                .contains(&tomomesh::export::MeshFormat::Dem)
        {
            config
                .export
                .formats
                .push(tomomesh::export::MeshFormat::Dem);
        }
    }
    config.surface.remesh = remesh.remesh(&config.surface.remesh)?;
    if let Some(g) = grey_downscale {
        config.grey_downscale = g;
    }
    if let Some(d) = downscale {
        config.downscale = d;
    }
    if max_tet_volume.is_some() {
        config.mesh.max_tet_volume = max_tet_volume;
    }
    let source = ScanSource {
        path: scan,
        read: raw.read_options()?,
        voxel_size: imaging.voxel_size,
    };
    let (job, progress) = with_progress(Job::new(config)?, quiet);
    let run = job.mesh_file(&source, &output);
    if let Some(p) = &progress {
        p.finish();
    }
    print::mesh(&run?);
    Ok(())
}

/// `tomomesh surface`.
pub(super) fn surface(args: SurfaceArgs) -> Result<()> {
    let SurfaceArgs {
        labels,
        output,
        config,
        voxel_size,
        smooth,
        iterations,
        strength,
        remesh,
        sample,
        cylinder,
        stl_dir,
        raw,
    } = args;
    let mut job = match &config {
        Some(path) => JobConfig::from_file(path)?,
        None => JobConfig::default(),
    };
    let options = &mut job.surface;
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
    options.remesh = remesh.remesh(&options.remesh)?;
    let cylinder = cylinder
        .as_deref()
        .map(config::parse_cylinder)
        .transpose()?;
    let sample = match (sample, cylinder) {
        (SampleArg::Cylinder, Some(c)) => Some(SampleSpec::Cylinder(c)),
        (_, Some(_)) => {
            return Err(Error::parameter(
                "--cylinder goes with --sample cylinder",
                "drop --sample, or --cylinder",
            ))
        }
        (SampleArg::Cylinder, None) => Some(SampleSpec::FitCylinder),
        (SampleArg::Box, None) => Some(SampleSpec::FitBox),
        (SampleArg::None, None) => None,
    };
    let source = ScanSource {
        path: labels,
        read: raw.read_options()?,
        voxel_size,
    };
    let run = Job::new(job)?.surface_file(&source, sample, &output, stl_dir.as_deref())?;
    print::surface(&run, stl_dir.as_deref());
    Ok(())
}

/// `tomomesh compare`.
pub(super) fn compare(args: CompareArgs) -> Result<()> {
    let CompareArgs {
        a,
        b,
        output,
        grid_step,
        min_iou,
        particles,
        scale_b,
        offset_b,
    } = args;
    let offset = offset_b.unwrap_or_else(|| vec![0.0; 3]);
    let [x, y, z] = offset[..] else {
        return Err(Error::parameter(
            format!("--offset-b takes three numbers, got {}", offset.len()),
            "pass --offset-b X,Y,Z in mm",
        ));
    };
    let options = tomomesh::report::CompareOptions {
        grid_step_mm: grid_step,
        min_iou,
        split: match particles {
            ParticlesArg::Auto => tomomesh::report::ParticleSplit::Auto,
            ParticlesArg::Regions => tomomesh::report::ParticleSplit::Regions,
            ParticlesArg::Components => tomomesh::report::ParticleSplit::Components,
        },
        scale_b,
        offset_b_mm: [x, y, z],
    };
    let c = pipeline::compare_files(&a, &b, &options, output.as_deref())?;
    print::compare(&c, &a, &b, output.as_deref());
    Ok(())
}
