//! The step both volume corrections take (of the smoothed surfaces and of the
//! remeshed ones): each movable vertex moves along its particle's volume gradient,
//! every vertex of a particle by the same normal distance, so that the particle's
//! volume returns to its voxel volume to first order.

use crate::model::mesh_math::{cross, dot, sub};
use crate::model::MATRIX_LABEL;

/// Which particle a vertex's move serves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Mover {
    /// A vertex on one particle's interface with the matrix.
    Own(u32),
    /// A vertex on a contact between two particles: it moves half the difference of
    /// what the two need, along the normal from the inside one to the outside.
    Shared { inside: u32, outside: u32 },
}

/// The move of every vertex (None where `movers` has none, or its gradient
/// vanishes) that brings each particle from `volumes` to `target`: the volume
/// gradient of a vertex is a third of the sum of its triangles' area vectors; a
/// particle's volume error over the sum of its vertices' gradient lengths gives
/// the normal distance they all move.
pub(super) fn volume_moves(
    positions: &[[f64; 3]],
    triangles: impl Iterator<Item = [u32; 3]>,
    movers: &[Option<Mover>],
    volumes: &[f64],
    target: &[f64],
) -> Vec<Option<[f64; 3]>> {
    let mut gradient = vec![[0.0f64; 3]; positions.len()];
    for tri in triangles {
        let [a, b, c] = tri.map(|v| positions[v as usize]);
        let n = cross(sub(b, a), sub(c, a));
        for v in tri {
            if movers[v as usize].is_some() {
                let g = &mut gradient[v as usize];
                *g = [0, 1, 2].map(|k| g[k] + n[k] / 6.0);
            }
        }
    }
    let mut area = vec![0.0f64; target.len()];
    for (g, mover) in gradient.iter().zip(movers) {
        let length = dot(*g, *g).sqrt();
        match mover {
            Some(Mover::Own(l)) => area[*l as usize] += length,
            Some(Mover::Shared { inside, outside }) => {
                area[*inside as usize] += 0.5 * length;
                area[*outside as usize] += 0.5 * length;
            }
            None => {}
        }
    }
    let offset: Vec<f64> = (0..target.len())
        .map(|l| {
            if l as u32 <= MATRIX_LABEL || area[l] == 0.0 || target[l] == 0.0 {
                0.0
            } else {
                (target[l] - volumes[l]) / area[l]
            }
        })
        .collect();
    gradient
        .iter()
        .zip(movers)
        .map(|(g, mover)| {
            let step = match mover {
                Some(Mover::Own(l)) => offset[*l as usize],
                Some(Mover::Shared { inside, outside }) => {
                    0.5 * (offset[*inside as usize] - offset[*outside as usize])
                }
                None => return None,
            };
            let length = dot(*g, *g).sqrt();
            (length > 0.0).then(|| {
                let d = step / length;
                g.map(|gk| d * gk)
            })
        })
        .collect()
}
