use super::*;
use crate::model::Cylinder;

/// A triangle of particle 2's interface with the matrix.
fn interface_of_2(vertices: [u32; 3]) -> PatchTriangle {
    PatchTriangle {
        vertices,
        inside: 2,
        outside: MATRIX_LABEL,
        tag: FaceTag::Interface(2),
        parts: 0,
        patch: 0,
    }
}

/// A particle tet with two corners on the sample's cylinder, asked to double
/// its volume: the corners on the cylinder stay inside it, the others move.
#[test]
fn volume_correction_moves_no_vertex_out_of_the_sample() {
    let mut positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let triangles = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]].map(interface_of_2);
    let before = region_volumes(&positions, &triangles, 3)[2];
    assert!((before - 1.0 / 6.0).abs() < 1e-12, "outward faces");
    let sample = SampleShape::Cylinder(Cylinder {
        centre: [0.0, 0.0],
        radius: 1.0,
        z_min: -1.0,
        z_max: 2.0,
    });
    let original = positions.clone();
    let target = [0.0, 0.0, 2.0 * before];
    correct_volumes(
        &mut positions,
        &triangles,
        &[Some(2); 4],
        &[0.0; 4],
        &target,
        Some(&sample),
    );
    assert!(
        positions.iter().all(|&p| sample.contains(p)),
        "{positions:?}"
    );
    assert_eq!(positions[1], original[1]);
    assert_eq!(positions[2], original[2]);
    assert_ne!(positions[0], original[0]);
    assert_ne!(positions[3], original[3]);
    assert!(region_volumes(&positions, &triangles, 3)[2] > 1.5 * before);
    // Without the sample, the corners on the cylinder move out of it too.
    let mut free = original.clone();
    correct_volumes(
        &mut free,
        &triangles,
        &[Some(2); 4],
        &[0.0; 4],
        &target,
        None,
    );
    assert!(!sample.contains(free[1]) && !sample.contains(free[2]));
}

/// An interface vertex hovering 0.01 mm inside the cylinder over four corners
/// on it (a particle grazing the sample surface) is moved inward to 0.35 of its
/// mean edge, or by half a voxel where that is less, and the volume correction
/// does not bring it back, whichever way it pulls.
#[test]
fn an_interface_vertex_near_the_sample_surface_is_kept_clear_of_it() {
    let sample = SampleShape::Cylinder(Cylinder {
        centre: [0.0, 0.0],
        radius: 10.0,
        z_min: -5.0,
        z_max: 5.0,
    });
    let on_cylinder = |angle: f64, z: f64| [10.0 * angle.cos(), 10.0 * angle.sin(), z];
    let positions = vec![
        [9.99, 0.0, 0.0],
        on_cylinder(0.1, 0.0),
        on_cylinder(0.0, 1.0),
        on_cylinder(-0.1, 0.0),
        on_cylinder(0.0, -1.0),
    ];
    let triangles = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]].map(interface_of_2);
    let movable = [Some(2), None, None, None, None];
    let edges: Vec<f64> = (1..5)
        .map(|v| norm(sub(positions[0], positions[v])))
        .collect();
    let mean_edge = edges.iter().sum::<f64>() / 4.0;
    let mut wide = positions.clone();
    let (clearance, moved) =
        keep_clear_of_sample(&mut wide, &triangles, &movable, Some(&sample), 1.0);
    assert_eq!(moved, 1);
    assert!(
        (clearance[0] - 0.35 * mean_edge).abs() < 1e-12,
        "{clearance:?}"
    );
    assert!((sample.depth(wide[0]) - clearance[0]).abs() < 1e-12);
    assert_eq!(wide[1..], positions[1..]);
    assert_eq!(clearance[1..], [0.0; 4]);
    // Fine voxels: at most half a voxel.
    let mut fine = positions.clone();
    keep_clear_of_sample(&mut fine, &triangles, &movable, Some(&sample), 0.1);
    assert!((sample.depth(fine[0]) - 0.06).abs() < 1e-12);
    // The correction moves it inward but never back towards the surface.
    let volume = region_volumes(&wide, &triangles, 3)[2];
    let mut moved_any = false;
    for factor in [0.5, 2.0] {
        let mut p = wide.clone();
        correct_volumes(
            &mut p,
            &triangles,
            &movable,
            &clearance,
            &[0.0, 0.0, factor * volume],
            Some(&sample),
        );
        assert!(
            sample.depth(p[0]) >= clearance[0] - 1e-12,
            "{factor}: {:?}",
            p[0]
        );
        moved_any |= p[0] != wide[0];
    }
    assert!(moved_any);
}
