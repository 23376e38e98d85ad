//! Pores as a phase (`labelling.pores`): found where the phantom put them at both
//! contrasts, meshed as holes bounded by closed `pore_<p>` surfaces or as regions of
//! their own, and read back by meshio with their names.

mod common;

use std::collections::{BTreeMap, HashMap};
use std::process::Command;

use tomomesh::labelling::PoreMode;
use tomomesh::model::FaceTag;
use tomomesh::phantom::{generate, Phantom, PhantomOptions};
use tomomesh::pipeline::{Job, JobConfig};

/// An 80^3 phantom with about 25 air voids of 5-9 voxels' diameter in the mortar.
fn pore_phantom(seed: u64, xray: bool) -> Phantom {
    generate(&PhantomOptions {
        size: 80,
        seed,
        xray,
        pore_count: 40,
        pore_diameter_vox: Some([5.0, 9.0]),
        ..PhantomOptions::default()
    })
    .expect("phantom")
}

fn pore_job(p: &Phantom, mode: PoreMode) -> JobConfig {
    let mut config = common::job_for(p);
    config.labelling.pores = mode;
    // Two voxels' radius: a pore smaller than that is not worth its tets.
    config.labelling.pore_min_radius_mm = Some(2.0 * p.truth.voxel_size_mm);
    config
}

