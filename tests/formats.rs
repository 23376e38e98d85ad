//! The mesh formats, each read by its real consumer: Gmsh itself (the `gmsh` wheel)
//! for msh 4.1 ASCII and binary, meshio for MEDIT, and CalculiX (`ccx`) solving a
//! compression test on the Abaqus input.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

use tomomesh::export::{write_format, MeshFormat};
use tomomesh::model::TetMesh;

mod common;

/// A small phantom's mesh, made once for this binary.
fn mesh() -> &'static TetMesh {
    static MESH: OnceLock<TetMesh> = OnceLock::new();
    MESH.get_or_init(|| {
        let p = common::phantom(40, 7, false);
        common::run_mesh_job(&common::grey(&p), &common::job_for(&p))
            .expect("mesh job")
            .mesh
    })
}

use common::python;

/// What a reader should find: per region id its tet count and volume.
fn expected(mesh: &TetMesh) -> BTreeMap<u32, (usize, f64)> {
    let mut regions: BTreeMap<u32, (usize, f64)> = BTreeMap::new();
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        let e = regions.entry(r).or_default();
        e.0 += 1;
        e.1 += mesh.tet_volume(t);
    }
    regions
}

/// Per face group id (`top` holding every face on the top plane) its triangle
/// count and area; with `subsets`, the cut subsets (`particle_<l>_cut_top`) too.
fn face_groups(mesh: &TetMesh, subsets: bool) -> BTreeMap<u32, (usize, f64)> {
    let mut groups: BTreeMap<u32, (usize, f64)> = BTreeMap::new();
    for (f, &tag) in mesh.faces.iter().zip(&mesh.face_tag) {
        let area = common::triangle_area(f.map(|v| mesh.points[v as usize]));
        let group = mesh.tags.group_of(tag);
        let mut add = |id: u32| {
            let e = groups.entry(id).or_default();
            e.0 += 1;
            e.1 += area;
        };
        add(group);
        if subsets && group != tag {
            add(tag);
        }
    }
    groups
}

/// The areas of the sample cylinder's top (= bottom) and lateral surface, and
/// asserts that the plane cuts a particle there (else the test proves nothing).
fn cylinder_areas(mesh: &TetMesh) -> (f64, f64) {
    let Some(tomomesh::model::SampleShape::Cylinder(c)) = mesh.sample else {
        panic!("the phantom is a cylinder");
    };
    let (lo, hi) = mesh.sample.unwrap().z_range();
    let cut = |part: &str| {
        (mesh.tags.faces.iter()).any(|(id, n)| n.ends_with(part) && mesh.face_tag.contains(id))
    };
    assert!(cut("_cut_top") && cut("_cut_lateral"), "particles are cut");
    let pi = std::f64::consts::PI;
    (pi * c.radius * c.radius, 2.0 * pi * c.radius * (hi - lo))
}

/// Per face tag id (a cut face's own, not its group) its triangle count.
fn patch_counts(mesh: &TetMesh) -> BTreeMap<u32, u64> {
    let mut patches: BTreeMap<u32, u64> = BTreeMap::new();
    for &tag in &mesh.face_tag {
        *patches.entry(tag).or_default() += 1;
    }
    patches
}

/// `top`, `bottom` and `lateral` as read by a consumer cover their part of the
/// cylinder: within 0.5 % (the chords of the polygonal rim stay well inside that).
fn assert_covers_the_cylinder(mesh: &TetMesh, areas: [f64; 3], reader: &str) {
    let (cap, lateral) = cylinder_areas(mesh);
    for (name, area, exact) in [
        ("top", areas[0], cap),
        ("bottom", areas[1], cap),
        ("lateral", areas[2], lateral),
    ] {
        assert!(
            ((area - exact) / exact).abs() < 0.005,
            "{reader}: {name} {area:.3} mm^2 vs {exact:.3} of the cylinder"
        );
    }
}

const GMSH_READ: &str = r#"
import sys, json, gmsh
import numpy as np
gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
gmsh.open(sys.argv[1])
tags, coords, _ = gmsh.model.mesh.getNodes()
xyz = np.zeros((int(tags.max()) + 1, 3))
xyz[tags.astype(int)] = coords.reshape(-1, 3)
groups = {}
for dim, tag in gmsh.model.getPhysicalGroups():
    count, volume = 0, 0.0
    # msh 2.2 has no entities of its own: Gmsh makes one per (physical, elementary)
    # pair, so the elements of a physical group are those of its entities.
    for entity in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
        types, _, nodes = gmsh.model.mesh.getElements(dim, entity)
        for t, n in zip(types, nodes):
            k = 4 if t == 4 else 3
            n = n.astype(int).reshape(-1, k)
            count += len(n)
            if t == 4:
                a, b, c, d = (xyz[n[:, i]] for i in range(4))
                volume += float(np.sum(np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))) / 6.0)
            else:
                a, b, c = (xyz[n[:, i]] for i in range(3))
                volume += float(np.sum(np.linalg.norm(np.cross(b - a, c - a), axis=1)) / 2.0)
    bounds = []
    if dim == 3:
        for entity in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
            _, down = gmsh.model.getAdjacencies(dim, entity)
            bounds += [int(s) for s in down]
    groups[f"{dim}:{tag}"] = [gmsh.model.getPhysicalName(dim, tag), count, volume, bounds]
