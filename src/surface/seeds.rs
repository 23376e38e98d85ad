//! One seed point strictly inside every connected piece of every region, robust to
//! smoothing: TetGen floods each region from its seed, so a seed that smoothing
//! left in the wrong region would mislabel a whole particle.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::model::{LabelVolume, SurfaceComplex, OUTSIDE_LABEL};
use crate::shared::components::{components_by, Connectivity};

/// Seed candidates of one 6-connected piece of a label.
struct Piece {
    label: u32,
    /// A voxel whose 26 neighbours share its label: its centre is 1.5 voxels from
    /// the voxel faces of the piece, farther than any vertex may move, so it stays
    /// inside whatever the smoothing did.
    core: Option<[usize; 3]>,
    /// Otherwise a few voxels, checked against the smoothed surface.
    others: Vec<[usize; 3]>,
}

const OTHER_CANDIDATES: usize = 8;

fn pieces(labels: &LabelVolume) -> Vec<Piece> {
    let data = &labels.data;
    let (nz, ny, nx) = data.dim();
    let comps = components_by(
        data,
        Connectivity::Six,
        |l| l != OUTSIDE_LABEL,
        |a, b| a == b,
    );
    let mut pieces: Vec<Piece> = (0..comps.count)
        .map(|_| Piece {
            label: OUTSIDE_LABEL,
            core: None,
            others: Vec::new(),
        })
        .collect();
    let is_core = |z: usize, y: usize, x: usize| -> bool {
        if z == 0 || y == 0 || x == 0 || z + 1 >= nz || y + 1 >= ny || x + 1 >= nx {
            return false;
        }
        let l = data[[z, y, x]];
        (z - 1..=z + 1)
            .all(|a| (y - 1..=y + 1).all(|b| (x - 1..=x + 1).all(|c| data[[a, b, c]] == l)))
    };
    for ((z, y, x), &c) in comps.ids.indexed_iter() {
        if c == 0 {
            continue;
        }
        let piece = &mut pieces[c as usize - 1];
        if piece.core.is_some() {
            continue;
        }
        piece.label = data[[z, y, x]];
        if is_core(z, y, x) {
            piece.core = Some([z, y, x]);
        } else if piece.others.len() < OTHER_CANDIDATES {
            piece.others.push([z, y, x]);
        }
    }
    pieces
}

/// Generalised winding number of `p` with respect to the triangles bounding
/// `label` (oriented outward): about 1 inside, 0 outside.
fn winding_number(complex: &SurfaceComplex, label: u32, p: [f64; 3]) -> f64 {
    let total: f64 = complex
        .triangles
        .par_iter()
        .filter(|t| t.inside == label || t.outside == label)
        .map(|t| {
            let [a, b, c] = t.vertices.map(|v| sub(complex.vertices[v as usize], p));
            let (la, lb, lc) = (norm(a), norm(b), norm(c));
            let numerator = dot(a, cross(b, c));
            let denominator = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
            let omega = 2.0 * numerator.atan2(denominator);
            if t.inside == label {
                omega
            } else {
                -omega
            }
        })
        .sum();
    total / (4.0 * std::f64::consts::PI)
}

/// Seeds for the (smoothed) complex built from `labels`: a core voxel centre where
/// the piece has one, else the first candidate voxel centre, then a point just
/// inside one of its triangles, that lies inside the smoothed region.
pub(crate) fn region_seeds(
    labels: &LabelVolume,
    complex: &SurfaceComplex,
) -> Result<Vec<(u32, [f64; 3])>> {
    let grid = labels.grid;
    let voxel = grid.spacing.iter().copied().fold(f64::INFINITY, f64::min);
    let inside = |label: u32, p: [f64; 3]| (winding_number(complex, label, p) - 1.0).abs() < 0.25;
    let mut seeds = Vec::new();
    for piece in pieces(labels) {
        if let Some(core) = piece.core {
            seeds.push((piece.label, grid.world(core)));
            continue;
        }
        let by_voxel = piece
            .others
            .iter()
            .map(|&v| grid.world(v))
            .find(|&p| inside(piece.label, p));
        let seed = by_voxel.or_else(|| inward_point(complex, piece.label, voxel, &inside));
        match seed {
            Some(p) => seeds.push((piece.label, p)),
            None => return Err(Error::stage(
                "surface",
                format!(
                    "no point inside the smoothed surface of label {} was found near voxel {:?}",
                    piece.label,
                    piece.others.first()
                ),
                "smooth less or clean the labels (a very thin particle): please report the input",
            )),
        }
    }
    Ok(seeds)
}

/// A point a little inside one of the label's triangles, checked by winding number.
fn inward_point(
    complex: &SurfaceComplex,
    label: u32,
    voxel: f64,
    inside: &dyn Fn(u32, [f64; 3]) -> bool,
) -> Option<[f64; 3]> {
    let candidates = complex
        .triangles
        .iter()
        .filter(|t| t.inside == label || t.outside == label)
        .take(4);
    for t in candidates {
        let [a, b, c] = t.vertices.map(|v| complex.vertices[v as usize]);
        let n = cross(sub(b, a), sub(c, a));
        let len = norm(n);
        if len == 0.0 {
            continue;
        }
        // The normal points from inside to outside.
        let sign = if t.inside == label { -1.0 } else { 1.0 };
        let centroid = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
        for depth in [0.25, 0.1, 0.02] {
            let d = sign * depth * voxel / len;
            let p = [0, 1, 2].map(|k| centroid[k] + d * n[k]);
            if inside(label, p) {
                return Some(p);
            }
        }
    }
    None
}
