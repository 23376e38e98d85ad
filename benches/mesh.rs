//! Meshing on phantoms: time per step, tets, dihedral angles, the share of tets at
//! 20 degrees or more, and per-particle volume errors, for the defaults and for
//! other surface sizes (uniform and graded) and TetGen settings side by side. Prints a table; no timing
//! assertions.
//!
//! `cargo bench --bench mesh -- [SIZE ...]` (default 128)

use std::time::Instant;

use tomomesh::phantom::{generate, PhantomOptions};
use tomomesh::pipeline::{Job, JobConfig};
use tomomesh::surface::{RemeshOptions, SizingOptions};

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() { vec![128] } else { sizes };
    println!(
        "| phantom | variant | surface s | TetGen s | sliver removal s | total s | tets | dihedral min..max | >= 20 deg | < 10 deg | particle volume error median / worst |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for size in sizes {
        let p = generate(&PhantomOptions {
            size,
            seed: 1,
            ..PhantomOptions::default()
        })
        .expect("phantom");
        let scan = tomomesh::model::Volume::new(p.scan.grid, p.scan.data.mapv(f32::from));
        let voxel = p.scan.grid.spacing[0];
        let regular_tet = |edge: f64| edge.powi(3) / (6.0 * 2f64.sqrt());
        let base = || {
            let mut c = JobConfig::default();
            c.labelling.sieve_radius_mm = Some(p.truth.sieve_radius_mm);
            c
        };
        let mut variants: Vec<(String, JobConfig)> = vec![("defaults".into(), base())];
        let mut c = base();
        c.mesh.improve.passes = 0;
        variants.push(("defaults without sliver removal".into(), c));
        let mut c = base();
        c.mesh.improve.slide_surface_vertices = false;
        c.mesh.improve.bound_passes = 0;
        variants.push(("sliver removal with surface vertices held".into(), c));
        for vox in [1.0, 2.0, 4.0] {
            let mut c = base();
            c.surface.remesh = RemeshOptions::uniform(vox * voxel);
            variants.push((format!("uniform surface edges {vox} voxels"), c));
        }
        for vox in [1.0, 2.0, 4.0, 8.0] {
            let mut c = base();
            c.surface.remesh = RemeshOptions::graded(SizingOptions::from_size(vox * voxel));
            variants.push((format!("graded, --size {vox} voxels"), c));
        }
        let mut c = base();
        c.surface.remesh = RemeshOptions::off();
        c.mesh.max_tet_volume = Some(regular_tet(3.0 * voxel));
        c.mesh.improve.passes = 0;
        variants.push(("voxel-scale surface (-Y, -a of 3 voxels)".into(), c));
        let mut c = base();
        c.surface.remesh = RemeshOptions::off();
        c.mesh.max_radius_edge_ratio = 1.2;
        c.mesh.min_dihedral_deg = 0.0;
        c.mesh.max_tet_volume = Some(regular_tet(3.0 * voxel));
        c.mesh.improve.passes = 0;
        variants.push(("seed workflow's TetGen -pq1.2AaY".into(), c));
        for (name, config) in variants {
            let start = Instant::now();
            let out = match Job::new(config).and_then(|job| job.run(&scan)) {
                Ok(out) => out,
                Err(e) => {
                    println!("| {size}^3 | {name} | failed: {e} |");
                    continue;
                }
            };
            let total = start.elapsed().as_secs_f64();
            let s = &out.summary;
            let time = |stage: &str| {
                s.timings
                    .iter()
                    .filter(|t| t.stage.starts_with(stage))
                    .map(|t| t.seconds)
                    .sum::<f64>()
            };
            let q = &s.quality;
            println!(
                "| {size}^3 | {name} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {:.2}..{:.2} | {:.2} % | {} | {:.3} % / {:.3} % |",
                time("surface"),
                time("tetrahedralization"),
                time("sliver removal"),
                total,
                s.tets,
                q.min_dihedral_deg,
                q.max_dihedral_deg,
                100.0 * q.share_min_dihedral_at_least_20,
                q.tets_below_10_deg,
                100.0 * s.particle_volume_errors.median,
                100.0 * s.particle_volume_errors.worst
            );
        }
    }
}