print(json.dumps({"nodes": len(tags), "groups": groups}))
gmsh.finalize()
"#;

#[test]
fn gmsh_reads_msh41_ascii_and_binary_with_names_counts_volumes_and_boundaries() {
    let mesh = mesh();
    let regions = expected(mesh);
    let dir = tempfile::tempdir().unwrap();
    for format in [
        MeshFormat::Msh41,
        MeshFormat::Msh41Binary,
        MeshFormat::Msh22,
    ] {
        let path = dir.path().join(format!("{}.msh", format.name()));
        write_format(mesh, format, &path).unwrap();
        let read: serde_json::Value = serde_json::from_str(&python(GMSH_READ, &[&path])).unwrap();
        assert_eq!(
            read["nodes"].as_u64(),
            Some(mesh.points.len() as u64),
            "{format:?}"
        );
        let groups = read["groups"].as_object().unwrap();
        // 2.2 gives an element one physical tag: the subsets are not groups there.
        let faces = face_groups(mesh, format != MeshFormat::Msh22);
        assert_eq!(groups.len(), regions.len() + faces.len(), "{format:?}");
        for (&id, &(count, volume)) in &regions {
            let g = &groups[&format!("3:{id}")];
            assert_eq!(g[0].as_str(), mesh.tags.region_name(id), "{format:?}");
            assert_eq!(g[1].as_u64(), Some(count as u64), "{format:?} region {id}");
            let read_volume = g[2].as_f64().unwrap();
            assert!(
                ((read_volume - volume) / volume).abs() < 1e-9,
                "{format:?} region {id}"
            );
            if format != MeshFormat::Msh22 && id != 1 {
                // A particle's entity is bounded by its interface with the matrix, if
                // it has one.
                let interface = mesh
                    .tags
                    .faces
                    .iter()
                    .find(|(_, n)| *n == format!("interface_{id}"));
                if let Some((tag, _)) = interface {
                    let bounds: Vec<u64> = g[3]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|b| b.as_u64().unwrap())
                        .collect();
                    assert!(
                        bounds.contains(&u64::from(*tag)),
                        "{format:?} region {id}: {bounds:?}"
                    );
                }
            }
        }
        for (&id, &(count, area)) in &faces {
            let g = &groups[&format!("2:{id}")];
            assert_eq!(g[0].as_str(), mesh.tags.face_name(id), "{format:?}");
            assert_eq!(
                g[1].as_u64(),
                Some(count as u64),
                "{format:?} face tag {id}"
            );
            let read_area = g[2].as_f64().unwrap();
            assert!(((read_area - area) / area).abs() < 1e-9, "{format:?} {id}");
        }
        let area = |id: u32| groups[&format!("2:{id}")][2].as_f64().unwrap();
        assert_covers_the_cylinder(mesh, [area(1), area(2), area(3)], format.name());
    }
}

#[test]
fn meshio_reads_medit_with_region_and_tag_references() {
    let mesh = mesh();
    let (regions, faces) = (expected(mesh), face_groups(mesh, false));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.mesh");
    write_format(mesh, MeshFormat::Medit, &path).unwrap();
    let script = r#"
import sys, json, meshio, numpy as np
m = meshio.read(sys.argv[1])
out = {}
for block, refs in zip(m.cells, m.cell_data["medit:ref"]):
    ids, counts = np.unique(refs, return_counts=True)
    out[block.type] = {str(int(i)): int(c) for i, c in zip(ids, counts)}
print(json.dumps({"points": len(m.points), "cells": out}))
"#;
    let read: serde_json::Value = serde_json::from_str(&python(script, &[&path])).unwrap();
    assert_eq!(read["points"].as_u64(), Some(mesh.points.len() as u64));
    for (&id, &(count, _)) in &regions {
        assert_eq!(
            read["cells"]["tetra"][id.to_string()].as_u64(),
            Some(count as u64)
        );
    }
    for (&id, &(count, _)) in &faces {
        assert_eq!(
            read["cells"]["triangle"][id.to_string()].as_u64(),
            Some(count as u64)
        );
    }
}

/// The first of `among` and the one farthest from it in x-y.
fn far_apart(nodes: &[[f64; 3]], among: &[usize]) -> (usize, usize) {
    let pin = among[0];
    let d = |n: usize| (nodes[n][0] - nodes[pin][0]).hypot(nodes[n][1] - nodes[pin][1]);
    let far = *among
        .iter()
        .max_by(|&&a, &&b| d(a).total_cmp(&d(b)))
        .expect("nodes on the bottom");
    (pin, far)
}

/// The nodes of an Abaqus file, 1-based ids in order, from its `*NODE` block.
fn inp_nodes(inp: &str) -> Vec<[f64; 3]> {
    inp.lines()
        .skip_while(|l| !l.starts_with("*NODE"))
        .skip(1)
        .take_while(|l| !l.starts_with('*'))
        .map(|l| {
            let f: Vec<f64> = l
                .split(',')
                .skip(1)
                .map(|t| t.trim().parse().unwrap())
                .collect();
            [f[0], f[1], f[2]]
        })
        .collect()
}

