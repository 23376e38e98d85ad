//! The interfacial transition zone (`surface.itz_thickness_mm`, `--itz`) on
//! phantoms of both contrasts, with particles cut by the sample surface and
//! touching each other, at 0.05 mm and at half a voxel: the layer is one region
//! `itz` around every particle, conformal with the particles and the matrix (each
//! of its faces has the region it names on the other side), its volume the
//! thickness times its area, the sample's faces still covered by `top`, `bottom`
//! and `lateral`, and Gmsh reads it in its groups.

mod common;

use std::collections::BTreeSet;

use tomomesh::export::{ExportOptions, MeshFormat};
use tomomesh::model::{FaceTag, MATRIX_LABEL};
use tomomesh::phantom::{generate, PhantomOptions};
use tomomesh::pipeline::{Job, JobConfig, MeshOutput};

fn mesh_with_itz(xray: bool, seed: u64, thickness_voxels: Option<f64>, mm: f64) -> MeshOutput {
    let p = generate(&PhantomOptions {
        size: 48,
        seed,
        xray,
        ..Default::default()
    })
    .expect("phantom");
    let mut config = common::job_for(&p);
    let voxel = p.scan.grid.spacing[0];
    config.surface.itz_thickness_mm = Some(thickness_voxels.map_or(mm, |t| t * voxel));
    common::run_mesh_job(&common::grey(&p), &config).expect("mesh job with an ITZ")
}

fn check_layer(out: &MeshOutput, volume_tolerance: f64) {
    let mesh = &out.mesh;
    let itz = mesh.tags.itz().expect("the mesh has an ITZ region");
    assert_eq!(mesh.tags.region_name(itz), Some("itz"));
    let summary = out
        .summary
        .itz
        .as_ref()
        .expect("the summary reports the ITZ");
    assert_eq!(
        summary.layer.particles, out.summary.particles_meshed,
        "every particle has a layer"
    );
    assert!(summary.tets > 0);
    assert!(
        summary.volume_error.abs() < volume_tolerance,
        "ITZ volume {:.3} mm^3 (the layer's prisms {:.3}) against thickness x area {:.3} mm^3; {} of {} offsets given up",
        summary.mesh_volume_mm3,
        summary.layer.volume_mm3,
        summary.layer.expected_volume_mm3,
        summary.layer.collapsed_offsets,
        summary.layer.offsets
    );
    // Conformal, with the tags' regions on both sides: the layer's faces with
    // the matrix have the layer and the matrix, a particle's faces its own tets
    // and the layer (or the matrix, where the layer thinned to nothing).
    let sides = common::tet_faces(mesh);
    let mut particle_area = [0.0f64; 2];
    for (f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let mut key = *f;
        key.sort_unstable();
        let on = sides.get(&key).cloned().unwrap_or_default();
        let mut regions = on.clone();
        regions.sort_unstable();
        match mesh.tags.face_tag(id).expect("a tag of the table") {
            FaceTag::ItzMortar(_) => assert_eq!(regions, vec![MATRIX_LABEL, itz], "{f:?}"),
            FaceTag::Interface(l) => {
                let area = common::triangle_area(f.map(|v| mesh.points[v as usize]));
                assert_eq!(on.len(), 2, "an interface face with a tet on each side");
                assert!(on.contains(&l), "{f:?} is on particle {l}");
                let other = if on[0] == l { on[1] } else { on[0] };
                assert!(other == itz || other == MATRIX_LABEL, "{f:?}: {on:?}");
                particle_area[usize::from(other == itz)] += area;
            }
            _ => {}
        }
    }
    let bare = particle_area[0] / (particle_area[0] + particle_area[1]);
    assert!(
        bare < 0.1,
        "{:.1} % of the particles' surface meets the matrix without a layer",
        100.0 * bare
    );
    // No other region touches the layer through an untagged face.
    let tagged: BTreeSet<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| {
            let mut k = *f;
            k.sort_unstable();
            k
        })
        .collect();
    for (face, regions) in &sides {
        if regions.len() == 2 && regions.contains(&itz) && !regions.iter().all(|&r| r == itz) {
            assert!(
                tagged.contains(face),
                "an untagged face between the ITZ and region {regions:?}"
            );
        }
    }
    common::assert_boundary_groups_cover_the_sample(mesh);
    // Outside the layer: 99 % of tets at 20 degrees or more, and the 10..165
    // bound missed by at most a tet or two at junctions where the layer thinned to
    // nothing (the guide's The ITZ: not met yet).
    let q = &out.summary.quality;
    assert_eq!(q.non_positive_tets, 0);
    assert!(q.share_min_dihedral_at_least_20 >= 0.99, "{q:?}");
    assert!(
        q.tets_below_10_deg + q.tets_above_165_deg <= 2,
        "{:?}",
        q.bound_failures
    );
}

