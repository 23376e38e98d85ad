//! Where each offset goes: along the mean normal of its cone's interface faces,
//! or along the walls of the matrix (the sample surface, pores, particles without
//! a layer) it lies on, back onto the analytic sample surface.

use super::cones::NO_CONE;
use super::{add, scaled, triangle_normal};
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::model::{FaceTag, SampleShape, SurfaceComplex, MATRIX_LABEL, OUTSIDE_LABEL};

/// How the offset of a vertex on a wall is put back onto the analytic sample
/// surface: the coordinates and the radius it keeps.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Keep {
    coordinate: [Option<f64>; 3],
    /// Distance from the cylinder's axis, with the axis.
    radius: Option<(f64, [f64; 2])>,
}

/// Per offset: the matrix's walls (sample surface, pores) at its cone, each wall
/// once, with the sums of its face normals and sector bisectors there.
pub(super) fn walls_at(
    complex: &SurfaceComplex,
    corner_offset: &[u32],
    offsets: usize,
    is_particle: &impl Fn(u32) -> bool,
    shape: Option<SampleShape>,
) -> Vec<Vec<Wall>> {
    let mut walls: Vec<Vec<Wall>> = vec![Vec::new(); offsets];
    for (t, tri) in complex.triangles.iter().enumerate() {
        let other = match (tri.inside, tri.outside) {
            (MATRIX_LABEL, o) | (o, MATRIX_LABEL) if !is_particle(o) && o != MATRIX_LABEL => o,
            _ => continue,
        };
        let normal = triangle_normal(complex, tri.vertices);
        for (corner, &v) in tri.vertices.iter().enumerate() {
            let k = corner_offset[3 * t + corner];
            if k == NO_CONE {
                continue;
            }
            let p = complex.vertices[v as usize];
            let kind = match (other, tri.tag.sample_face(), shape) {
                (OUTSIDE_LABEL, Some(part), Some(shape)) => WallKind::Sample(part, shape),
                _ => WallKind::Faces(other, tri.tag),
            };
            let list = &mut walls[k as usize];
            let towards = sector_direction(complex, tri.vertices, corner);
            match list.iter_mut().find(|w| w.kind.same(&kind)) {
                Some(w) => {
                    w.normal = add(w.normal, normal);
                    w.towards = add(w.towards, towards);
                }
                None => list.push(Wall {
                    kind,
                    normal,
                    towards,
                    at: p,
                }),
            }
        }
    }
    walls
}

#[derive(Debug, Clone, Copy)]
enum WallKind {
    /// A part of the analytic sample surface.
    Sample(crate::model::SampleFace, SampleShape),
    /// The faces of another region with one tag (a pore, or a sample surface
    /// without its shape).
    Faces(u32, FaceTag),
}