/// Each truth pore whose centroid has a labelled pore's within its radius: the
/// labelled volume over the truth's.
fn matched_pores(p: &Phantom, found: &[tomomesh::shared::measures::LabelMeasure]) -> Vec<f64> {
    p.truth
        .pore_list
        .iter()
        .filter(|t| t.equivalent_radius_mm >= 2.0 * p.truth.voxel_size_mm)
        .filter_map(|t| {
            let nearest = found.iter().min_by(|a, b| {
                dist(a.centroid_mm, t.centroid_mm).total_cmp(&dist(b.centroid_mm, t.centroid_mm))
            })?;
            (dist(nearest.centroid_mm, t.centroid_mm) < t.equivalent_radius_mm)
                .then(|| nearest.volume_mm3 / t.volume_mm3)
        })
        .collect()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn pores_are_found_where_the_phantom_put_them_at_both_contrasts() {
    for (seed, xray) in [(3, false), (4, true)] {
        let p = pore_phantom(seed, xray);
        let big = p
            .truth
            .pore_list
            .iter()
            .filter(|t| t.equivalent_radius_mm >= 2.0 * p.truth.voxel_size_mm)
            .count();
        assert!(big >= 15, "seed {seed}: only {big} pores placed");
        let scan = common::grey(&p);
        let l = common::label_scan(&scan, &pore_job(&p, PoreMode::Region)).expect("labels");
        let report = l.report.labels.pores.as_ref().expect("pores labelled");
        let mut ratios = matched_pores(&p, &l.measures.pores);
        ratios.sort_by(f64::total_cmp);
        assert!(
            ratios.len() * 10 >= big * 9,
            "seed {seed}: {} of {big} pores matched",
            ratios.len()
        );
        let median = ratios[ratios.len() / 2];
        assert!(
            (0.9..1.1).contains(&median),
            "seed {seed}: median pore volume {median:.3} of the truth's; {ratios:?}"
        );
        // Pores are labelled after the particles, by decreasing volume, and none is
        // a particle's voxel.
        assert_eq!(report.first_label, l.measures.particles.len() as u32 + 2);
        assert_eq!(report.kept, l.measures.pores.len());
        assert!(l
            .measures
            .pores
            .windows(2)
            .all(|w| w[0].label + 1 == w[1].label && w[0].voxels >= w[1].voxels));
        // The particles stay as they are when pores are matrix: no more than a few
        // pore rims mistaken for particles there, or particles lost here.
        let matrix = common::label_scan(&scan, &pore_job(&p, PoreMode::Matrix)).expect("labels");
        assert!(matrix.report.labels.pores.is_none() && matrix.measures.pores.is_empty());
        assert!(
            l.measures
                .particles
                .len()
                .abs_diff(matrix.measures.particles.len())
                * 20
                <= matrix.measures.particles.len(),
            "seed {seed}: {} particles with pores apart, {} with pores as matrix",
            l.measures.particles.len(),
            matrix.measures.particles.len()
        );
    }
}

/// Each pore of a void-mode mesh: its faces form a closed surface (open only on the
/// sample surface, where the sample cuts the pore) whose enclosed volume is the hole
/// the summary reports.
#[test]
fn pores_as_holes_leave_closed_surfaces_tagged_pore() {
    let p = pore_phantom(3, false);
    let out =
        common::run_mesh_job(&common::grey(&p), &pore_job(&p, PoreMode::Void)).expect("mesh job");
    common::check_mesh(&out, common::truth_sample_volume(&p));
    let mesh = &out.mesh;
    let pores = out.summary.pores.as_ref().expect("pores summary");
    assert_eq!(pores.mode, PoreMode::Void);
    assert!(pores.labelled >= 10, "{} pores", pores.labelled);
    // The faces of each hole, oriented out of the solid tet beside them (into the
    // hole).
    let mut tet_of_face: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (t, tet) in mesh.tets.iter().enumerate() {
        for skip in 0..4 {
            let mut key: Vec<u32> = (0..4).filter(|&i| i != skip).map(|i| tet[i]).collect();
            key.sort_unstable();
            tet_of_face
                .entry([key[0], key[1], key[2]])
                .or_default()
                .push(t);
        }
    }
    let mut holes: BTreeMap<u32, Vec<[u32; 3]>> = BTreeMap::new();
    for (f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let Some(FaceTag::Pore(l)) = mesh.tags.face_tag(id) else {
            continue;
        };
        assert!(mesh.tags.is_pore(l));
        assert_eq!(mesh.tags.face_name(id), Some(format!("pore_{l}").as_str()));
        let mut key = *f;
        key.sort_unstable();
        let tets = &tet_of_face[&key];
        assert_eq!(tets.len(), 1, "a hole face has one tet");
        let tet = mesh.tets[tets[0]];
        let apex = tet.iter().copied().find(|v| !f.contains(v)).unwrap();
        let [a, b, c] = f.map(|v| mesh.points[v as usize]);
        let beyond = tomomesh::model::mesh_math::signed_volume(a, b, c, mesh.points[apex as usize]);
        holes
            .entry(l)
            .or_default()
            .push(if beyond < 0.0 { *f } else { [f[0], f[2], f[1]] });
    }
    assert_eq!(holes.len(), pores.labelled, "every pore is a hole");
    let sample = mesh.sample.expect("the mesh knows its sample surface");
    let on_sample = |v: u32| {
        let p = mesh.points[v as usize];
        let (z_lo, z_hi) = sample.z_range();
        [
            (p[2] - z_lo).abs(),
            (p[2] - z_hi).abs(),
            sample.lateral_depth(p).abs(),
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
            < 1e-6 * sample.lateral_half_width()
    };
    let mut closed = Vec::new();
    for (l, faces) in &holes {
        // Closed: every edge in an even number of faces of the hole (two, or four
        // where the pore touches itself along an edge), except on the rim of a pore
        // the sample surface cuts (its faces with the outside went with it).
        let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
        for f in faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        let open: Vec<(u32, u32)> = edges
            .iter()
            .filter(|(_, &n)| n % 2 != 0)
            .map(|(&e, _)| e)
            .collect();
        assert!(
            open.iter().all(|&(a, b)| on_sample(a) && on_sample(b)),
            "pore {l}: the hole's surface is open off the sample surface: {:?}",
            open.iter().map(|e| (e, edges[e])).collect::<Vec<_>>()
        );
        if !open.is_empty() {
            continue;
        }
        closed.push(*l);
        // The enclosed volume (divergence theorem over faces whose normals point
        // into the hole).
        let enclosed: f64 = -faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| mesh.points[v as usize]);
                tomomesh::model::mesh_math::signed_volume([0.0; 3], a, b, c)
            })
            .sum::<f64>();
        let reported = pores.volumes.iter().find(|v| v.id == *l).expect("reported");
        assert!(
            (enclosed / reported.mesh_volume_mm3 - 1.0).abs() < 1e-6,
            "pore {l}: encloses {enclosed} mm^3, hole {} mm^3",
            reported.mesh_volume_mm3
        );
        assert!(
            (enclosed / reported.voxel_volume_mm3 - 1.0).abs() < 0.03,
            "pore {l}: hole {enclosed} mm^3 vs voxels {}",
            reported.voxel_volume_mm3
        );
    }
    assert!(
        closed.len() * 2 >= holes.len(),
        "{} of {} holes closed",
        closed.len(),
        holes.len()
    );
    calculix_inflates_the_pores(mesh, &closed, 2.0 * p.truth.voxel_size_mm);
    assert!(
        (pores.volume_fraction - pores.label_volume_fraction).abs() < 0.001,
        "{pores:?}"
    );
}