/// CalculiX compresses the mesh written at `order` (bottom fixed in z, top moved
/// down by a strain of 1e-4); returns the stiffness, the Voigt and Reuss bounds.
fn calculix_compression(mesh: &TetMesh, order: u8) -> (f64, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("mesh.inp");
    tomomesh::export::write_format_order(mesh, MeshFormat::Abaqus, order, &inp).unwrap();
    let nodes = inp_nodes(&std::fs::read_to_string(&inp).unwrap());
    // The electrodes: every node on the top and bottom planes (corner and mid-side).
    let z_top = nodes.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
    let z_bottom = nodes.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
    let on = |z: f64| -> Vec<usize> {
        (0..nodes.len())
            .filter(|&n| (nodes[n][2] - z).abs() < 1e-9)
            .collect()
    };
    let (top, bottom) = (on(z_top), on(z_bottom));
    let height = z_top - z_bottom;
    // Two bottom nodes far apart pin the rigid motions the z supports leave free.
    let (pin, far) = far_apart(&nodes, &bottom);
    let (e_mortar, e_aggregate, strain) = (20_000.0, 60_000.0, 1e-4);
    let deck = format!(
        "*INCLUDE, INPUT=mesh.inp
*NSET, NSET=electrode_top
{top}
*NSET, NSET=electrode_bottom
{bottom}
*MATERIAL, NAME=mortar
*ELASTIC
{e_mortar}, 0.2
*MATERIAL, NAME=aggregate
*ELASTIC
{e_aggregate}, 0.2
*SOLID SECTION, ELSET=matrix, MATERIAL=mortar
*SOLID SECTION, ELSET=aggregates, MATERIAL=aggregate
*STEP
*STATIC
*BOUNDARY
electrode_bottom, 3, 3, 0.0
{pin}, 1, 2, 0.0
{far}, 2, 2, 0.0
*BOUNDARY
electrode_top, 3, 3, {displacement}
*NODE PRINT, NSET=electrode_top, TOTALS=ONLY
RF
*END STEP
",
        top = common::inp_set_lines(&top),
        bottom = common::inp_set_lines(&bottom),
        pin = pin + 1,
        far = far + 1,
        displacement = -strain * height,
    );
    std::fs::write(dir.path().join("compression.inp"), deck).unwrap();
    let force = common::ccx_total_force(dir.path(), "compression");

    let volume: f64 = (0..mesh.tets.len()).map(|t| mesh.tet_volume(t)).sum();
    let aggregate: f64 = (0..mesh.tets.len())
        .filter(|&t| mesh.tet_region[t] != 1)
        .map(|t| mesh.tet_volume(t))
        .sum();
    let f = aggregate / volume;
    assert!(f > 0.1, "aggregate fraction {f}");
    let area = volume / height;
    let stiffness = -force[2] / area / strain;
    let voigt = (1.0 - f) * e_mortar + f * e_aggregate;
    let reuss = 1.0 / ((1.0 - f) / e_mortar + f / e_aggregate);
    (stiffness, voigt, reuss)
}

#[test]
fn calculix_compresses_the_abaqus_mesh_between_the_voigt_and_reuss_bounds() {
    for order in [1, 2] {
        let (stiffness, voigt, reuss) = calculix_compression(mesh(), order);
        assert!(
            reuss < stiffness && stiffness < voigt,
            "order {order}: E = {stiffness:.1} MPa outside Reuss {reuss:.1} .. Voigt {voigt:.1}"
        );
    }
}

/// CalculiX loads the `top` surface of the Abaqus file with a unit pressure, the
/// `bottom` node set held in z: the reaction is the top's area, which must be the
/// whole top of the cylinder, the cut particles' faces included.
#[test]
fn calculix_loads_the_whole_top_through_the_abaqus_surface() {
    let mesh = mesh();
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("mesh.inp");
    write_format(mesh, MeshFormat::Abaqus, &inp).unwrap();
    let nodes = inp_nodes(&std::fs::read_to_string(&inp).unwrap());
    let z_bottom = nodes.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
    let bottom: Vec<usize> = (0..nodes.len())
        .filter(|&n| (nodes[n][2] - z_bottom).abs() < 1e-9)
        .collect();
    // Two bottom nodes far apart pin the rigid motions the z supports leave free.
    let (pin, far) = far_apart(&nodes, &bottom);
    let deck = format!(
        "*INCLUDE, INPUT=mesh.inp
*MATERIAL, NAME=concrete
*ELASTIC
30000, 0.2
*SOLID SECTION, ELSET=matrix, MATERIAL=concrete
*SOLID SECTION, ELSET=aggregates, MATERIAL=concrete
*STEP
*STATIC
*BOUNDARY
bottom, 3, 3, 0.0
{pin}, 1, 2, 0.0
{far}, 2, 2, 0.0
*DSLOAD
top, P, 1.0
*NODE PRINT, NSET=bottom, TOTALS=ONLY
RF
*END STEP
",
        pin = pin + 1,
        far = far + 1,
    );
    std::fs::write(dir.path().join("load.inp"), deck).unwrap();
    let force = common::ccx_total_force(dir.path(), "load");
    let ours = face_groups(mesh, false)[&1].1;
    assert!(
        ((force[2] - ours) / ours).abs() < 1e-6,
        "CalculiX's reaction {} vs the top's area {ours}",
        force[2]
    );
    let (cap, _) = cylinder_areas(mesh);
    assert!(
        ((force[2] - cap) / cap).abs() < 0.005,
        "{} vs {cap}",
        force[2]
    );
}

