//! Shared fixtures: small phantoms made once per test binary.
#![allow(dead_code)]

use std::sync::OnceLock;

use tomomesh::model::Volume;
use tomomesh::phantom::{generate, Phantom, PhantomOptions};
use tomomesh::pipeline::{Job, JobConfig, Labelled, MeshOutput};

pub fn phantom(size: usize, seed: u64, xray: bool) -> Phantom {
    generate(&PhantomOptions {
        size,
        seed,
        xray,
        ..PhantomOptions::default()
    })
    .expect("phantom")
}

pub fn grey(p: &Phantom) -> Volume<f32> {
    Volume::new(p.scan.grid, p.scan.data.mapv(f32::from))
}

/// The default job, sieved at the phantom's sieve radius.
pub fn job_for(p: &Phantom) -> JobConfig {
    let mut config = JobConfig::default();
    config.labelling.sieve_radius_mm = Some(p.truth.sieve_radius_mm);
    config
}

/// The whole job on a grey scan.
pub fn run_mesh_job(scan: &Volume<f32>, config: &JobConfig) -> tomomesh::Result<MeshOutput> {
    Job::new(config.clone())?.run(scan)
}

/// Imaging and labelling of a grey scan.
pub fn label_scan(scan: &Volume<f32>, config: &JobConfig) -> tomomesh::Result<Labelled> {
    Job::new(config.clone())?.label(scan)
}

/// The neutron-contrast 64^3 phantom and its mesh, shared by the tests of a binary.
pub fn neutron_case() -> &'static (Phantom, MeshOutput) {
    static CASE: OnceLock<(Phantom, MeshOutput)> = OnceLock::new();
    CASE.get_or_init(|| {
        let p = phantom(64, 7, false);
        let out = run_mesh_job(&grey(&p), &job_for(&p)).expect("mesh job");
        (p, out)
    })
}

pub fn xray_case() -> &'static (Phantom, MeshOutput) {
    static CASE: OnceLock<(Phantom, MeshOutput)> = OnceLock::new();
    CASE.get_or_init(|| {
        let p = phantom(64, 11, true);
        let out = run_mesh_job(&grey(&p), &job_for(&p)).expect("mesh job");
        (p, out)
    })
}
