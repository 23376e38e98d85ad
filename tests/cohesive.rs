//! Cohesive interface elements (`export.cohesive`) on a packing of touching grains,
//! where interfaces, contacts and their junction curves all occur: the split mesh
//! keeps every tet where it was, each wedge joins two copies of one triangle with
//! its normal from the lower region to the higher, and Akantu, inserting its own
//! cohesive elements on the same Gmsh physical surfaces, ends with the same number
//! of nodes and elements for every choice of faces. Gmsh reads the prisms in their
//! groups, meshio the VTK wedges; the Abaqus `COH3D6` lines are parsed apart from
//! tomomesh (no reader here takes them: CalculiX has no cohesive elements).

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::OnceLock;

use tomomesh::export::{split_for_cohesive, CohesiveFaces, ExportOptions, MeshFormat};
use tomomesh::model::mesh_math::signed_volume;
use tomomesh::model::TetMesh;
use tomomesh::phantom::{generate, PhantomOptions};

fn mesh() -> &'static TetMesh {
    static MESH: OnceLock<TetMesh> = OnceLock::new();
    MESH.get_or_init(|| {
        let p = generate(&PhantomOptions {
            size: 48,
            seed: 3,
            xray: true,
            air_caps: false,
            granular: true,
            ..Default::default()
        })
        .expect("phantom");
        common::run_mesh_job(&common::grey(&p), &common::job_for(&p))
            .expect("mesh job")
            .mesh
    })
}

use common::python;

const MODES: [(CohesiveFaces, &str); 3] = [
    (CohesiveFaces::Interfaces, "interface_"),
    (CohesiveFaces::Contacts, "contact_"),
    (CohesiveFaces::All, "interface_,contact_"),
];

/// The split keeps every tet's corners where they were, gives a wedge to each
/// chosen face and none other, orients it from the lower region to the higher,
/// and leaves no node shared across a wedge.
#[test]
fn the_split_duplicates_nodes_across_the_chosen_faces_only() {
    let mesh = mesh();
    let mut contacts_seen = false;
    for (mode, _) in MODES {
        let s = split_for_cohesive(mesh, mode);
        assert_eq!(s.tets.len(), mesh.tets.len());
        for (tet, original) in s.tets.iter().zip(&mesh.tets) {
            assert_eq!(tet.map(|v| s.original[v as usize]), *original);
        }
        for (p, &o) in s.points.iter().zip(&s.original) {
            assert_eq!(*p, mesh.points[o as usize]);
        }
        let chosen = mesh
            .face_tag
            .iter()
            .filter(|&&id| mode.selects(mesh.tags.face_tag(id).unwrap()))
            .count();
        assert_eq!(s.wedges.len(), chosen, "{mode:?}");
        assert!(chosen > 100, "{mode:?}: {chosen} faces");
        contacts_seen |= mode == CohesiveFaces::Contacts;
        // The regions of the tets at each split node.
        let mut regions_at: Vec<BTreeSet<u32>> = vec![BTreeSet::new(); s.points.len()];
        for (tet, &r) in s.tets.iter().zip(&mesh.tet_region) {
            for &v in tet {
                regions_at[v as usize].insert(r);
            }
        }
        // The regions around each node of the mesh itself.
        let mut regions_of_original: Vec<BTreeSet<u32>> = vec![BTreeSet::new(); mesh.points.len()];
        for (tet, &r) in mesh.tets.iter().zip(&mesh.tet_region) {
            for &v in tet {
                regions_of_original[v as usize].insert(r);
            }
        }
        let mut rim_nodes = 0;
        for (w, &tag) in s.wedges.iter().zip(&s.wedge_tags) {
            let (bottom, top) = (&w[..3], &w[3..]);
            let (lo, hi) = match mesh.tags.face_tag(tag).unwrap() {
                tomomesh::model::FaceTag::Interface(p) => (1, p),
                tomomesh::model::FaceTag::Contact(a, b) => (a, b),
                other => panic!("a wedge on {other:?}"),
            };
            for k in 0..3 {
                let original = s.original[bottom[k] as usize];
                assert_eq!(original, s.original[top[k] as usize]);
                if bottom[k] == top[k] {
                    // One node for both sides only on the rim of a patch, where a
                    // third region joins them through faces without wedges (the
                    // tip of a crack); never when every interface is cut.
                    assert_ne!(mode, CohesiveFaces::All, "a wedge on one node");
                    assert!(regions_of_original[original as usize].len() > 2);
                    rim_nodes += 1;
                    continue;
                }
                assert!(regions_at[bottom[k] as usize].contains(&lo));
                assert!(!regions_at[bottom[k] as usize].contains(&hi));
                assert!(regions_at[top[k] as usize].contains(&hi));
            }
            // The normal of 1-2-3 points away from the lower region's tet on it.
            let tet = s
                .tets
                .iter()
                .zip(&mesh.tet_region)
                .find(|(t, r)| **r == lo && bottom.iter().all(|v| t.contains(v)))
                .expect("the lower region's tet on the face")
                .0;
            let apex = *tet.iter().find(|v| !bottom.contains(v)).unwrap();
            let p = |v: u32| s.points[v as usize];
            assert!(signed_volume(p(bottom[0]), p(bottom[1]), p(bottom[2]), p(apex)) < 0.0);
        }
        println!(
            "{mode:?}: {} wedges, {rim_nodes} wedge corners on a patch's rim",
            s.wedges.len()
        );
        if mode == CohesiveFaces::All {
            // No node is shared by two regions any more.
            for (v, regions) in regions_at.iter().enumerate() {
                assert!(regions.len() <= 1, "node {v} in {regions:?}");
            }
        }
    }
    assert!(contacts_seen);
}

