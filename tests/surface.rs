//! The surface stage on labelled phantoms of both contrasts: one closed, intersection-
//! free complex with every particle, volumes kept, the sample surface exact.

mod common;

use std::collections::HashMap;
use std::sync::OnceLock;

use common::label_scan;
use tomomesh::model::mesh_math::{cross, dot, sub};
use tomomesh::model::{
    Cylinder, FaceTag, LabelVolume, SampleShape, SurfaceComplex, MATRIX_LABEL, OUTSIDE_LABEL,
};
use tomomesh::pipeline::Labelled as Labelling;
use tomomesh::surface::{
    build as build_surface, RemeshOptions, SizingOptions, Smoothing, SurfaceOptions, SurfaceReport,
};
use tomomesh::surface::{cgal::Cgal, check_complex};

/// The smoothed complex without remeshing: one vertex per voxel corner, which the
/// smoothing tests reason about.
fn smoothed() -> SurfaceOptions {
    SurfaceOptions {
        remesh: RemeshOptions::off(),
        ..SurfaceOptions::default()
    }
}

/// Labels of a 96^3 phantom (neutron seed 5, x-ray seed 6) with its fitted cylinder.
fn labelled(xray: bool) -> &'static Labelling {
    static NEUTRON: OnceLock<Labelling> = OnceLock::new();
    static XRAY: OnceLock<Labelling> = OnceLock::new();
    let cell = if xray { &XRAY } else { &NEUTRON };
    cell.get_or_init(|| {
        let p = common::phantom(96, if xray { 6 } else { 5 }, xray);
        label_scan(&common::grey(&p), &common::job_for(&p)).expect("labelling")
    })
}

fn surface(l: &Labelling, options: &SurfaceOptions) -> (SurfaceComplex, SurfaceReport) {
    build_surface(&l.labels, Some(l.report.imaging.sample), options, &Cgal).expect("surface")
}

fn voxel_volumes(labels: &LabelVolume) -> Vec<f64> {
    let max = labels.data.iter().copied().max().unwrap() as usize;
    let mut v = vec![0.0; max + 1];
    for &l in labels.data.iter() {
        v[l as usize] += labels.grid.voxel_volume();
    }
    v
}

/// Volume enclosed by each label's faces (outward normals), index = label.
fn enclosed_volumes(c: &SurfaceComplex, max_label: usize) -> Vec<f64> {
    let mut v = vec![0.0; max_label + 1];
    for t in &c.triangles {
        let [a, b, d] = t.vertices.map(|i| c.vertices[i as usize]);
        let tet = dot(a, cross(b, d)) / 6.0;
        v[t.inside as usize] += tet;
        v[t.outside as usize] -= tet;
    }
    v
}

