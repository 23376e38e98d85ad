//! One manifold body per particle: on the phantoms where particles touch most (a
//! granular packing of touching grains, x-ray contrast with cut particles on the
//! caps), every particle's STL, read by meshio, is one closed 2-manifold (each
//! edge on two triangles, each vertex's triangles one disk) whose genus is the one
//! the summary reports, and the voxel contacts resolved before the surfaces left
//! every particle in the labels, in one face-connected piece.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use tomomesh::export::{ExportOptions, MeshFormat};
use tomomesh::model::{LabelVolume, MATRIX_LABEL};
use tomomesh::phantom::{generate, Phantom, PhantomOptions};
use tomomesh::pipeline::MeshOutput;
use tomomesh::shared::components::{components_by, Connectivity};

/// Per STL file: bodies, edges not on two triangles, vertices whose triangles are
/// not one disk, and the genus (None unless a closed manifold).
const STL_TOPOLOGY: &str = r#"
import sys, glob, os, json
from collections import defaultdict
import meshio
out = {}
for f in sorted(glob.glob(os.path.join(sys.argv[1], "*.stl"))):
    m = meshio.read(f)
    tris = [tuple(int(x) for x in t) for t in m.cells_dict["triangle"]]
    edges = defaultdict(int)
    links = defaultdict(list)
    for a, b, c in tris:
        for u, v, w in ((a, b, c), (b, c, a), (c, a, b)):
            edges[(min(u, v), max(u, v))] += 1
            links[u].append((v, w))
    bad_edges = sum(1 for n in edges.values() if n != 2)
    bad_vertices = 0
    for link in links.values():
        nbr = defaultdict(list)
        for a, b in link:
            nbr[a].append(b)
            nbr[b].append(a)
        if any(len(n) != 2 for n in nbr.values()):
            bad_vertices += 1
            continue
        start = min(nbr)
        prev, cur, steps = start, nbr[start][0], 1
        while cur != start and steps <= len(nbr):
            nxt = nbr[cur][1] if nbr[cur][0] == prev else nbr[cur][0]
            prev, cur, steps = cur, nxt, steps + 1
        if steps != len(nbr):
            bad_vertices += 1
    parent = {v: v for v in links}
    def root(v):
        while parent[v] != v:
            parent[v] = parent[parent[v]]
            v = parent[v]
        return v
    for u, v in edges:
        parent[root(u)] = root(v)
    bodies = len({root(v) for v in links})
    euler = len(links) - len(edges) + len(tris)
    closed = bad_edges == 0 and bad_vertices == 0
    genus = (2 * bodies - euler) // 2 if closed else None
    out[os.path.basename(f)] = [bodies, bad_edges, bad_vertices, genus]
print(json.dumps(out))
"#;

fn stl_topology(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&common::python(STL_TOPOLOGY, &[dir])).unwrap()
}

fn assert_one_manifold_body_per_particle(name: &str, out: &MeshOutput) {
    let dir = tempfile::tempdir().unwrap();
    tomomesh::export::write(
        &out.mesh,
        &ExportOptions {
            formats: vec![MeshFormat::Stl],
            ..Default::default()
        },
        &dir.path().join("m.msh"),
    )
    .unwrap();
    let read = stl_topology(&dir.path().join("m_stl"));
    let read = read.as_object().unwrap();
    let s = &out.summary;
    assert_eq!(
        read.len(),
        s.particles_meshed,
        "{name}: one STL per particle"
    );
    let reported: BTreeMap<u32, Option<u32>> = s
        .region_bodies
        .iter()
        .map(|b| (b.region, b.topology.genus))
        .collect();
    for (file, t) in read {
        let [bodies, bad_edges, bad_vertices, genus] = [0, 1, 2, 3].map(|k| t[k].as_u64());
        assert_eq!(
            (bodies, bad_edges, bad_vertices),
            (Some(1), Some(0), Some(0)),
            "{name}: {file} is not one closed manifold body"
        );
        let region: u32 = file
            .trim_start_matches("particle_")
            .trim_end_matches(".stl")
            .parse()
            .unwrap();
        assert_eq!(
            genus.map(|g| g as u32),
            reported[&region],
            "{name}: {file}'s genus"
        );
    }
    let c = &s.surface_stage.contacts;
    println!("{name}: {} particles, contacts {c:?}", read.len());
    assert!(c.contacts > 0, "{name}: a phantom with contacts to resolve");
    assert_eq!(c.unresolved, 0, "{name}");
    // A few voxels per contact, none of them emptying a particle.
    assert!(
        c.voxels_added + c.voxels_removed <= c.contacts as u64 + c.pits_filled,
        "{name}: {c:?}"
    );
}

/// Resolving the contacts of a label volume leaves none, keeps every label, each
/// one face-connected piece, and changes each by a few voxels.
fn assert_contacts_resolved(name: &str, labels: &LabelVolume) {
    let mut resolved = labels.clone();
    let report = tomomesh::surface::resolve_contacts(&mut resolved);
    let again = tomomesh::surface::resolve_contacts(&mut resolved.clone());
    assert_eq!(
        (again.contacts, again.pits_filled),
        (0, 0),
        "{name}: resolving again changes something after {report:?}"
    );
    let count = |l: &LabelVolume| {
        let mut n = BTreeMap::<u32, u64>::new();
        for &x in l.data.iter().filter(|&&x| x > MATRIX_LABEL) {
            *n.entry(x).or_default() += 1;
        }
        n
    };
    let (before, after) = (count(labels), count(&resolved));
    assert_eq!(
        before.keys().collect::<Vec<_>>(),
        after.keys().collect::<Vec<_>>(),
        "{name}: every label kept"
    );
    for (l, &n) in &before {
        let change = after[l].abs_diff(n);
        assert!(
            change * 5 <= n.max(20),
            "{name}: label {l} {n} -> {}",
            after[l]
        );
    }
    let pieces = components_by(
        &resolved.data,
        Connectivity::Six,
        |l| l > MATRIX_LABEL,
        |a, b| a == b,
    );
    assert_eq!(
        pieces.count as usize,
        after.len(),
        "{name}: one face-connected piece per label"
    );
}

fn phantom(granular: bool, seed: u64) -> Phantom {
    generate(&PhantomOptions {
        size: 64,
        seed,
        xray: true,
        air_caps: !granular,
        granular,
        ..Default::default()
    })
    .expect("phantom")
}

#[test]
fn touching_grains_of_a_packing_are_each_one_manifold_body() {
    let p = phantom(true, 5);
    let out = common::run_mesh_job(&common::grey(&p), &common::job_for(&p)).expect("mesh job");
    assert_contacts_resolved("granular", &out.labels);
    assert_one_manifold_body_per_particle("granular", &out);
}

#[test]
fn cut_particles_of_an_xray_cylinder_are_each_one_manifold_body() {
    let p = phantom(false, 4);
    let out = common::run_mesh_job(&common::grey(&p), &common::job_for(&p)).expect("mesh job");
    assert_contacts_resolved("x-ray", &out.labels);
    assert_one_manifold_body_per_particle("x-ray", &out);
}