const DOLFINX_READ: &str = r#"
import sys, json
from mpi4py import MPI
import ufl
from dolfinx import fem
from dolfinx.io import XDMFFile
with XDMFFile(MPI.COMM_WORLD, sys.argv[1], "r") as xdmf:
    mesh = xdmf.read_mesh(name="mesh")
    cells = xdmf.read_meshtags(mesh, name="cell_tags")
    mesh.topology.create_connectivity(2, 3)
    facets = xdmf.read_meshtags(mesh, name="facet_tags")
# Region volumes from one form: the cell integrals of a DG0 test function.
V = fem.FunctionSpace(mesh, ("DG", 0))
cell_volume = fem.assemble_vector(fem.form(ufl.TestFunction(V) * ufl.dx)).array
regions = {}
for cell, region in zip(cells.indices, cells.values):
    dof = V.dofmap.cell_dofs(cell)[0]
    regions[str(region)] = regions.get(str(region), 0.0) + float(cell_volume[dof])
one = fem.Constant(mesh, 1.0)
ds = ufl.Measure("ds", domain=mesh, subdomain_data=facets)
dS = ufl.Measure("dS", domain=mesh, subdomain_data=facets)
areas = {}
for tag in sys.argv[2:]:
    t = int(tag)
    areas[tag] = fem.assemble_scalar(fem.form(one * ds(t))) + fem.assemble_scalar(fem.form(one("+") * dS(t)))
print(json.dumps({"cells": int(mesh.topology.index_map(3).size_local), "cell_tags": len(cells.values),
                  "facet_tags": len(facets.values), "regions": regions, "areas": areas}))
"#;