/// Every property the issue asks of a smoothed complex.
fn assert_valid_complex(
    l: &Labelling,
    c: &SurfaceComplex,
    report: &SurfaceReport,
    volume_tolerance: f64,
) {
    let check = check_complex(c).unwrap();
    assert!(check.is_valid(), "{check:?}");
    // Every particle that went in is a closed region with a seed.
    let particles = l.measures.particles.len();
    assert!(particles > 20, "{particles} particles");
    let max_label = particles + 1;
    let mut present = vec![false; max_label + 1];
    for t in &c.triangles {
        present[t.inside as usize] = true;
    }
    for label in MATRIX_LABEL..=max_label as u32 {
        assert!(present[label as usize], "region {label} lost");
        assert!(
            c.region_seeds.iter().any(|(s, _)| *s == label),
            "region {label} has no seed"
        );
    }
    // The per-particle report covers every particle, each with real triangles.
    assert_eq!(
        report.particles.len(),
        particles,
        "one surface report per particle"
    );
    assert!(report
        .particles
        .iter()
        .all(|p| p.triangles >= 4 && p.min_angle_deg > 0.0 && p.label >= 2));
    // Volumes within the tolerance (1 %) of the voxel volumes, for every particle
    // and the matrix: those of the labels with their voxel contacts resolved, as
    // the surface stage meshes them (a few voxels per contact).
    let mut resolved = l.labels.clone();
    let contacts = tomomesh::surface::resolve_contacts(&mut resolved);
    assert_eq!(report.contacts, contacts, "the report's contacts");
    let target = voxel_volumes(&resolved);
    let got = enclosed_volumes(c, max_label);
    for label in MATRIX_LABEL as usize..=max_label {
        let e = (got[label] - target[label]).abs() / target[label];
        assert!(
            e < volume_tolerance,
            "region {label}: {} vs {} mm^3",
            got[label],
            target[label]
        );
    }
    // Within a voxel of the voxel boundary.
    assert!(
        report.smoothing.max_displacement_vox <= 1.0,
        "{}",
        report.smoothing.max_displacement_vox
    );
    // Outer vertices on the analytic cylinder: radius exact to 1e-6 relative on the
    // lateral faces, top and bottom planar.
    assert_eq!(
        report.outer_faces_off_shape, 0,
        "every outer face on the cylinder"
    );
    let cyl = l.report.imaging.sample.as_cylinder().expect("a cylinder");
    let radius =
        |p: [f64; 3]| ((p[0] - cyl.centre[0]).powi(2) + (p[1] - cyl.centre[1]).powi(2)).sqrt();
    let mut cut_on_lateral = 0;
    let mut cut_on_caps = 0;
    for t in c.triangles.iter().filter(|t| t.outside == OUTSIDE_LABEL) {
        let p = t.vertices.map(|v| c.vertices[v as usize]);
        let on_cap = |q: [f64; 3]| q[2] == cyl.z_max || q[2] == cyl.z_min;
        let on_lateral = |q: [f64; 3]| (radius(q) - cyl.radius).abs() <= 1e-6 * cyl.radius;
        for q in p {
            assert!(
                on_cap(q) || on_lateral(q),
                "outer vertex {q:?} of {:?} at radius {} (cylinder {}), z {} ({}..{})",
                t.tag,
                radius(q),
                cyl.radius,
                q[2],
                cyl.z_min,
                cyl.z_max
            );
        }
        if let FaceTag::Cut(..) = t.tag {
            if p.iter().all(|&q| on_cap(q)) {
                cut_on_caps += 1;
            } else if p.iter().all(|&q| on_lateral(q)) {
                cut_on_lateral += 1;
            }
        }
    }
    assert!(
        cut_on_lateral > 0 && cut_on_caps > 0,
        "particles cut by the lateral surface and the caps"
    );
    // Junction curves run along edges where the patches change.
    let mut edge_tags: HashMap<(u32, u32), Vec<(FaceTag, bool)>> = HashMap::new();
    for t in &c.triangles {
        let n = cross(
            sub(
                c.vertices[t.vertices[1] as usize],
                c.vertices[t.vertices[0] as usize],
            ),
            sub(
                c.vertices[t.vertices[2] as usize],
                c.vertices[t.vertices[0] as usize],
            ),
        );
        for k in 0..3 {
            let (a, b) = (t.vertices[k], t.vertices[(k + 1) % 3]);
            edge_tags
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push((t.tag, n[2].abs() > 0.9 * dot(n, n).sqrt()));
        }
    }
    assert!(!c.junctions.is_empty());
    for curve in &c.junctions {
        for w in curve.windows(2) {
            let tags = &edge_tags[&(w[0].min(w[1]), w[0].max(w[1]))];
            assert!(
                tags.len() != 2 || tags[0].0 != tags[1].0 || tags[0].1 != tags[1].1,
                "junction edge {w:?} inside one patch: {tags:?}"
            );
        }
    }
}

#[test]
fn taubin_complex_is_closed_exact_and_keeps_volumes_neutron() {
    let l = labelled(false);
    let (c, report) = surface(l, &smoothed());
    assert_valid_complex(l, &c, &report, 0.01);
    assert!(report.smoothing.max_displacement_vox > 0.3, "it smoothed");
}

#[test]
fn taubin_complex_is_closed_exact_and_keeps_volumes_xray() {
    let l = labelled(true);
    let (c, report) = surface(l, &smoothed());
    assert_valid_complex(l, &c, &report, 0.01);
}

#[test]
fn hc_and_laplace_complexes_are_valid_too() {
    let l = labelled(false);
    // Laplace shrinks most; the correction (contacts included) makes it up too.
    for (smoothing, tolerance) in [(Smoothing::Hc, 0.01), (Smoothing::Laplace, 0.01)] {
        let options = SurfaceOptions {
            smoothing,
            ..smoothed()
        };
        let (c, report) = surface(l, &options);
        assert_valid_complex(l, &c, &report, tolerance);
    }
}

