//! Shared fixtures: small phantoms made once per test binary.
#![allow(dead_code)]

use std::collections::{BTreeSet, HashMap};
use std::sync::OnceLock;

use tomomesh::model::{FaceTag, SampleFace, TetMesh};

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

/// Labels scored against the phantom's truth aggregates above the sieve size.
pub fn score_against_truth(
    p: &Phantom,
    labels: &ndarray::Array3<u32>,
) -> tomomesh::report::LabelMatch {
    let above: std::collections::HashSet<u32> = p
        .truth
        .aggregates
        .iter()
        .filter(|a| a.above_sieve)
        .map(|a| a.label)
        .collect();
    tomomesh::report::match_labels(&p.labels.data, labels, |r| above.contains(&r))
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

/// Faces of all tets, keyed by sorted vertices, with the regions of the tets using them.
pub fn tet_faces(mesh: &TetMesh) -> HashMap<[u32; 3], Vec<u32>> {
    let mut faces: HashMap<[u32; 3], Vec<u32>> = HashMap::new();
    for (t, &region) in mesh.tets.iter().zip(&mesh.tet_region) {
        for skip in 0..4 {
            let mut f = [0u32; 3];
            let mut k = 0;
            for (i, &v) in t.iter().enumerate() {
                if i != skip {
                    f[k] = v;
                    k += 1;
                }
            }
            f.sort_unstable();
            faces.entry(f).or_default().push(region);
        }
    }
    faces
}

/// Checks a mesh job's output: positive tets, every node used, conformal with the
/// tags its region pairs give, every particle a region, volumes, the quality bound,
/// outer vertices on the sample surface. Pores (labels from the summary's first
/// pore label) are regions like particles, or holes bounded by `pore_<p>` faces.
pub fn check_mesh(out: &MeshOutput, sample_volume: f64) {
    let mesh = &out.mesh;
    let first_pore = out
        .summary
        .labelling
        .labels
        .pores
        .as_ref()
        .map_or(u32::MAX, |p| p.first_label);
    let is_pore = |l: u32| l >= first_pore;
    let holes = out
        .summary
        .pores
        .as_ref()
        .is_some_and(|p| p.mode == tomomesh::labelling::PoreMode::Void);
    // No tet with non-positive volume.
    for t in 0..mesh.tets.len() {
        assert!(
            mesh.tet_volume(t) > 0.0,
            "tet {t} has volume {}",
            mesh.tet_volume(t)
        );
    }
    // Every node belongs to a tet: a node without an element makes a solver's
    // stiffness matrix singular.
    let mut used = vec![false; mesh.points.len()];
    for &v in mesh.tets.iter().flatten() {
        used[v as usize] = true;
    }
    let unused = used.iter().filter(|u| !**u).count();
    assert_eq!(unused, 0, "{unused} nodes are in no tet");
    // Conformal: every face is shared by exactly two tets, except the faces on the
    // sample boundary, which are exactly the boundary-tagged triangles.
    let faces = tet_faces(mesh);
    let mut tagged: HashMap<[u32; 3], FaceTag> = HashMap::new();
    for (f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let mut key = *f;
        key.sort_unstable();
        let tag = mesh
            .tags
            .face_tag(id)
            .unwrap_or_else(|| panic!("face tag id {id} has no name"));
        assert!(
            tagged.insert(key, tag).is_none(),
            "triangle {key:?} is tagged twice"
        );
    }
    for (key, regions) in &faces {
        assert!(
            regions.len() <= 2,
            "face {key:?} is shared by {} tets",
            regions.len()
        );
        let tag = tagged.get(key);
        if regions.len() == 1 {
            let tag = tag.unwrap_or_else(|| panic!("boundary face {key:?} has no tag"));
            match *tag {
                FaceTag::Top | FaceTag::Bottom | FaceTag::Lateral => assert_eq!(regions[0], 1),
                FaceTag::Cut(l, _) => assert_eq!(regions[0], l),
                // A hole's surface, with the matrix or a particle on its one side.
                FaceTag::Pore(p) if holes && is_pore(p) => {
                    assert!(
                        !is_pore(regions[0]),
                        "a hole's face in pore region {}",
                        regions[0]
                    )
                }
                other => panic!("boundary face {key:?} tagged {other:?}"),
            }
        } else if regions[0] != regions[1] {
            // A face between two regions is an interface with the matching tag.
            let mut pair = [regions[0], regions[1]];
            pair.sort_unstable();
            let expected = if pair[0] == 1 {
                FaceTag::Interface(pair[1])
            } else {
                FaceTag::Contact(pair[0], pair[1])
            };
            assert_eq!(
                tag,
                Some(&expected),
                "interface face {key:?} between regions {pair:?}"
            );
        } else {
            assert!(
                tag.is_none(),
                "face {key:?} inside region {} carries tag {tag:?}",
                regions[0]
            );
        }
    }
    // Every tagged triangle is a face of the mesh.
    assert!(tagged.keys().all(|k| faces.contains_key(k)));

    // Every particle that survived sieving is a region of its own, and so is every
    // pore unless pores are holes.
    let particles: BTreeSet<u32> = out
        .labels
        .data
        .iter()
        .copied()
        .filter(|&l| l >= 2 && !is_pore(l))
        .collect();
    let pores: BTreeSet<u32> = out
        .labels
        .data
        .iter()
        .copied()
        .filter(|&l| is_pore(l))
        .collect();
    let regions: BTreeSet<u32> = mesh
        .tet_region
        .iter()
        .copied()
        .filter(|&r| r >= 2 && !is_pore(r))
        .collect();
    let pore_regions: BTreeSet<u32> = mesh
        .tet_region
        .iter()
        .copied()
        .filter(|&r| is_pore(r))
        .collect();
    assert_eq!(particles, regions);
    if holes {
        assert!(pore_regions.is_empty(), "pore tets left: {pore_regions:?}");
    } else {
        assert_eq!(pores, pore_regions);
    }
    if let Some(p) = &out.summary.pores {
        assert_eq!((p.labelled, p.meshed), (pores.len(), pores.len()));
    }
    assert_eq!(out.summary.particles_in, particles.len());
    assert_eq!(out.summary.particles_meshed, particles.len());
    assert!(particles.len() >= 5, "only {} particles", particles.len());

    // Volumes: each region within 1 % of its voxel volume (the smoothed surface
    // keeps them), and the total within 3 % of the sample.
    for r in &out.summary.region_volumes {
        let rel = (r.mesh_volume_mm3 - r.voxel_volume_mm3).abs() / r.voxel_volume_mm3;
        assert!(
            rel < 0.01,
            "{}: mesh {} vs voxels {}",
            r.name,
            r.mesh_volume_mm3,
            r.voxel_volume_mm3
        );
    }
    let hole_volume: f64 = match &out.summary.pores {
        Some(p) if holes => p.volumes.iter().map(|v| v.mesh_volume_mm3).sum(),
        _ => 0.0,
    };
    let total = out.summary.mesh_volume_mm3 + hole_volume;
    assert!(
        (total / sample_volume - 1.0).abs() < 0.03,
        "mesh volume {total} vs sample {sample_volume}"
    );
    assert_eq!(out.summary.surface.self_intersections, 0);
    assert!(out.summary.surface.open_regions.is_empty());

    // Quality: the sliver removal leaves under a fifth of the tets it found below
    // 20 degrees, never lowers the worst angle, and 99 % of tets end up at 20 or more.
    let q = &out.summary.quality;
    let i = &out.summary.improvement;
    assert!(
        i.tets_below_target_after * 5 < i.tets_below_target_before,
        "{i:?}"
    );
    assert!(
        i.worst_quality_after_deg >= i.worst_quality_before_deg - 1e-9,
        "{i:?}"
    );
    assert!(q.share_min_dihedral_at_least_20 >= 0.99, "{q:?}");
    assert_eq!(q.non_positive_tets, 0);
    // The quality bound, on every tet: dihedral angles within 10..165 degrees.
    assert!(
        q.bound_met && q.min_dihedral_deg >= 10.0 && q.max_dihedral_deg <= 165.0,
        "dihedral {}..{}, {} tets below 10, {} above 165; worst {:?}",
        q.min_dihedral_deg,
        q.max_dihedral_deg,
        q.tets_below_10_deg,
        q.tets_above_165_deg,
        q.worst.first()
    );
    // The sliver removal slid outer vertices: they are still on the sample surface.
    let sample = mesh.sample.expect("the mesh knows its sample surface");
    let (z_lo, z_hi) = sample.z_range();
    let lateral_radius = sample.lateral_half_width();
    // Each on the part of it its tag names (a cut face's too).
    for (f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let tag = mesh.tags.face_tag(id).unwrap();
        let Some(part) = tag.sample_face() else {
            continue;
        };
        for &v in f {
            let p = mesh.points[v as usize];
            let off = match part {
                SampleFace::Top => (p[2] - z_hi).abs(),
                SampleFace::Bottom => (p[2] - z_lo).abs(),
                SampleFace::Lateral => sample.lateral_depth(p).abs(),
            };
            assert!(
                off < 1e-6 * lateral_radius,
                "vertex {v} of a {tag:?} face is {off} mm off the sample's {part:?}"
            );
        }
        let group = mesh.tags.group_of(id);
        assert_eq!(mesh.tags.face_name(group), Some(part.name()), "{tag:?}");
    }
    assert_boundary_groups_cover_the_sample(mesh);
    assert_eq!(
        q.min_dihedral_histogram.iter().sum::<u64>() as usize,
        mesh.tets.len()
    );
    // The report names the worst tet truly.
    let worst = &q.worst[0];
    let p = mesh.tets[worst.tet].map(|v| mesh.points[v as usize]);
    let (lo, _) = tomomesh::mesh::dihedral_range(p);
    assert!((lo - q.min_dihedral_deg).abs() < 1e-9 && worst.region == mesh.tet_region[worst.tet]);
    // Per-particle volume errors, as reported.
    let e = &out.summary.particle_volume_errors;
    assert!(
        e.median <= e.p90 && e.p90 <= e.worst && e.worst < 0.01,
        "{e:?}"
    );
    assert!(
        (out.summary.aggregate_volume_fraction - out.summary.label_aggregate_volume_fraction).abs()
            < 0.003
    );
}

pub fn truth_sample_volume(p: &tomomesh::phantom::Phantom) -> f64 {
    let c = &p.truth.cylinder;
    std::f64::consts::PI * c.radius.powi(2) * (c.z_max - c.z_min)
}

/// Runs CalculiX on `dir/JOB.inp` (Debian's `calculix-ccx`), checks that it ran
/// without errors, and returns the first `total force` its `.dat` file prints.
pub fn ccx_total_force(dir: &std::path::Path, job: &str) -> Vec<f64> {
    let out = std::process::Command::new("ccx")
        .arg(job)
        .current_dir(dir)
        .env("OMP_NUM_THREADS", "2")
        .output()
        .expect("ccx (Debian's calculix-ccx) runs");
    let log = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "ccx failed:\n{log}");
    assert!(!log.contains("*ERROR"), "ccx reported errors:\n{log}");
    let dat = std::fs::read_to_string(dir.join(format!("{job}.dat"))).unwrap();
    dat.lines()
        .skip_while(|l| !l.contains("total force"))
        .find_map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .filter_map(|t| t.parse().ok())
                .collect();
            (v.len() == 3).then_some(v)
        })
        .unwrap_or_else(|| panic!("no total force in the .dat file:\n{dat}"))
}

