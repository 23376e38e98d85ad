//! The `tomomesh` command line: parses, makes one library call per command, prints,
//! and maps errors to the documented exit codes.

mod arg_values;
mod args;
mod commands;
mod config;
mod print;
mod progress;
mod sweep;

use clap::Parser;

use tomomesh::error::{Error, Result};
use tomomesh::phantom::PhantomOptions;
use tomomesh::pipeline::{self, Job, ScanSource};

use args::{Cli, Command};

/// Job-file keys as the library's messages name them, and the flag that sets each.
const FLAGS: &[(&str, &str)] = &[
    ("`voxel_size`", "--voxel-size"),
    ("`dims`", "--dims"),
    ("`dtype`", "--dtype"),
    ("`endian`", "--endian"),
    ("`header_bytes`", "--header-bytes"),
    ("`size`", "--size"),
    ("`container_wall_vox`", "--container-wall"),
    ("`container_gap_vox`", "--container-gap"),
    ("`container_grey`", "--container-grey"),
    ("`aggregate_contrast`", "--contrast"),
    ("`noise_correlation_vox`", "--noise-correlation"),
    ("`noise`", "--noise"),
    ("`downscale`", "--downscale"),
    ("`grey_downscale`", "--grey-downscale"),
    ("`surface.smoothing`", "--smooth"),
    ("`surface.iterations`", "--iterations"),
    ("`surface.strength`", "--strength"),
    ("`surface.remesh.edge_length_mm`", "--edge-length"),
    ("`surface.remesh.sizing.min_size_mm`", "--min-size"),
    ("`surface.remesh.sizing.max_size_mm`", "--max-size"),
    ("`mesh.max_tet_volume`", "--max-tet-volume"),
    ("`export.order`", "--order"),
    ("`export.cohesive`", "--cohesive"),
    ("`surface.itz_thickness_mm`", "--itz"),
    ("`imaging.sample_margin_mm`", "--sample-margin"),
    ("`imaging.threshold`", "--threshold"),
    ("`imaging.denoise_sigma_vox`", "--denoise-sigma"),
    ("`imaging.diffusion_sigma_vox`", "--diffusion-sigma"),
    ("`imaging.refine_sigma_vox`", "--refine-sigma"),
    ("`imaging.median_radius_vox`", "--median-radius"),
    ("`labelling.sieve_radius_mm`", "--sieve-radius"),
    ("`labelling.sieve_volume_mm3`", "--sieve-volume"),
    ("`labelling.opening_radius_mm`", "--open-radius"),
    ("`labelling.closing_radius_mm`", "--close-radius"),
    ("`labelling.pore_min_radius_mm`", "--pore-min-radius"),
    ("`labelling.despeckle_passes`", "--despeckle"),
    ("`labelling.min_gap_vox`", "--min-gap"),
    ("`labelling.separation.h_mm`", "--watershed-h"),
    ("`imaging.polarity`", "--polarity"),
    ("`labelling.neck_ratio`", "--neck-ratio"),
];

/// The error as the command line shows it: with flags where the library names keys
/// that have one.
fn message(e: &Error) -> String {
    FLAGS
        .iter()
        .fold(e.to_string(), |text, (key, flag)| text.replace(key, flag))
}

/// Runs the CLI and returns the process exit code.
pub fn run() -> i32 {
    // Ctrl-C, SIGTERM or a closed terminal stop the run with nothing left behind.
    tomomesh::shared::stop_cleanly_on_signals();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                tomomesh::error::code::PARAMETER
            } else {
                0
            };
        }
    };
    if let Command::Run {
        job,
        scan,
        out,
        quiet,
    } = cli.command
    {
        // A job file's errors name its keys, not the flags.
        return commands::run_job(&job, scan, out, quiet).unwrap_or_else(|e| {
            eprintln!("error: {e}");
            e.code()
        });
    }
    match dispatch(cli.command) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            e.code()
        }
    }
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Info { file, raw } => {
            print::info(&pipeline::describe_scan(&file, &raw.read_options()?)?);
            Ok(())
        }
        Command::Phantom(args) => commands::phantom(args),
        Command::Demo { out, size, seed } => {
            let run = pipeline::run_demo(
                &out,
                &PhantomOptions {
                    size,
                    seed,
                    ..PhantomOptions::default()
                },
            )?;
            print::demo(&run, size);
            Ok(())
        }
        Command::Config { preset, job } => commands::print_config(preset, job),
        Command::Run { .. } => unreachable!("run returns its own exit code"),
        Command::Gather { summaries, out } => {
            print::batch(&pipeline::gather(&summaries, &out)?);
            Ok(())
        }
        Command::Report { summary, output } => {
            let html = output.unwrap_or_else(|| summary.with_extension("html"));
            pipeline::report_file(&summary, &html)?;
            println!("wrote {}", html.display());
            Ok(())
        }
        Command::Mesh(args) => commands::mesh(args),
        Command::Surface(args) => commands::surface(args),
        Command::Compare(args) => commands::compare(args),
        Command::Sweep(args) => sweep::sweep(args),
        Command::Label {
            scan,
            output,
            imaging,
            raw,
        } => {
            let source = ScanSource {
                path: scan,
                read: raw.read_options()?,
                voxel_size: imaging.voxel_size,
            };
            let run = Job::new(imaging.config()?)?.label_file(&source, &output)?;
            print::label(&run, &output);
            Ok(())
        }
    }
}