#[test]
fn unsmoothed_faces_carry_the_labels_on_either_side() {
    let l = labelled(true);
    let options = SurfaceOptions {
        smoothing: Smoothing::None,
        ..smoothed()
    };
    // Without a sample shape the faces stay on the voxel boundary: half a voxel
    // along the normal on either side is a voxel centre.
    let (c, _) = build_surface(&l.labels, None, &options, &Cgal).unwrap();
    // The faces are those of the labels with their voxel contacts resolved.
    let mut resolved = l.labels.clone();
    tomomesh::surface::resolve_contacts(&mut resolved);
    let grid = l.labels.grid;
    let label_at = |p: [f64; 3]| -> u32 {
        let idx = [2, 1, 0].map(|k| ((p[k] - grid.origin[k]) / grid.spacing[k]).round() as i64);
        if (0..3).any(|a| idx[a] < 0 || idx[a] >= grid.shape[a] as i64) {
            OUTSIDE_LABEL
        } else {
            resolved.data[[idx[0] as usize, idx[1] as usize, idx[2] as usize]]
        }
    };
    for t in &c.triangles {
        let p = t.vertices.map(|v| c.vertices[v as usize]);
        let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        let len = dot(n, n).sqrt();
        let centroid = [0, 1, 2].map(|k| (p[0][k] + p[1][k] + p[2][k]) / 3.0);
        let step = |s: f64| [0, 1, 2].map(|k| centroid[k] + s * 0.5 * grid.spacing[k] * n[k] / len);
        assert_eq!(label_at(step(-1.0)), t.inside, "{t:?}");
        assert_eq!(label_at(step(1.0)), t.outside, "{t:?}");
    }
}

#[test]
fn same_surface_whatever_the_thread_count() {
    let l = labelled(false);
    let remeshed = SurfaceOptions {
        remesh: RemeshOptions::uniform(2.0 * l.labels.grid.spacing[0]),
        ..SurfaceOptions::default()
    };
    let graded = SurfaceOptions {
        remesh: RemeshOptions::graded(SizingOptions::from_size(4.0 * l.labels.grid.spacing[0])),
        ..SurfaceOptions::default()
    };
    for options in [smoothed(), remeshed, graded] {
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| surface(l, &options).0)
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.vertices, b.vertices);
        assert_eq!(a.triangles, b.triangles);
        assert_eq!(a.region_seeds, b.region_seeds);
    }
}

#[test]
fn a_box_sample_keeps_planar_cut_faces() {
    // Three particles in a box of matrix, two of them cut by the box faces.
    let mut data = ndarray::Array3::from_elem((20, 22, 24), MATRIX_LABEL);
    let grid = tomomesh::model::Grid::new([20, 22, 24], [0.5, 0.5, 0.5]);
    for ((z, y, x), v) in data.indexed_iter_mut() {
        let d = |c: [f64; 3]| {
            ((z as f64 - c[0]).powi(2) + (y as f64 - c[1]).powi(2) + (x as f64 - c[2]).powi(2))
                .sqrt()
        };
        if d([10.0, 11.0, 12.0]) < 5.0 {
            *v = 2;
        } else if d([2.0, 4.0, 20.0]) < 4.5 {
            *v = 3;
        } else if d([18.0, 18.0, 3.0]) < 4.0 {
            *v = 4;
        }
    }
    let labels = LabelVolume::new(grid, data);
    let lo = grid.world_f([-0.5; 3]);
    let hi = grid.world_f([19.5, 21.5, 23.5]);
    let shape = SampleShape::Box(tomomesh::model::SampleBox { min: lo, max: hi });
    let (c, report) = build_surface(&labels, Some(shape), &smoothed(), &Cgal).unwrap();
    assert!(check_complex(&c).unwrap().is_valid());
    assert!(
        report.smoothing.max_particle_volume_error < 0.01,
        "{report:?}"
    );
    for t in c.triangles.iter().filter(|t| t.outside == OUTSIDE_LABEL) {
        for v in t.vertices {
            let p = c.vertices[v as usize];
            assert!(
                (0..3).any(|k| p[k] == lo[k] || p[k] == hi[k]),
                "outer vertex {p:?} off the box"
            );
        }
    }
    let cut: std::collections::BTreeSet<u32> = c
        .triangles
        .iter()
        .filter_map(|t| match t.tag {
            FaceTag::Cut(l, _) => Some(l),
            _ => None,
        })
        .collect();
    assert_eq!(cut, [3, 4].into_iter().collect());
}

#[test]
fn a_cylinder_that_does_not_fit_the_labels_is_refused() {
    let l = labelled(false);
    let mut wrong: Cylinder = l.report.imaging.sample.as_cylinder().expect("a cylinder");
    wrong.radius *= 0.8;
    let err = build_surface(
        &l.labels,
        Some(SampleShape::Cylinder(wrong)),
        &smoothed(),
        &Cgal,
    )
    .unwrap_err();
    assert!(matches!(err, tomomesh::Error::Stage { .. }), "{err}");
    assert!(err.to_string().contains("from the sample shape"), "{err}");
}

