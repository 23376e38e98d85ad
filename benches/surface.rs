//! Surface-stage throughput on labelled phantoms: extraction in Mvox/s and every
//! step of the stage: smoothed only, remeshed uniformly to two voxel edges
//! and with the defaults (graded sizes). Prints a table; no timing
//! assertions.
//!
//! `cargo bench --bench surface -- [SIZE ...]` (default 256)

use std::time::Instant;

use tomomesh::phantom::{generate, PhantomOptions};
use tomomesh::pipeline::{Job, JobConfig};
use tomomesh::surface::cgal::Cgal;
use tomomesh::surface::{RemeshOptions, SurfaceOptions};

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() { vec![256] } else { sizes };
    println!(
        "machine: {} threads; surface stage, Taubin x10 (defaults)",
        rayon::current_num_threads()
    );
    for size in sizes {
        let p = generate(&PhantomOptions {
            size,
            seed: 1,
            ..PhantomOptions::default()
        })
        .expect("phantom");
        let scan = tomomesh::model::Volume::new(p.scan.grid, p.scan.data.mapv(f32::from));
        let mut config = JobConfig::default();
        config.labelling.sieve_radius_mm = Some(p.truth.sieve_radius_mm);
        let labelling = Job::new(config).unwrap().label(&scan).expect("labelling");
        let voxel = labelling.labels.grid.spacing[0];
        for (name, remesh) in [
            ("smoothed, not remeshed", RemeshOptions::off()),
            (
                "uniform remeshing to 2 voxels",
                RemeshOptions::uniform(2.0 * voxel),
            ),
            ("defaults: graded sizes", RemeshOptions::default()),
        ] {
            let options = SurfaceOptions {
                remesh,
                ..SurfaceOptions::default()
            };
            let start = Instant::now();
            let (complex, report) = tomomesh::surface::build(
                &labelling.labels,
                Some(labelling.report.imaging.sample),
                &options,
                &Cgal,
            )
            .expect("surface");
            let total = start.elapsed().as_secs_f64();
            let mvox = (size * size * size) as f64 / 1e6;
            println!(
                "\n{size}^3 ({mvox:.1} Mvox), {} particles, {name}: {} vertices, {} triangles",
                labelling.measures.particles.len(),
                complex.vertices.len(),
                complex.triangles.len()
            );
            println!("| step | s | Mvox/s |");
            println!("|---|---:|---:|");
            for (step, s) in &report.seconds {
                println!("| {step} | {s:.3} | {:.0} |", mvox / s);
            }
            println!("| whole surface stage | {total:.3} | {:.0} |", mvox / total);
            println!(
                "largest move {:.2} voxel, particle volumes within {:.3} %, {} vertices backed off",
                report.smoothing.max_displacement_vox,
                100.0 * report.smoothing.max_particle_volume_error,
                report.smoothing.backed_off_vertices
            );
            if let Some(r) = &report.remesh {
                println!(
                    "remeshing: {} -> {} triangles, {} of {} patches kept smoothed, failed: {:?}",
                    r.triangles_before,
                    r.triangles_after,
                    r.patches_kept_smoothed,
                    r.patches,
                    r.failed
                );
            }
        }
    }
}