/// Akantu inserts its own cohesive elements on the physical surfaces of the
/// conforming Gmsh file (numbered apart with `gmsh_unique_ids`, as Akantu keys
/// names by id alone) and duplicates the nodes itself: the same counts as
/// tomomesh's split, junction curves included.
#[test]
fn akantu_inserting_on_the_same_surfaces_gets_the_same_nodes_and_elements() {
    let mesh = mesh();
    let dir = tempfile::tempdir().unwrap();
    let conforming = dir.path().join("conforming.msh");
    tomomesh::export::write(
        mesh,
        &ExportOptions {
            formats: vec![MeshFormat::Msh22],
            gmsh_unique_ids: true,
            ..Default::default()
        },
        &conforming,
    )
    .unwrap();
    let script = r#"
import sys, re, akantu as aka
path, prefixes = sys.argv[1], sys.argv[2].split(",")
names = re.findall(r'^(\d) \d+ "([^"]+)"', open(path).read(), re.M)
surfaces = [n for d, n in names if d == "2" and any(n.startswith(p) for p in prefixes)]
volumes = [n for d, n in names if d == "3"]
dat = "model solid_mechanics_model_cohesive [\n  cohesive_inserter [\n"
dat += "    cohesive_surfaces = [" + ", ".join(surfaces) + "]\n  ]\n"
for v in volumes:
    dat += f"  material elastic [\n    name = {v}\n    rho = 1\n    E = 1\n    nu = 0.2\n  ]\n"
for s in surfaces:
    dat += f"  material cohesive_linear [\n    name = {s}\n    beta = 1\n    G_c = 1\n    sigma_c = 1\n  ]\n"
dat += "]\n"
open(path + ".dat", "w").write(dat)
aka.parseInput(path + ".dat")
mesh = aka.Mesh(3)
mesh.read(path)
model = aka.SolidMechanicsModelCohesive(mesh)
model.initFull(_analysis_method=aka._static, _is_extrinsic=False)
print(mesh.getNbNodes(), mesh.getNbElement(type=aka._cohesive_3d_6))
"#;
    for (mode, prefixes) in MODES {
        let s = split_for_cohesive(mesh, mode);
        let out = python(script, &[&conforming, Path::new(prefixes)]);
        let counts: Vec<usize> = out.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(
            counts,
            vec![s.points.len(), s.wedges.len()],
            "{mode:?}: Akantu's nodes and cohesive elements against tomomesh's"
        );
    }
}