#[test]
fn tetgen_meshes_the_smoothed_complex_keeping_every_face_and_tag() {
    use tomomesh::mesh::{mesh, tetgen::Tetgen, MeshOptions};
    let l = labelled(true);
    let (c, _) = surface(l, &smoothed());
    let edge = 3.0 * l.labels.grid.spacing[0];
    let options = MeshOptions {
        max_tet_volume: Some(edge.powi(3) / (6.0 * 2f64.sqrt())),
        ..MeshOptions::default()
    };
    let mesh = mesh(&c, &options, &Tetgen)
        .expect("TetGen meshes the complex")
        .mesh;
    let regions: std::collections::BTreeSet<u32> = mesh.tet_region.iter().copied().collect();
    assert_eq!(
        regions.len(),
        l.measures.particles.len() + 1,
        "one region per particle and the matrix"
    );
    // Every surface triangle is a mesh face with its tag, between tets of its two sides.
    let mut tet_sides: HashMap<[u32; 3], Vec<u32>> = HashMap::new();
    for (t, tet) in mesh.tets.iter().enumerate() {
        for skip in 0..4 {
            let mut f: Vec<u32> = (0..4).filter(|&k| k != skip).map(|k| tet[k]).collect();
            f.sort_unstable();
            tet_sides
                .entry([f[0], f[1], f[2]])
                .or_default()
                .push(mesh.tet_region[t]);
        }
    }
    let mut face_tags: HashMap<[u32; 3], u32> = HashMap::new();
    for (f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let mut k = *f;
        k.sort_unstable();
        face_tags.insert(k, id);
    }
    // TetGen keeps the input points first, in order (-Y adds none on the surface).
    for t in &c.triangles {
        let mut k = t.vertices;
        k.sort_unstable();
        let id = face_tags
            .get(&k)
            .unwrap_or_else(|| panic!("triangle {k:?} lost"));
        assert_eq!(mesh.tags.face_tag(*id), Some(t.tag));
        let mut sides = tet_sides[&k].clone();
        sides.sort_unstable();
        let mut expected: Vec<u32> = [t.inside, t.outside]
            .into_iter()
            .filter(|&l| l != 0)
            .collect();
        expected.sort_unstable();
        assert_eq!(sides, expected, "triangle {k:?} ({:?})", t.tag);
    }
}

#[test]
fn remeshed_complex_stays_closed_exact_and_keeps_volumes() {
    for xray in [false, true] {
        let l = labelled(xray);
        let options = SurfaceOptions {
            remesh: RemeshOptions::uniform(2.0 * l.labels.grid.spacing[0]),
            ..SurfaceOptions::default()
        };
        let (c, report) = surface(l, &options);
        let remesh = report.remesh.as_ref().expect("remeshing report");
        assert!(remesh.failed.is_none(), "{remesh:?}");
        assert!(
            remesh.triangles_after * 2 < remesh.triangles_before,
            "remeshing to two voxels halves the triangles at least: {remesh:?}"
        );
        assert!(
            remesh.patches_kept_smoothed * 10 < remesh.patches,
            "{remesh:?}"
        );
        assert_valid_complex(l, &c, &report, 0.01);
    }
}

#[test]
fn resampled_junctions_keep_the_complex_closed_and_every_tag() {
    let l = labelled(false);
    let mut uniform = SurfaceOptions {
        remesh: RemeshOptions::uniform(2.0 * l.labels.grid.spacing[0]),
        ..SurfaceOptions::default()
    };
    uniform.remesh.resample_junctions = false;
    let plain = surface(l, &uniform).0;
    let mut options = uniform;
    options.remesh.resample_junctions = true;
    let (c, report) = surface(l, &options);
    let remesh = report.remesh.as_ref().expect("remeshing report");
    assert!(remesh.failed.is_none(), "{remesh:?}");
    assert!(remesh.junction_vertices_removed > 100, "{remesh:?}");
    assert_valid_complex(l, &c, &report, 0.01);
    let tags = |c: &SurfaceComplex| -> std::collections::BTreeSet<FaceTag> {
        c.triangles.iter().map(|t| t.tag).collect()
    };
    assert_eq!(tags(&c), tags(&plain));
    // Fewer vertices on the junction curves than without resampling.
    let on_curves = |c: &SurfaceComplex| c.junctions.iter().map(Vec::len).sum::<usize>();
    assert!(on_curves(&c) < on_curves(&plain));
}