#[test]
fn a_thin_itz_wraps_every_particle_of_a_neutron_phantom() {
    check_layer(&mesh_with_itz(false, 3, None, 0.05), 0.04);
}

#[test]
fn an_itz_half_a_voxel_thick_wraps_every_particle_of_an_xray_phantom() {
    check_layer(&mesh_with_itz(true, 4, Some(0.5), 0.0), 0.06);
}

#[test]
fn gmsh_reads_the_itz_as_a_volume_group_and_its_faces_as_surface_groups() {
    let out = mesh_with_itz(false, 3, Some(0.5), 0.0);
    let dir = tempfile::tempdir().unwrap();
    let options = ExportOptions {
        formats: vec![MeshFormat::Msh41],
        ..ExportOptions::default()
    };
    let written =
        tomomesh::export::write(&out.mesh, &options, &dir.path().join("m.msh")).expect("export");
    let itz = out.mesh.tags.itz().unwrap();
    let tets = out.mesh.tet_region.iter().filter(|&&r| r == itz).count();
    let printed = common::python(
        r#"
import sys, gmsh
gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
gmsh.open(sys.argv[1])
for dim, tag in gmsh.model.getPhysicalGroups():
    name = gmsh.model.getPhysicalName(dim, tag)
    count = 0
    for entity in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
        _, elements, _ = gmsh.model.mesh.getElements(dim, entity)
        count += sum(len(e) for e in elements)
    print(dim, name, count)
gmsh.finalize()
"#,
        &[&written[0]],
    );
    let groups: Vec<(u32, String, usize)> = printed
        .lines()
        .map(|l| {
            let mut w = l.split_whitespace();
            (
                w.next().unwrap().parse().unwrap(),
                w.next().unwrap().to_string(),
                w.next().unwrap().parse().unwrap(),
            )
        })
        .collect();
    assert!(
        groups.contains(&(3, "itz".to_string(), tets)),
        "Gmsh's groups: {groups:?}"
    );
    let mortar_faces: BTreeSet<&str> = groups
        .iter()
        .filter(|g| g.0 == 2 && g.1.starts_with("itz_") && g.1.ends_with("_mortar"))
        .map(|g| g.1.as_str())
        .collect();
    assert_eq!(mortar_faces.len(), out.summary.particles_meshed);
}

#[test]
fn an_itz_that_is_no_length_or_on_surfaces_tetgen_may_split_is_refused_before_any_work() {
    let mut config = JobConfig::default();
    config.surface.itz_thickness_mm = Some(-0.1);
    let e = Job::new(config).unwrap_err().to_string();
    assert!(e.contains("surface.itz_thickness_mm"), "{e}");
    let mut config = JobConfig::default();
    config.surface.itz_thickness_mm = Some(0.05);
    config.mesh.preserve_surface = false;
    let e = Job::new(config).unwrap_err().to_string();
    assert!(e.contains("mesh.preserve_surface"), "{e}");
}
