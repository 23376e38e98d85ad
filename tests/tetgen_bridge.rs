//! The TetGen bridge: a valid PLC meshes; an invalid one comes back as an error with
//! TetGen's reason while this process keeps running.

use tomomesh::mesh::{mesh as mesh_complex, tetgen::Tetgen, MeshOptions, TetMesher};
use tomomesh::model::{FaceTag, SampleFace, SurfaceComplex, SurfaceTriangle};
use tomomesh::surface::check_complex;

/// Adds an axis-aligned cube [lo, hi]^3 with outward normals, labelled `inside`
/// against `outside`.
fn add_cube(
    c: &mut SurfaceComplex,
    lo: [f64; 3],
    hi: [f64; 3],
    inside: u32,
    outside: u32,
    tag: FaceTag,
) {
    let base = c.vertices.len() as u32;
    for k in 0..8 {
        c.vertices.push([
            if k & 1 == 0 { lo[0] } else { hi[0] },
            if k & 2 == 0 { lo[1] } else { hi[1] },
            if k & 4 == 0 { lo[2] } else { hi[2] },
        ]);
    }
    // Quads with outward orientation, corners indexed by the bit pattern above.
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    for q in quads {
        for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
            c.triangles.push(SurfaceTriangle {
                vertices: tri.map(|v| base + v),
                inside,
                outside,
                tag,
            });
        }
    }
}

fn cube_in_box(inner_lo: [f64; 3], inner_hi: [f64; 3]) -> SurfaceComplex {
    let mut c = SurfaceComplex::default();
    add_cube(&mut c, [0.0; 3], [10.0; 3], 1, 0, FaceTag::Lateral);
    add_cube(&mut c, inner_lo, inner_hi, 2, 1, FaceTag::Interface(2));
    c.region_seeds.push((1, [0.5, 0.5, 0.5]));
    c.region_seeds.push((
        2,
        [
            (inner_lo[0] + inner_hi[0]) / 2.0,
            (inner_lo[1] + inner_hi[1]) / 2.0,
            (inner_lo[2] + inner_hi[2]) / 2.0,
        ],
    ));
    c
}

#[test]
fn nested_cubes_mesh_into_two_regions() {
    let complex = cube_in_box([3.0; 3], [7.0; 3]);
    let check = check_complex(&complex).unwrap();
    assert!(check.is_valid(), "{check:?}");
    let mesh = mesh_complex(
        &complex,
        &MeshOptions {
            max_tet_volume: Some(1.0),
            ..Default::default()
        },
        &Tetgen,
    )
    .unwrap()
    .mesh;
    let mut volumes = [0.0f64; 3];
    for t in 0..mesh.tets.len() {
        let v = mesh.tet_volume(t);
        assert!(v > 0.0);
        volumes[mesh.tet_region[t] as usize] += v;
    }
    assert!((volumes[2] - 64.0).abs() < 1e-9, "{volumes:?}");
    assert!((volumes[1] - 936.0).abs() < 1e-9, "{volumes:?}");
    let interface_id = mesh.tags.face_id(FaceTag::Interface(2)).unwrap();
    let interface_area: f64 = mesh
        .faces
        .iter()
        .zip(&mesh.face_tag)
        .filter(|(_, &t)| t == interface_id)
        .map(|(f, _)| {
            let [a, b, c] = f.map(|i| mesh.points[i as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let w = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                u[1] * w[2] - u[2] * w[1],
                u[2] * w[0] - u[0] * w[2],
                u[0] * w[1] - u[1] * w[0],
            ];
            0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
        })
        .sum();
    assert!(
        (interface_area - 96.0).abs() < 1e-9,
        "interface area {interface_area}"
    );
}

#[test]
fn cgal_finds_intersecting_cubes() {
    // The inner cube pokes through the outer box.
    let complex = cube_in_box([3.0; 3], [12.0, 7.0, 7.0]);
    let check = check_complex(&complex).unwrap();
    assert!(check.self_intersections > 0, "{check:?}");
    assert!(!check.intersecting_pairs.is_empty());
}

#[test]
fn tetgen_error_on_intersecting_surfaces_keeps_caller_alive() {
    let mut complex = SurfaceComplex::default();
    add_cube(
        &mut complex,
        [0.0; 3],
        [4.0; 3],
        2,
        0,
        FaceTag::Cut(2, SampleFace::Lateral),
    );
    add_cube(
        &mut complex,
        [2.0, 2.0, 2.0],
        [6.0, 5.0, 7.0],
        3,
        0,
        FaceTag::Cut(3, SampleFace::Lateral),
    );
    complex.region_seeds.push((2, [0.5; 3]));
    complex.region_seeds.push((3, [5.5, 4.5, 6.5]));
    // Straight to TetGen, without the CGAL pre-check, so that TetGen itself fails.
    let err = Tetgen.mesh(&complex, &MeshOptions::default()).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, tomomesh::Error::Backend { .. }), "{err}");
    assert!(text.contains("TetGen"), "{text}");
    assert!(text.contains("self-intersecting"), "{text}");
    assert!(
        text.contains("particle_2_cut") && text.contains("particle_3_cut"),
        "{text}"
    );
    // Still alive, and TetGen still usable afterwards.
    let ok = cube_in_box([3.0; 3], [7.0; 3]);
    assert!(Tetgen.mesh(&ok, &MeshOptions::default()).is_ok());
}