#[test]
fn dolfinx_reads_the_xdmf_mesh_and_both_tag_sets_and_integrates_them() {
    let mesh = mesh();
    let regions = expected(mesh);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.xdmf");
    let written = tomomesh::export::write(
        mesh,
        &tomomesh::export::ExportOptions {
            formats: vec![MeshFormat::Xdmf],
            ..Default::default()
        },
        &path,
    )
    .unwrap();
    assert_eq!(written, [dir.path().join("m.h5"), path.clone()]);
    let xml = std::fs::read_to_string(&path).unwrap();
    assert!(
        xml.contains("1 matrix") && xml.contains("1 top"),
        "names in the file"
    );
    // Areas of the sample faces (every face on them, the cut particles' too) and
    // of one tag of each other kind; a facet has one tag, its group.
    let area = face_groups(mesh, false);
    let mut checked: Vec<u32> = vec![1, 2, 3];
    for prefix in ["interface_", "contact_"] {
        if let Some((id, _)) = mesh.tags.faces.iter().find(|(_, n)| n.starts_with(prefix)) {
            checked.push(*id);
        }
    }
    let args: Vec<String> = checked.iter().map(u32::to_string).collect();
    let out = Command::new("/usr/bin/python3")
        .arg("-c")
        .arg(DOLFINX_READ)
        .arg(&path)
        .args(&args)
        .output()
        .expect("Debian's python3 runs (.ci/install-deps installs python3-dolfinx)");
    assert!(
        out.status.success(),
        "dolfinx failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(read["cells"].as_u64(), Some(mesh.tets.len() as u64));
    assert_eq!(read["cell_tags"].as_u64(), Some(mesh.tets.len() as u64));
    assert_eq!(read["facet_tags"].as_u64(), Some(mesh.faces.len() as u64));
    for (&id, &(_, volume)) in &regions {
        let v = read["regions"][id.to_string()].as_f64().unwrap();
        assert!(
            ((v - volume) / volume).abs() < 1e-9,
            "region {id}: dolfinx {v}, tomomesh {volume}"
        );
    }
    let read_area = |id: u32| read["areas"][id.to_string()].as_f64().unwrap();
    for id in checked {
        let (a, expected) = (read_area(id), area[&id].1);
        assert!(
            ((a - expected) / expected).abs() < 1e-9,
            "face tag {id}: dolfinx {a}, tomomesh {expected}"
        );
    }
    assert_covers_the_cylinder(mesh, [read_area(1), read_area(2), read_area(3)], "dolfinx");
}

#[test]
fn meshio_reads_the_vtu_quality_arrays_and_the_tagged_faces_beside_it() {
    let mesh = mesh();
    let (regions, faces) = (expected(mesh), face_groups(mesh, false));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.vtu");
    let options = tomomesh::export::ExportOptions {
        formats: vec![MeshFormat::Vtu],
        ..Default::default()
    };
    let written = tomomesh::export::write(mesh, &options, &path).unwrap();
    assert_eq!(written, [dir.path().join("m_faces.vtu"), path.clone()]);
    let script = r#"
import sys, json, meshio, numpy as np
m = meshio.read(sys.argv[1])
f = meshio.read(sys.argv[2])
lo = m.cell_data["min_dihedral_deg"][0]
hi = m.cell_data["max_dihedral_deg"][0]
rr = m.cell_data["radius_ratio"][0]
region = m.cell_data["region"][0]
tags, counts = np.unique(f.cell_data["tag"][0], return_counts=True)
patches, patch_counts = np.unique(f.cell_data["patch"][0], return_counts=True)
ids, tets = np.unique(region, return_counts=True)
print(json.dumps({"min": float(lo.min()), "max": float(hi.max()), "rr_min": float(rr.min()),
                  "triangles": len(f.cells_dict["triangle"]),
                  "tags": {str(int(t)): int(c) for t, c in zip(tags, counts)},
                  "patches": {str(int(t)): int(c) for t, c in zip(patches, patch_counts)},
                  "regions": {str(int(i)): int(c) for i, c in zip(ids, tets)}}))
"#;
    let read: serde_json::Value =
        serde_json::from_str(&python(script, &[&path, &dir.path().join("m_faces.vtu")])).unwrap();
    let quality = tomomesh::mesh::mesh_quality(mesh);
    assert!(
        (read["min"].as_f64().unwrap() - quality.min_dihedral_deg).abs() < 1e-9,
        "{read}"
    );
    assert!(
        (read["max"].as_f64().unwrap() - quality.max_dihedral_deg).abs() < 1e-9,
        "{read}"
    );
    assert!(
        (read["rr_min"].as_f64().unwrap() - quality.min_radius_ratio).abs() < 1e-9,
        "{read}"
    );
    assert_eq!(read["triangles"].as_u64(), Some(mesh.faces.len() as u64));
    for (&id, &(count, _)) in &faces {
        assert_eq!(
            read["tags"][id.to_string()].as_u64(),
            Some(count as u64),
            "tag {id}"
        );
    }
    for (&id, &count) in &patch_counts(mesh) {
        assert_eq!(
            read["patches"][id.to_string()].as_u64(),
            Some(count),
            "patch {id}"
        );
    }
    for (&id, &(count, _)) in &regions {
        assert_eq!(
            read["regions"][id.to_string()].as_u64(),
            Some(count as u64),
            "region {id}"
        );
    }
}

/// The inertia of a cube of edge 2 mm (six tets), about its centre: 2^5 / 6 on the
/// diagonal, nothing off it, any axes.
#[test]
fn dem_inertia_of_a_cube_is_exact() {
    let c = |x: f64, y: f64, z: f64| [x + 5.0, y - 3.0, z + 1.0];
    let points = vec![
        c(0., 0., 0.),
        c(2., 0., 0.),
        c(2., 2., 0.),
        c(0., 2., 0.),
        c(0., 0., 2.),
        c(2., 0., 2.),
        c(2., 2., 2.),
        c(0., 2., 2.),
    ];
    // Kuhn triangulation along the 0-6 diagonal.
    let tets = vec![
        [0, 1, 2, 6],
        [0, 2, 3, 6],
        [0, 3, 7, 6],
        [0, 7, 4, 6],
        [0, 4, 5, 6],
        [0, 5, 1, 6],
    ];
    let mut mesh = TetMesh {
        points,
        tets,
        tet_region: vec![2; 6],
        ..TetMesh::default()
    };
    for t in 0..6 {
        if mesh.tet_volume(t) < 0.0 {
            mesh.tets[t].swap(2, 3);
        }
    }
    let p = &tomomesh::export::particle_inertia(&mesh)[0];
    assert!((p.volume_mm3 - 8.0).abs() < 1e-12);
    assert!(p
        .centroid
        .iter()
        .zip([6.0, -2.0, 2.0])
        .all(|(a, b)| (a - b).abs() < 1e-12));
    let expected = 32.0 / 6.0;
    for k in 0..3 {
        assert!((p.inertia[k] - expected).abs() < 1e-12, "{:?}", p.inertia);
        assert!(p.inertia[k + 3].abs() < 1e-12, "{:?}", p.inertia);
        assert!((p.principal[k] - expected).abs() < 1e-12);
    }
}

/// DEM outputs: the CSV's spheres have the particles' volumes, their inertia is a
/// physical one with orthonormal axes, LIGGGHTS reads the data file (count and total
/// mass), and each particle's STL, read by meshio, is closed with the region's volume.
#[test]
fn dem_spheres_parse_in_liggghts_and_stls_are_closed() {
    let mesh = mesh();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let written = tomomesh::export::write(
        mesh,
        &tomomesh::export::ExportOptions {
            formats: vec![MeshFormat::Dem, MeshFormat::Stl],
            ..Default::default()
        },
        &out,
    )
    .unwrap();
    let csv = dir.path().join("m_spheres.csv");
    let data = dir.path().join("m_spheres.data");
    assert!(
        written.contains(&csv) && written.contains(&data),
        "{written:?}"
    );
    let regions = expected(mesh);
    let particles: BTreeMap<u32, f64> = regions
        .iter()
        .filter(|(&r, _)| r != 1)
        .map(|(&r, &(_, v))| (r, v))
        .collect();
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut rows = text.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut total = 0.0;
    let mut count = 0;
    for row in rows {
        let f: Vec<&str> = row.split(',').collect();
        let num = |name: &str| f[col(name)].parse::<f64>().unwrap();
        let region: u32 = f[0].parse().unwrap();
        let v = num("volume_mm3");
        assert!((v - particles[&region]).abs() < 1e-9 * v, "region {region}");
        let r = num("radius_mm");
        assert!((4.0 / 3.0 * std::f64::consts::PI * r.powi(3) - v).abs() < 1e-6 * v);
        let i = [num("i1_mm5"), num("i2_mm5"), num("i3_mm5")];
        assert!(i[0] > 0.0 && i[0] <= i[1] && i[1] <= i[2] && i[0] + i[1] >= i[2] * (1.0 - 1e-9));
        // Of all bodies of one volume the sphere has the least polar moment.
        let sphere = 0.4 * v * r * r;
        assert!(
            i.iter().sum::<f64>() >= 3.0 * sphere * (1.0 - 1e-9),
            "{i:?} {sphere}"
        );
        let axes: Vec<[f64; 3]> = (1..=3)
            .map(|a| ["x", "y", "z"].map(|c| num(&format!("axis{a}_{c}"))))
            .collect();
        for a in 0..3 {
            for b in 0..3 {
                let d: f64 = (0..3).map(|k| axes[a][k] * axes[b][k]).sum();
                assert!((d - f64::from(u8::from(a == b))).abs() < 1e-9);
            }
        }
        // The principal frame diagonalises the tensor: sum of l_i a_i a_i^T is it.
        let tensor = [
            ("ixx_mm5", 0, 0),
            ("iyy_mm5", 1, 1),
            ("izz_mm5", 2, 2),
            ("ixy_mm5", 0, 1),
            ("iyz_mm5", 1, 2),
            ("ixz_mm5", 0, 2),
        ];
        for (name, p, q) in tensor {
            let rebuilt: f64 = (0..3).map(|a| i[a] * axes[a][p] * axes[a][q]).sum();
            assert!(
                (rebuilt - num(name)).abs() < 1e-9 * i[2],
                "{name}: {rebuilt} vs {}",
                num(name)
            );
        }
        total += v;
        count += 1;
    }
    assert_eq!(count, particles.len());

    let script = dir.path().join("in.read");
    std::fs::write(
        &script,
        format!(
            "atom_style sphere\natom_modify map array\nboundary f f f\nnewton off\n\
             communicate single vel yes\nunits si\nread_data {}\n\
             variable n equal count(all)\nvariable m equal mass(all)\n\
             print \"ATOMS ${{n}} MASS ${{m}}\"\n",
            data.display()
        ),
    )
    .unwrap();
    let o = Command::new("liggghts")
        .args([
            "-in",
            script.to_str().unwrap(),
            "-echo",
            "none",
            "-log",
            "none",
        ])
        .current_dir(dir.path())
        .stdin(std::process::Stdio::null())
        .output()
        .expect("liggghts runs (Debian's liggghts package)");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let line = stdout
        .lines()
        .find(|l| l.starts_with("ATOMS "))
        .expect(&stdout);
    let f: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(f[1].parse::<usize>().unwrap(), count);
    let mass: f64 = f[3].parse().unwrap();
    let expected_mass = tomomesh::export::DEM_DENSITY_KG_M3 * total * 1e-9;
    assert!(
        (mass - expected_mass).abs() < 1e-6 * expected_mass,
        "{mass} vs {expected_mass}"
    );

    let stl_dir = dir.path().join("m_stl");
    let check = r#"
import sys, glob, os, json
import numpy as np, meshio
out = {}
for f in sorted(glob.glob(os.path.join(sys.argv[1], "*.stl"))):
    m = meshio.read(f)
    t = m.cells_dict["triangle"]
    p = m.points.astype(float)
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    vol = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    # Closed and consistently oriented: every directed edge has its reverse as often.
    d = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    fwd, nf = np.unique(d, axis=0, return_counts=True)
    rev, nr = np.unique(d[:, ::-1], axis=0, return_counts=True)
    out[os.path.basename(f)] = [vol, bool(fwd.shape == rev.shape and (fwd == rev).all() and (nf == nr).all())]
print(json.dumps(out))
"#;
    let result: serde_json::Value = serde_json::from_str(&python(check, &[&stl_dir])).unwrap();
    assert_eq!(result.as_object().unwrap().len(), particles.len());
    for (region, v) in &particles {
        let entry = &result[format!("particle_{region}.stl")];
        let stl_volume = entry[0].as_f64().unwrap();
        // meshio merges STL vertices written as f32: volumes agree to f32 precision.
        assert!(
            (stl_volume - v).abs() < 1e-4 * v,
            "particle {region}: {stl_volume} vs {v}"
        );
        assert!(
            entry[1].as_bool().unwrap(),
            "particle {region}'s STL is not closed"
        );
    }
}

const GMSH_QUADRATIC_VOLUME: &str = r#"
import sys, json, gmsh
import numpy as np
gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
gmsh.open(sys.argv[1])
# The isoparametric volume of the 10-node tets, from Gmsh's own Jacobians.
local, weights = gmsh.model.mesh.getIntegrationPoints(11, "Gauss4")
_, det, _ = gmsh.model.mesh.getJacobians(11, local)
det = det.reshape(-1, len(weights))
types = [int(t) for t in gmsh.model.mesh.getElementTypes()]
print(json.dumps({"volume": float((det * weights).sum()), "min_det": float(det.min()),
                  "tets": int(det.shape[0]), "types": types}))
gmsh.finalize()
"#;

const DOLFINX_VOLUME: &str = r#"
import sys, json
from mpi4py import MPI
import ufl
from dolfinx import fem
from dolfinx.io import XDMFFile
with XDMFFile(MPI.COMM_WORLD, sys.argv[1], "r") as xdmf:
    mesh = xdmf.read_mesh(name="mesh")
    cells = xdmf.read_meshtags(mesh, name="cell_tags")
    mesh.topology.create_connectivity(2, 3)
    facets = xdmf.read_meshtags(mesh, name="facet_tags")
one = fem.Constant(mesh, 1.0)
print(json.dumps({"volume": fem.assemble_scalar(fem.form(one * ufl.dx)),
                  "degree": mesh.geometry.cmap.degree, "cells": len(cells.values),
                  "facets": len(facets.values)}))
"#;

/// Second order: the mid-side nodes on the sample wall lie on the cylinder, so the
/// volume Gmsh and dolfinx integrate over the curved tets is closer to the
/// cylinder's than the linear mesh's chords give; every Jacobian is positive.
#[test]
fn second_order_tets_curve_onto_the_cylinder_in_gmsh_and_dolfinx() {
    let mesh = mesh();
    let Some(tomomesh::model::SampleShape::Cylinder(c)) = mesh.sample else {
        panic!("the phantom's mesh knows its cylinder");
    };
    let z = |f: fn(f64, f64) -> f64, start: f64| mesh.points.iter().map(|p| p[2]).fold(start, f);
    let height = z(f64::max, f64::NEG_INFINITY) - z(f64::min, f64::INFINITY);
    let cylinder = std::f64::consts::PI * c.radius * c.radius * height;
    let linear: f64 = (0..mesh.tets.len()).map(|t| mesh.tet_volume(t)).sum();
    assert!(linear < cylinder, "chords lie inside the cylinder");
    let dir = tempfile::tempdir().unwrap();
    for format in [MeshFormat::Msh22, MeshFormat::Msh41Binary] {
        let path = dir.path().join(format!("q_{}.msh", format.name()));
        tomomesh::export::write_format_order(mesh, format, 2, &path).unwrap();
        let read: serde_json::Value =
            serde_json::from_str(&python(GMSH_QUADRATIC_VOLUME, &[&path])).unwrap();
        assert_eq!(
            read["tets"].as_u64(),
            Some(mesh.tets.len() as u64),
            "{format:?}"
        );
        assert!(
            read["types"]
                .as_array()
                .unwrap()
                .iter()
                .all(|t| t == 9 || t == 11),
            "{read}"
        );
        assert!(
            read["min_det"].as_f64().unwrap() > 0.0,
            "{format:?}: {read}"
        );
        let quadratic = read["volume"].as_f64().unwrap();
        assert!(
            (quadratic - cylinder).abs() < 0.25 * (cylinder - linear),
            "{format:?}: cylinder {cylinder}, linear {linear}, quadratic {quadratic}"
        );
    }
    let xdmf = dir.path().join("q.xdmf");
    tomomesh::export::write_format_order(mesh, MeshFormat::Xdmf, 2, &xdmf).unwrap();
    let out = Command::new("/usr/bin/python3")
        .arg("-c")
        .arg(DOLFINX_VOLUME)
        .arg(&xdmf)
        .output()
        .expect("Debian's python3 runs");
    assert!(
        out.status.success(),
        "dolfinx failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(read["degree"].as_u64(), Some(2), "{read}");
    assert_eq!(read["cells"].as_u64(), Some(mesh.tets.len() as u64));
    assert_eq!(read["facets"].as_u64(), Some(mesh.faces.len() as u64));
    let quadratic = read["volume"].as_f64().unwrap();
    assert!(
        (quadratic - cylinder).abs() < 0.25 * (cylinder - linear),
        "dolfinx: cylinder {cylinder}, linear {linear}, quadratic {quadratic}"
    );
    // MEDIT has no second order here: refused, nothing written.
    let medit = dir.path().join("q.mesh");
    assert!(tomomesh::export::write_format_order(mesh, MeshFormat::Medit, 2, &medit).is_err());
    assert!(!medit.exists());
}

/// The faces as PLY: plyfile reads them with the regions on both sides and the tag;
/// by the divergence theorem over each region's faces (normals from inside to
/// outside) the regions' volumes are the mesh's.
#[test]
fn plyfile_reads_the_mesh_faces_with_both_regions_and_they_enclose_the_volumes() {
    let mesh = mesh();
    let (regions, faces) = (expected(mesh), face_groups(mesh, false));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let options = tomomesh::export::ExportOptions {
        formats: vec![MeshFormat::Ply],
        ..Default::default()
    };
    let written = tomomesh::export::write(mesh, &options, &out).unwrap();
    let ply = dir.path().join("m_surface.ply");
    assert_eq!(written, std::slice::from_ref(&ply));
    let script = r#"
import sys, json
import numpy as np
from plyfile import PlyData
d = PlyData.read(sys.argv[1])
v = d["vertex"]
p = np.stack([v["x"], v["y"], v["z"]], axis=1)
f = d["face"]
tri = np.stack(f["vertex_indices"])
a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
contribution = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
volumes, tags, patches = {}, {}, {}
for i, (inside, outside, tag, patch) in enumerate(zip(f["inside"], f["outside"], f["tag"], f["patch"])):
    volumes[int(inside)] = volumes.get(int(inside), 0.0) + contribution[i]
    volumes[int(outside)] = volumes.get(int(outside), 0.0) - contribution[i]
    tags[int(tag)] = tags.get(int(tag), 0) + 1
    patches[int(patch)] = patches.get(int(patch), 0) + 1
print(json.dumps({"volumes": {str(k): v for k, v in volumes.items()}, "tags": {str(k): n for k, n in tags.items()},
                  "patches": {str(k): n for k, n in patches.items()}}))
"#;
    let read: serde_json::Value = serde_json::from_str(&python(script, &[&ply])).unwrap();
    for (&id, &(_, volume)) in &regions {
        let v = read["volumes"][id.to_string()].as_f64().unwrap();
        assert!(
            (v - volume).abs() < 1e-9 * volume,
            "region {id}: {v} vs {volume}"
        );
    }
    for (&id, &(count, _)) in &faces {
        assert_eq!(
            read["tags"][id.to_string()].as_u64(),
            Some(count as u64),
            "tag {id}"
        );
    }
    for (&id, &count) in &patch_counts(mesh) {
        assert_eq!(
            read["patches"][id.to_string()].as_u64(),
            Some(count),
            "patch {id}"
        );
    }
}

/// CGAL's own MEDIT reader (`CGAL::IO::read_MEDIT`, as its tetrahedral remeshing
/// reads meshes) builds a valid triangulation from the file with every tet in its
/// region.
#[test]
fn cgal_reads_the_medit_mesh_into_a_valid_triangulation() {
    let mesh = mesh();
    let regions = expected(mesh);
    let dir = tempfile::tempdir().unwrap();
    let reader = dir.path().join("cgal_read_medit");
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/cgal_read_medit.cpp");
    let built = Command::new(std::env::var("CXX").unwrap_or_else(|_| "c++".into()))
        .args(["-std=c++17", "-O1", "-o"])
        .arg(&reader)
        .arg(&source)
        .args(["-lgmp", "-lmpfr"])
        .output()
        .expect("a C++ compiler runs");
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let path = dir.path().join("m.mesh");
    write_format(mesh, MeshFormat::Medit, &path).unwrap();
    let out = Command::new(&reader).arg(&path).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(read["valid"], true, "{read}");
    // The count leaves CGAL's infinite vertex out.
    assert_eq!(read["vertices"].as_u64(), Some(mesh.points.len() as u64));
    let cells = read["cells"].as_object().unwrap();
    assert_eq!(cells.len(), regions.len());
    for (id, (count, _)) in &regions {
        assert_eq!(
            cells[&id.to_string()].as_u64(),
            Some(*count as u64),
            "region {id}"
        );
    }
}

/// Clumps: more spheres cover more of every particle, and the stated volume error
/// is what a Monte Carlo estimate of the spheres' union (numpy) gives.
#[test]
fn dem_clumps_state_their_volume_error() {
    let mesh = mesh();
    let regions = expected(mesh);
    let one = tomomesh::export::particle_clumps(mesh, 1, 0.9);
    let many = tomomesh::export::particle_clumps(mesh, 30, 0.9);
    assert_eq!(one.len(), regions.len() - 1);
    for (a, b) in one.iter().zip(&many) {
        assert_eq!(a.region, b.region);
        assert_eq!(a.spheres.len(), 1);
        assert!(!b.spheres.is_empty() && b.spheres.len() <= 30);
        assert!(b.volume_error >= a.volume_error, "region {}", a.region);
        assert!(
            b.volume_error > -0.6 && b.volume_error < 0.05,
            "region {}: {}",
            b.region,
            b.volume_error
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clumps.csv");
    tomomesh::export::write_clumps(&path, &many).unwrap();
    let volumes: Vec<String> = regions
        .iter()
        .filter(|(&r, _)| r != 1)
        .map(|(r, (_, v))| format!("{r}:{v}"))
        .collect();
    let script = r#"
import sys, csv, json
import numpy as np
volume = {int(k): float(v) for k, v in (a.split(":") for a in sys.argv[2:])}
spheres = {}
stated = {}
for row in csv.DictReader(open(sys.argv[1])):
    r = int(row["region"])
    spheres.setdefault(r, []).append([float(row[k]) for k in ("x_mm", "y_mm", "z_mm", "radius_mm")])
    stated[r] = float(row["volume_error"])
rng = np.random.default_rng(7)
out = {}
for r, s in spheres.items():
    s = np.array(s)
    lo = (s[:, :3] - s[:, 3:]).min(axis=0)
    hi = (s[:, :3] + s[:, 3:]).max(axis=0)
    p = lo + (hi - lo) * rng.random((200000, 3))
    inside = np.zeros(len(p), bool)
    for x, y, z, rad in s:
        inside |= ((p - [x, y, z]) ** 2).sum(axis=1) <= rad * rad
    union = inside.mean() * np.prod(hi - lo)
    out[str(r)] = [union / volume[r] - 1.0, stated[r]]
print(json.dumps(out))
"#;
    let mut args: Vec<&Path> = vec![&path];
    let volume_args: Vec<std::path::PathBuf> =
        volumes.iter().map(std::path::PathBuf::from).collect();
    args.extend(volume_args.iter().map(|p| p.as_path()));
    let read: serde_json::Value = serde_json::from_str(&python(script, &args)).unwrap();
    for (region, pair) in read.as_object().unwrap() {
        let (measured, stated) = (pair[0].as_f64().unwrap(), pair[1].as_f64().unwrap());
        // The stated error is counted on the fitting grid (24 cells per diameter).
        assert!(
            (measured - stated).abs() < 0.04,
            "region {region}: measured {measured}, stated {stated}"
        );
    }
}