/// CalculiX (Debian's `calculix-ccx`) reads the Abaqus file of a mesh with holes and
/// loads the `pore_<p>` surfaces of the closed ones with an internal pressure, the
/// bottom held: the pressure on a closed surface has no net force, so the bottom
/// reacts with none, against forces of the order of pressure x pore area.
fn calculix_inflates_the_pores(
    mesh: &tomomesh::model::TetMesh,
    closed: &[u32],
    min_radius_mm: f64,
) {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("mesh.inp");
    tomomesh::export::write_format_order(mesh, tomomesh::export::MeshFormat::Abaqus, 1, &inp)
        .unwrap();
    let z_bottom = mesh
        .points
        .iter()
        .map(|p| p[2])
        .fold(f64::INFINITY, f64::min);
    let bottom: Vec<usize> = (0..mesh.points.len())
        .filter(|&n| (mesh.points[n][2] - z_bottom).abs() < 1e-9)
        .collect();
    let (pin, far) = (bottom[0], bottom[bottom.len() / 2]);
    let pressure = 1.0;
    let loads: String = closed
        .iter()
        .map(|l| format!("pore_{l}, P, {pressure}\n"))
        .collect();
    let deck = format!(
        "*INCLUDE, INPUT=mesh.inp
*NSET, NSET=held
{held}
*MATERIAL, NAME=mortar
*ELASTIC
20000.0, 0.2
*MATERIAL, NAME=aggregate
*ELASTIC
60000.0, 0.2
*SOLID SECTION, ELSET=matrix, MATERIAL=mortar
*SOLID SECTION, ELSET=aggregates, MATERIAL=aggregate
*STEP
*STATIC
*BOUNDARY
held, 3, 3, 0.0
{pin}, 1, 2, 0.0
{far}, 2, 2, 0.0
*DSLOAD
{loads}*NODE PRINT, NSET=held, TOTALS=ONLY
RF
*END STEP
",
        held = common::inp_set_lines(&bottom),
        pin = pin + 1,
        far = far + 1,
    );
    std::fs::write(dir.path().join("inflate.inp"), deck).unwrap();
    let force = common::ccx_total_force(dir.path(), "inflate");
    // The pressure on a sphere of the smallest pore's radius: about the force one
    // open pore would leave.
    let smallest = 4.0 * std::f64::consts::PI * min_radius_mm.powi(2) * pressure;
    let net = force.iter().map(|f| f * f).sum::<f64>().sqrt();
    assert!(
        net < 1e-3 * smallest,
        "the pores' pressure leaves a net reaction of {net} N (one pore: {smallest} N)"
    );
}

/// Pores as regions: conformal with the other regions, named `pore_<p>` in the
/// Gmsh file that meshio reads, and the same mesh for 1 and 2 threads.
#[test]
fn pores_as_regions_mesh_conformally_and_read_back_with_their_names() {
    let p = pore_phantom(4, true);
    let config = pore_job(&p, PoreMode::Region);
    let scan = common::grey(&p);
    let out = common::run_mesh_job(&scan, &config).expect("mesh job");
    common::check_mesh(&out, common::truth_sample_volume(&p));
    let pores = out.summary.pores.as_ref().expect("pores summary");
    assert_eq!(pores.mode, PoreMode::Region);
    assert!(pores.labelled >= 10, "{} pores", pores.labelled);
    assert!(pores.volume_errors.worst < 0.01, "{pores:?}");
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| common::run_mesh_job(&scan, &config).expect("mesh job"));
    assert_eq!(one_thread.mesh.points, out.mesh.points);
    assert_eq!(one_thread.mesh.tets, out.mesh.tets);
    assert_eq!(one_thread.mesh.tet_region, out.mesh.tet_region);

    let dir = tempfile::tempdir().unwrap();
    let msh = dir.path().join("pores.msh");
    Job::new(config).unwrap().export(&out.mesh, &msh).unwrap();
    let script = r#"
import json, sys, meshio
m = meshio.read(sys.argv[1])
print(json.dumps({name: [int(x) for x in tag] for name, tag in m.field_data.items()}))
"#;
    let py = Command::new("python3")
        .args(["-c", script])
        .arg(&msh)
        .output()
        .expect("python3 is needed for this test (with meshio from PyPI)");
    assert!(
        py.status.success(),
        "meshio failed: {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let names: BTreeMap<String, Vec<u32>> = serde_json::from_slice(&py.stdout).unwrap();
    for v in &pores.volumes {
        assert_eq!(
            names.get(&format!("pore_{}", v.id)),
            Some(&vec![v.id, 3]),
            "pore {} is a volume group",
            v.id
        );
    }
    assert!(
        !names.keys().any(|n| n.starts_with("particle_")
            && n[9..]
                .parse::<u32>()
                .is_ok_and(|l| l >= pores.volumes[0].id)),
        "no pore is named a particle"
    );
}
