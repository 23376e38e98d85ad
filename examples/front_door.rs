//! The README's library example: the front door, `Job`, in memory and on files.
//!
//! `cargo run --release --example front_door` in a folder with a `scan.tif` that
//! carries its voxel size (e.g. from `tomomesh phantom`).

use tomomesh::pipeline::{Job, JobConfig, ScanSource};

fn main() -> tomomesh::Result<()> {
    let mut config = JobConfig::default();
    config.labelling.sieve_radius_mm = Some(1.5);
    config.surface.remesh = tomomesh::surface::RemeshOptions::uniform(0.75);
    let job = Job::new(config)?;
    // In memory: a Volume<f32> with its grid (spacing in mm) to labels, surface and tets.
    let scan = tomomesh::io::read_volume("scan.tif".as_ref(), &Default::default())?;
    let volume = tomomesh::model::Volume::new(scan.grid(None)?, scan.data.into_f32());
    let labelled = job.label(&volume)?; // imaging and labelling only
    println!("{} particles", labelled.measures.particles.len());
    let out = job.run_owned(volume)?; // the whole chain; out.mesh is a TetMesh
    println!(
        "{} tets, {} regions",
        out.mesh.tets.len(),
        out.summary.regions
    );
    // On files, as `tomomesh mesh` does: mesh.msh, mesh.vtu, mesh_faces.vtu and mesh.json.
    job.mesh_file(&ScanSource::new("scan.tif"), "mesh.msh".as_ref())?;
    Ok(())
}