/// Gmsh reads the prisms in one volume group `cohesive_<tag>` per face tag, with
/// the split mesh's nodes; meshio reads the VTK wedges beside the VTU; the Abaqus
/// file has a `COH3D6` per wedge, numbered after the tets, whose nodes 1-3 and 4-6
/// are at the same points, in `*ELSET`s per tag and `cohesive` over them.
#[test]
fn gmsh_meshio_and_the_abaqus_file_carry_the_wedges_in_their_groups() {
    let mesh = mesh();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let written = tomomesh::export::write(
        mesh,
        &ExportOptions {
            formats: vec![MeshFormat::Msh22, MeshFormat::Vtu, MeshFormat::Abaqus],
            cohesive: CohesiveFaces::All,
            ..Default::default()
        },
        &out,
    )
    .unwrap();
    let s = split_for_cohesive(mesh, CohesiveFaces::All);
    let mut per_tag: BTreeMap<String, usize> = BTreeMap::new();
    for &tag in &s.wedge_tags {
        *per_tag
            .entry(format!("cohesive_{}", mesh.tags.face_name(tag).unwrap()))
            .or_default() += 1;
    }
    let gmsh = r#"
import sys, json, gmsh
gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
gmsh.open(sys.argv[1])
groups = {}
for dim, tag in gmsh.model.getPhysicalGroups(3):
    name = gmsh.model.getPhysicalName(dim, tag)
    if not name.startswith("cohesive_"):
        continue
    n = 0
    for e in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
        types, tags, _ = gmsh.model.mesh.getElements(dim, e)
        n += sum(len(t) for ty, t in zip(types, tags) if ty == 6)
    groups[name] = n
nodes = len(gmsh.model.mesh.getNodes()[0])
print(json.dumps({"groups": groups, "nodes": nodes}))
"#;
    let read: serde_json::Value = serde_json::from_str(&python(gmsh, &[&out])).unwrap();
    assert_eq!(read["nodes"].as_u64().unwrap() as usize, s.points.len());
    let groups: BTreeMap<String, usize> = read["groups"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_u64().unwrap() as usize))
        .collect();
    assert_eq!(groups, per_tag, "Gmsh's prisms per group");

    let vtu = dir.path().join("m_cohesive.vtu");
    assert!(written.contains(&vtu), "{written:?}");
    let meshio = r#"
import sys, meshio
m = meshio.read(sys.argv[1])
print(len(m.cells_dict["wedge"]), len(m.points))
"#;
    let counts: Vec<usize> = python(meshio, &[&vtu])
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(counts, vec![s.wedges.len(), s.points.len()]);

    let inp = std::fs::read_to_string(dir.path().join("m.inp")).unwrap();
    let mut nodes: BTreeMap<usize, [f64; 3]> = BTreeMap::new();
    let mut wedges: Vec<(usize, Vec<usize>)> = Vec::new();
    let mut sets: BTreeMap<String, usize> = BTreeMap::new();
    let mut section = String::new();
    for line in inp.lines() {
        if line.starts_with('*') {
            section = line.to_ascii_uppercase();
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if section.starts_with("*NODE") {
            let v: Vec<f64> = fields[1..].iter().map(|x| x.parse().unwrap()).collect();
            nodes.insert(fields[0].parse().unwrap(), [v[0], v[1], v[2]]);
        } else if section.contains("TYPE=COH3D6") {
            let ids: Vec<usize> = fields.iter().map(|x| x.parse().unwrap()).collect();
            let set = section.split("ELSET=").nth(1).unwrap().to_ascii_lowercase();
            *sets.entry(set).or_default() += 1;
            wedges.push((ids[0], ids[1..].to_vec()));
        }
    }
    assert_eq!(nodes.len(), s.points.len());
    assert_eq!(wedges.len(), s.wedges.len());
    assert_eq!(sets, per_tag, "COH3D6 per *ELSET");
    for (id, w) in &wedges {
        assert!(
            *id > mesh.tets.len(),
            "element {id} numbered among the tets"
        );
        assert_eq!(w.len(), 6);
        for k in 0..3 {
            assert_ne!(w[k], w[k + 3]);
            assert_eq!(nodes[&w[k]], nodes[&w[k + 3]], "element {id}");
        }
    }
    assert!(inp.contains("*ELSET, ELSET=cohesive\n"));
}

/// Cohesive elements are refused, before any work, with second-order tets and in
/// the formats that cannot carry them.
#[test]
fn cohesive_options_that_cannot_be_written_are_refused_up_front() {
    for (formats, order) in [
        (vec![MeshFormat::Xdmf], 1),
        (vec![MeshFormat::Msh41], 1),
        (vec![MeshFormat::Medit], 1),
        (vec![MeshFormat::Msh22], 2),
    ] {
        let mut config = tomomesh::pipeline::JobConfig::default();
        config.export.formats = formats.clone();
        config.export.order = order;
        config.export.cohesive = CohesiveFaces::Interfaces;
        let Err(err) = tomomesh::pipeline::Job::new(config) else {
            panic!("{formats:?} at order {order} accepted");
        };
        let text = err.to_string();
        assert!(text.contains("cohesive"), "{formats:?} {order}: {text}");
    }
}
