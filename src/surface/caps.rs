//! Removal of caps from a remeshed patch by edge flips inside the patch.
//!
//! Where a patch's border (a junction curve, held fixed) has three nearly collinear
//! vertices in a row, the remeshing leaves the triangle they span: a cap, with an
//! angle near 180 degrees, whose tets cannot be good. Its longest edge is inside
//! the patch; flipping it with the triangle across replaces the cap by two
//! triangles through its middle vertex. A flip never touches the patch's border, so
//! patches still share their junction curves, and it moves the surface only by the
//! flat tet between the four vertices; the volume correction after remeshing makes
//! up for that.

use std::collections::HashMap;

use super::triangle_angles as angles;
use crate::model::mesh_math::{cross, dot, sub};

/// Triangles with an angle above this are caps.
const CAP_DEG: f64 = 150.0;
/// A flip must not fold the surface: the new triangles' normals stay within this
/// angle of the old ones'.
const MAX_FOLD_DEG: f64 = 30.0;
const MAX_ROUNDS: usize = 5;

fn normal(p: [[f64; 3]; 3]) -> [f64; 3] {
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    let len = dot(n, n).sqrt();
    if len == 0.0 {
        n
    } else {
        n.map(|x| x / len)
    }
}

/// Flips the longest edge of every cap of a consistently oriented patch where the
/// flip raises the smallest angle of the pair and does not fold the surface.
/// Returns the number of flips.
pub(crate) fn flip_caps(points: &[[f64; 3]], triangles: &mut [[u32; 3]]) -> usize {
    let corner = |t: [u32; 3]| t.map(|v| points[v as usize]);
    let mut flips = 0;
    let cos_fold = MAX_FOLD_DEG.to_radians().cos();
    for _ in 0..MAX_ROUNDS {
        // Directed edge a -> b to the triangle holding it.
        let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
        for (i, t) in triangles.iter().enumerate() {
            for k in 0..3 {
                edges.insert((t[k], t[(k + 1) % 3]), i);
            }
        }
        let mut changed = false;
        for i in 0..triangles.len() {
            let t = triangles[i];
            let a = angles(corner(t));
            let (k, &widest) = a
                .iter()
                .enumerate()
                .max_by(|x, y| x.1.total_cmp(y.1))
                .expect("three angles");
            if widest < CAP_DEG {
                continue;
            }
            // The cap (a, b, c) with its widest angle at c; the edge a -> b is inside
            // the patch when the patch also holds b -> a.
            let (c, va, vb) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let Some(&j) = edges.get(&(vb, va)) else {
                continue;
            };
            let other = triangles[j];
            let Some(&d) = other.iter().find(|&&v| v != va && v != vb) else {
                continue;
            };
            if d == c || edges.contains_key(&(c, d)) || edges.contains_key(&(d, c)) {
                continue;
            }
            let new = [[c, va, d], [c, d, vb]];
            let worst = |ts: &[[u32; 3]]| {
                ts.iter()
                    .map(|&t| angles(corner(t)).into_iter().fold(f64::INFINITY, f64::min))
                    .fold(f64::INFINITY, f64::min)
            };
            let before = worst(&[t, other]);
            let after = worst(&new);
            let old_normal = {
                let (m, n) = (normal(corner(t)), normal(corner(other)));
                let s = [m[0] + n[0], m[1] + n[1], m[2] + n[2]];
                let len = dot(s, s).sqrt();
                if len == 0.0 {
                    continue;
                }
                s.map(|x| x / len)
            };
            let folds = new
                .iter()
                .any(|&n| dot(normal(corner(n)), old_normal) < cos_fold);
            if after <= before || folds {
                continue;
            }
            for (slot, tri) in [(i, new[0]), (j, new[1])] {
                let old = triangles[slot];
                for k in 0..3 {
                    edges.remove(&(old[k], old[(k + 1) % 3]));
                }
                triangles[slot] = tri;
            }
            for (slot, tri) in [(i, new[0]), (j, new[1])] {
                for k in 0..3 {
                    edges.insert((tri[k], tri[(k + 1) % 3]), slot);
                }
            }
            flips += 1;
            changed = true;
        }
        if !changed {
            break;
        }
    }
    flips
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cap_on_the_border_is_flipped_away_and_the_border_kept() {
        // Border a - c - b nearly straight (c just off the segment), apex d inside.
        let points = vec![
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [1.0, -0.02, 0.0],
            [1.0, 1.0, 0.0],
        ];
        let (a, b, c, d) = (0, 1, 2, 3);
        let mut tris = vec![[a, c, b], [b, d, a]];
        let before: Vec<f64> = tris
            .iter()
            .map(|&t| angles(t.map(|v| points[v as usize]))[1])
            .collect();
        assert!(before[0] > 170.0, "{before:?}");
        assert_eq!(flip_caps(&points, &mut tris), 1);
        // The border edges a-c and c-b are still there, a-b is gone.
        let edges: Vec<(u32, u32)> = tris
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
            .collect();
        assert!(edges.contains(&(a, c)) && edges.contains(&(c, b)));
        assert!(!edges.contains(&(a, b)) && !edges.contains(&(b, a)));
        for t in &tris {
            let n = normal(t.map(|v| points[v as usize]));
            assert!(n[2] > 0.99, "orientation kept: {n:?}");
        }
    }
}