/// Labels of a 96^3 neutron phantom in a three-voxel container tube.
fn container_labels(seed: u64) -> Labelling {
    let p = tomomesh::phantom::generate(&tomomesh::phantom::PhantomOptions {
        size: 96,
        seed,
        container_wall_vox: 3.0,
        ..tomomesh::phantom::PhantomOptions::default()
    })
    .expect("phantom");
    label_scan(&common::grey(&p), &common::job_for(&p)).expect("labelling")
}

/// On this phantom in a container tube, with the junction curves kept, graded
/// patches' remeshed triangles intersect a neighbour: they go back to their smoothed triangles only around
/// the intersection, not wholly, and the complex stays valid.
#[test]
fn intersecting_graded_patches_are_put_back_only_around_the_intersection() {
    // Seed 5: of seeds 1-6 it puts back two patches and keeps none smoothed (seeds
    // 1 and 2 keep one and two smoothed since the voxel contacts are resolved).
    let l = container_labels(5);
    let mut options = SurfaceOptions::default();
    options.remesh.resample_junctions = false;
    let (c, report) = surface(&l, &options);
    let remesh = report.remesh.as_ref().expect("remeshing report");
    assert!(remesh.failed.is_none(), "{remesh:?}");
    assert!(remesh.patches_put_back_locally > 0, "{remesh:?}");
    assert_eq!(remesh.patches_kept_smoothed, 0, "{remesh:?}");
    assert_valid_complex(&l, &c, &report, 0.01);
}

/// On this phantom in a container tube (seed 4), remeshing with every junction
/// curve resampled used to leave triangles intersecting that putting patches back
/// could not mend, where two curves had been collapsed into one edge; the
/// resampling now refuses that collapse, and the retry that keeps the curves around
/// the patches put back is not needed (on seeds 1-6). Either way the remeshing is
/// not lost and the complex stays valid.
#[test]
fn junction_resampling_on_a_container_phantom_keeps_the_remeshing() {
    let l = container_labels(4);
    let mut options = SurfaceOptions::default();
    options.remesh.resample_junctions = true;
    let (c, report) = surface(&l, &options);
    let remesh = report.remesh.as_ref().expect("remeshing report");
    assert!(remesh.failed.is_none(), "{remesh:?}");
    assert_eq!(remesh.junction_resampling_retries, 0, "{remesh:?}");
    assert!(remesh.junction_vertices_removed > 1000, "{remesh:?}");
    assert!(
        remesh.triangles_after * 3 < remesh.triangles_before,
        "{remesh:?}"
    );
    assert_valid_complex(&l, &c, &report, 0.01);
}

/// Graded sizes from one to four voxels: the complex stays closed, conforming and
/// volume-exact, every tag stays, the sizes span the range, and the surface has
/// fewer triangles than the uniform two-voxel remeshing (these phantoms' particles
/// are from three voxels in radius, so curvature keeps most sizes near the minimum).
#[test]
fn graded_complex_stays_closed_exact_keeps_every_tag_and_is_coarser() {
    for xray in [false, true] {
        let l = labelled(xray);
        let voxel = l.labels.grid.spacing[0];
        let uniform = surface(
            l,
            &SurfaceOptions {
                remesh: RemeshOptions::uniform(2.0 * voxel),
                ..SurfaceOptions::default()
            },
        );
        let options = SurfaceOptions {
            remesh: RemeshOptions::graded(SizingOptions::from_size(4.0 * voxel)),
            ..SurfaceOptions::default()
        };
        let (c, report) = surface(l, &options);
        let remesh = report.remesh.as_ref().expect("remeshing report");
        assert!(remesh.failed.is_none(), "{remesh:?}");
        let sizing = remesh.sizing.as_ref().expect("sizing report");
        assert!(
            (sizing.smallest_mm - voxel).abs() < 1e-9
                && (sizing.largest_mm - 4.0 * voxel).abs() < 1e-9,
            "{sizing:?}"
        );
        assert!(
            remesh.patches_kept_smoothed * 20 < remesh.patches,
            "{remesh:?}"
        );
        assert!(
            c.triangles.len() * 100 < uniform.0.triangles.len() * 95,
            "graded {} triangles, uniform {}",
            c.triangles.len(),
            uniform.0.triangles.len()
        );
        assert_valid_complex(l, &c, &report, 0.01);
        let tags = |c: &SurfaceComplex| -> std::collections::BTreeSet<FaceTag> {
            c.triangles.iter().map(|t| t.tag).collect()
        };
        assert_eq!(tags(&c), tags(&uniform.0));
    }
}