impl WallKind {
    fn same(&self, other: &WallKind) -> bool {
        match (self, other) {
            (WallKind::Sample(a, _), WallKind::Sample(b, _)) => a == b,
            (WallKind::Faces(a, s), WallKind::Faces(b, t)) => a == b && s == t,
            _ => false,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Wall {
    kind: WallKind,
    /// Sum of the wall's face normals at the vertex (any length).
    normal: [f64; 3],
    /// Sum of the angle-weighted bisectors of the wall's faces (the matrix's faces
    /// on it) at the vertex: the middle of the matrix's sector along the wall.
    towards: [f64; 3],
    at: [f64; 3],
}

impl Wall {
    /// The wall's unit normal at the vertex, and what an offset along it keeps.
    fn frame(&self) -> Option<([f64; 3], Keep)> {
        let mut keep = Keep::default();
        let normal = match self.kind {
            WallKind::Sample(part, shape) => {
                use crate::model::SampleFace;
                match (part, shape) {
                    (SampleFace::Top | SampleFace::Bottom, _) => {
                        keep.coordinate[2] = Some(self.at[2]);
                        [0.0, 0.0, 1.0]
                    }
                    (SampleFace::Lateral, SampleShape::Cylinder(c)) => {
                        let r = [self.at[0] - c.centre[0], self.at[1] - c.centre[1]];
                        let radius = (r[0] * r[0] + r[1] * r[1]).sqrt();
                        keep.radius = Some((radius, c.centre));
                        [r[0], r[1], 0.0]
                    }
                    (SampleFace::Lateral, SampleShape::Box(_)) => {
                        let axis = (0..2)
                            .max_by(|&i, &j| self.normal[i].abs().total_cmp(&self.normal[j].abs()))
                            .expect("two axes");
                        keep.coordinate[axis] = Some(self.at[axis]);
                        let mut n = [0.0; 3];
                        n[axis] = 1.0;
                        n
                    }
                }
            }
            WallKind::Faces(..) => self.normal,
        };
        let length = norm(normal);
        (length > 0.0).then(|| (scaled(normal, 1.0 / length), keep))
    }
}

impl Keep {
    fn merge(&mut self, other: Keep) {
        for k in 0..3 {
            self.coordinate[k] = self.coordinate[k].or(other.coordinate[k]);
        }
        self.radius = self.radius.or(other.radius);
    }

    pub(super) fn apply(&self, mut p: [f64; 3]) -> [f64; 3] {
        if let Some((radius, centre)) = self.radius {
            let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
            let r = (dx * dx + dy * dy).sqrt();
            if r > 0.0 {
                p[0] = centre[0] + dx * radius / r;
                p[1] = centre[1] + dy * radius / r;
            }
        }
        for (x, kept) in p.iter_mut().zip(self.coordinate) {
            if let Some(c) = kept {
                *x = c;
            }
        }
        p
    }
}

/// The offset direction: the interface normals' sum `mean`, or on walls the
/// middle of the matrix's sector along them (in a wall's tangent plane for one,
/// along two walls' common tangent for two), so that the layer's strips on a
/// wall lie on the matrix's side of the interface's edges there, whatever the
/// angle the interface meets the wall at (where it is almost tangent, a thin
/// wedge of matrix between a particle and the sample surface, the layer thins
/// into the wedge). None where there is no direction.
///
/// The direction is then the one, within the walls, that is farthest from
/// making a right angle with any of the cone's interface faces (`faces`, unit
/// normals into the matrix), so that no prism folds over a face the mean leans
/// away from (a thin wedge of matrix between two particles, irregular
/// triangles at a crease).
pub(super) fn constrained(
    mean: [f64; 3],
    walls: &[Wall],
    faces: &[[f64; 3]],
) -> Option<([f64; 3], Keep)> {
    let length = norm(mean);
    if length == 0.0 {
        return None;
    }
    let mean = scaled(mean, 1.0 / length);
    let mut keep = Keep::default();
    let mut normals: Vec<[f64; 3]> = Vec::new();
    let mut towards = [0.0; 3];
    for wall in walls {
        let (n, k) = wall.frame()?;
        keep.merge(k);
        towards = add(towards, wall.towards);
        if normals.iter().all(|m| dot(*m, n).abs() < 0.999) {
            normals.push(n);
        }
    }
    let within = |d: [f64; 3]| match normals.as_slice() {
        [] => Some(d),
        [n] => Some(sub(d, scaled(*n, dot(d, *n)))),
        [n, m] => {
            let t = cross(*n, *m);
            Some(scaled(t, dot(t, d)))
        }
        _ => None,
    };
    let d = if walls.is_empty() {
        mean
    } else {
        within(towards)?
    };
    let start = unit_or_none(d)?;
    // The faces' normals within the walls, with the walls' own direction for
    // the matrix's side of the wall.
    let mut points: Vec<[f64; 3]> = faces
        .iter()
        .filter_map(|&n| unit_or_none(within(n)?))
        .collect();
    if !walls.is_empty() {
        points.push(start);
    }
    let d = widest(start, &points)?;
    (points.iter().all(|&p| dot(p, d) > MIN_COSINE)).then_some((d, keep))
}

/// The direction that makes the smallest largest angle with `points` (unit vectors): the centre of their smallest enclosing ball
/// (Badoiu and Clarkson's iteration), from `start`. None where it is at the
/// origin (the points are all around).
fn widest(start: [f64; 3], points: &[[f64; 3]]) -> Option<[f64; 3]> {
    let mut centre = start;
    for k in 1..=WIDEST_ITERATIONS {
        let Some(&farthest) = points
            .iter()
            .min_by(|a, b| dot(centre, **a).total_cmp(&dot(centre, **b)))
        else {
            break;
        };
        centre = add(
            centre,
            scaled(sub(farthest, centre), 1.0 / (k as f64 + 1.0)),
        );
    }
    unit_or_none(centre)
}

fn unit_or_none(d: [f64; 3]) -> Option<[f64; 3]> {
    let length = norm(d);
    (length > 1e-12).then(|| scaled(d, 1.0 / length))
}

/// The smallest cosine an offset direction may make with an interface face around
/// it: below it the layer there would be flatter than a degree, and the offset is
/// given up. And the iterations of [`widest`] (its error falls as 1 / sqrt).
const MIN_COSINE: f64 = 0.02;
const WIDEST_ITERATIONS: usize = 400;

/// The bisector of triangle `t`'s angle at corner `k`, as long as the angle.
fn sector_direction(complex: &SurfaceComplex, t: [u32; 3], k: usize) -> [f64; 3] {
    let at = |i: usize| complex.vertices[t[i % 3] as usize];
    let unit = |d: [f64; 3]| scaled(d, 1.0 / norm(d).max(f64::MIN_POSITIVE));
    let (e1, e2) = (unit(sub(at(k + 1), at(k))), unit(sub(at(k + 2), at(k))));
    let angle = dot(e1, e2).clamp(-1.0, 1.0).acos();
    scaled(unit(add(e1, e2)), angle)
}