/// 0-based node indices as the data lines of an Abaqus set: 1-based, 16 a line.
pub fn inp_set_lines(nodes: &[usize]) -> String {
    nodes
        .chunks(16)
        .map(|c| {
            c.iter()
                .map(|n| (n + 1).to_string())
                .collect::<Vec<_>>()
                .join(", ")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The area of a triangle.
pub fn triangle_area([a, b, c]: [[f64; 3]; 3]) -> f64 {
    let (u, v) = (
        [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
        [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
    );
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
}

/// The faces of the groups `top`, `bottom` and `lateral` (ids 1, 2, 3, whatever
/// region is behind them) sum to the areas of those parts of the sample shape,
/// within 0.5 % (the chords of a cylinder's polygonal rim stay well inside that).
pub fn assert_boundary_groups_cover_the_sample(mesh: &TetMesh) {
    let sample = mesh.sample.expect("the mesh knows its sample surface");
    let (lo, hi) = sample.z_range();
    let (cap, lateral) = match sample {
        tomomesh::model::SampleShape::Cylinder(c) => {
            let pi = std::f64::consts::PI;
            (pi * c.radius * c.radius, 2.0 * pi * c.radius * (hi - lo))
        }
        tomomesh::model::SampleShape::Box(b) => {
            let (dx, dy) = (b.max[0] - b.min[0], b.max[1] - b.min[1]);
            (dx * dy, 2.0 * (dx + dy) * (hi - lo))
        }
    };
    let mut area = [0.0f64; 4];
    for (f, &tag) in mesh.faces.iter().zip(&mesh.face_tag) {
        let group = mesh.tags.group_of(tag) as usize;
        if (1..=3).contains(&group) {
            area[group] += triangle_area(f.map(|v| mesh.points[v as usize]));
        }
    }
    for (name, got, exact) in [
        ("top", area[1], cap),
        ("bottom", area[2], cap),
        ("lateral", area[3], lateral),
    ] {
        assert!(
            ((got - exact) / exact).abs() < 0.005,
            "{name}: {got:.3} mm^2 tagged, the sample's is {exact:.3}"
        );
    }
}

/// Runs a Python script with `args` and returns what it prints; fails the test
/// with Python's error when it fails.
pub fn python(script: &str, args: &[&std::path::Path]) -> String {
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "python failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}
