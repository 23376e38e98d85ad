//! Shape measures of a tet (dihedral angles, radius ratio), for the quality report
//! and every writer that carries them.

use crate::model::mesh_math::{cross, dot, signed_volume, sub};

/// Smallest and largest interior dihedral angle of a tet, in degrees.
pub fn dihedral_range(p: [[f64; 3]; 4]) -> (f64, f64) {
    // Outward face normals; the dihedral angle at the edge shared by faces i and j
    // is pi minus the angle between their normals.
    let faces = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];
    let normals: [[f64; 3]; 4] = faces.map(|f| {
        let n = cross(sub(p[f[1]], p[f[0]]), sub(p[f[2]], p[f[0]]));
        let len = dot(n, n).sqrt();
        if len > 0.0 {
            [n[0] / len, n[1] / len, n[2] / len]
        } else {
            [0.0; 3]
        }
    });
    // The angle falls as its cosine rises: two arccosines for the six edges (the
    // sliver removal asks this for every candidate move), the same angles as six.
    let (mut c_lo, mut c_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..4 {
        for j in i + 1..4 {
            let c = (-dot(normals[i], normals[j])).clamp(-1.0, 1.0);
            c_lo = c_lo.min(c);
            c_hi = c_hi.max(c);
        }
    }
    (c_hi.acos().to_degrees(), c_lo.acos().to_degrees())
}

/// 3 * inradius / circumradius.
pub fn radius_ratio(p: [[f64; 3]; 4]) -> f64 {
    let vol = signed_volume(p[0], p[1], p[2], p[3]).abs();
    if vol == 0.0 {
        return 0.0;
    }
    let faces = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];
    let area: f64 = faces
        .iter()
        .map(|f| {
            let n = cross(sub(p[f[1]], p[f[0]]), sub(p[f[2]], p[f[0]]));
            0.5 * dot(n, n).sqrt()
        })
        .sum();
    let r_in = 3.0 * vol / area;
    // Circumradius: |a|^2 (b x c) + |b|^2 (c x a) + |c|^2 (a x b) over 12 V, with a, b, c from p0.
    let a = sub(p[1], p[0]);
    let b = sub(p[2], p[0]);
    let c = sub(p[3], p[0]);
    let (la, lb, lc) = (dot(a, a), dot(b, b), dot(c, c));
    let bc = cross(b, c);
    let ca = cross(c, a);
    let ab = cross(a, b);
    let num = [
        la * bc[0] + lb * ca[0] + lc * ab[0],
        la * bc[1] + lb * ca[1] + lc * ab[1],
        la * bc[2] + lb * ca[2] + lc * ab[2],
    ];
    let r_circ = dot(num, num).sqrt() / (12.0 * vol);
    3.0 * r_in / r_circ
}

/// Swaps two vertices of `tet` if its signed volume is negative, so that every tet
/// read from a file has the orientation [`crate::model::TetMesh`] promises.
pub fn orient_positive(tet: &mut [u32; 4], points: &[[f64; 3]]) {
    let [a, b, c, d] = tet.map(|v| points[v as usize]);
    if signed_volume(a, b, c, d) < 0.0 {
        tet.swap(2, 3);
    }
}
