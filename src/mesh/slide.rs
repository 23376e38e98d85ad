//! Where a surface vertex may slide without changing what the surfaces are: along
//! its sheet (the tangent plane of its faces, all of one tag), along its junction
//! curve (the chord between its two curve neighbours), and in both cases back onto
//! the analytic sample surface it lies on (planes exactly, the cylinder radially).
//! A vertex where curves meet, or whose faces do not make one fan, is held.

use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::model::{FaceTag, SampleFace, SampleShape};

/// How a vertex may move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Freedom {
    /// No tagged face: anywhere its star allows.
    Free,
    Held,
    /// Within the plane of `normal`, then onto the sample surfaces of `on`.
    Sheet {
        normal: [f64; 3],
        on: OnSample,
    },
    /// Along `tangent`, then onto the sample surfaces of `on`; `ends` are the two
    /// neighbours on the curve.
    Curve {
        tangent: [f64; 3],
        ends: [u32; 2],
        on: OnSample,
    },
}

/// The analytic sample surfaces a vertex lies on, as bits: z_min, z_max, the
/// cylinder (or x_min), x_max, y_min, y_max.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) struct OnSample(u8);

const Z_MIN: u8 = 1;
const Z_MAX: u8 = 2;
const LATERAL_OR_X_MIN: u8 = 4;
const X_MAX: u8 = 8;
const Y_MIN: u8 = 16;
const Y_MAX: u8 = 32;

/// Outer vertices are projected by the surface stage to rounding; this is far
/// below any edge (mm).
const ON_SURFACE_TOLERANCE: f64 = 1e-6;

impl OnSample {
    pub(super) fn of(sample: &SampleShape, p: [f64; 3]) -> OnSample {
        let near = |a: f64, b: f64| (a - b).abs() <= ON_SURFACE_TOLERANCE * (1.0 + b.abs());
        let (lo, hi) = sample.z_range();
        let mut bits = 0;
        if near(p[2], lo) {
            bits |= Z_MIN;
        }
        if near(p[2], hi) {
            bits |= Z_MAX;
        }
        match sample {
            SampleShape::Cylinder(c) => {
                if near(sample.axis_distance(p), c.radius) {
                    bits |= LATERAL_OR_X_MIN;
                }
            }
            SampleShape::Box(b) => {
                for (bit, value, plane) in [
                    (LATERAL_OR_X_MIN, p[0], b.min[0]),
                    (X_MAX, p[0], b.max[0]),
                    (Y_MIN, p[1], b.min[1]),
                    (Y_MAX, p[1], b.max[1]),
                ] {
                    if near(value, plane) {
                        bits |= bit;
                    }
                }
            }
        }
        OnSample(bits)
    }

    /// The outward normal at `p` if it lies on exactly one face of the sample.
    pub(super) fn single_normal(self, sample: &SampleShape, p: [f64; 3]) -> Option<[f64; 3]> {
        if self.0.count_ones() != 1 {
            return None;
        }
        Some(match self.0 {
            Z_MIN => [0.0, 0.0, -1.0],
            Z_MAX => [0.0, 0.0, 1.0],
            X_MAX => [1.0, 0.0, 0.0],
            Y_MIN => [0.0, -1.0, 0.0],
            Y_MAX => [0.0, 1.0, 0.0],
            _ => match sample {
                SampleShape::Box(_) => [-1.0, 0.0, 0.0],
                SampleShape::Cylinder(_) => {
                    let c = sample.axis();
                    unit([p[0] - c[0], p[1] - c[1], 0.0])?
                }
            },
        })
    }

    /// The surfaces both `self` and `other` lie on.
    pub(super) fn and(self, other: OnSample) -> OnSample {
        OnSample(self.0 & other.0)
    }

    /// The part of the sample surface a face whose vertices all lie on these
    /// surfaces is on: top, bottom or lateral if they are all on one of those
    /// (None on none, or where they meet).
    pub(super) fn sample_face(self) -> Option<SampleFace> {
        match self.0 {
            Z_MIN => Some(SampleFace::Bottom),
            Z_MAX => Some(SampleFace::Top),
            b if b != 0 && b & (Z_MIN | Z_MAX) == 0 => Some(SampleFace::Lateral),
            _ => None,
        }
    }

    pub(super) fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// `p` moved onto every surface of `self`.
    pub(super) fn project(self, sample: &SampleShape, mut p: [f64; 3]) -> [f64; 3] {
        let (lo, hi) = sample.z_range();
        if self.0 & Z_MIN != 0 {
            p[2] = lo;
        }
        if self.0 & Z_MAX != 0 {
            p[2] = hi;
        }
        match sample {
            SampleShape::Cylinder(c) => {
                if self.0 & LATERAL_OR_X_MIN != 0 {
                    let r = sample.axis_distance(p);
                    if r > 0.0 {
                        let scale = c.radius / r;
                        p[0] = c.centre[0] + (p[0] - c.centre[0]) * scale;
                        p[1] = c.centre[1] + (p[1] - c.centre[1]) * scale;
                    }
                }
            }
            SampleShape::Box(b) => {
                for (bit, k, plane) in [
                    (LATERAL_OR_X_MIN, 0, b.min[0]),
                    (X_MAX, 0, b.max[0]),
                    (Y_MIN, 1, b.min[1]),
                    (Y_MAX, 1, b.max[1]),
                ] {
                    if self.0 & bit != 0 {
                        p[k] = plane;
                    }
                }
            }
        }
        p
    }
}

fn is_outer(tag: FaceTag) -> bool {
    tag.is_outer()
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = norm(v);
    (n > 0.0 && n.is_finite()).then(|| v.map(|x| x / n))
}

/// The freedom of vertex `v` from the tagged faces that hold it (each face once).
pub(super) fn freedom(
    v: u32,
    faces: &[([u32; 3], FaceTag)],
    points: &[[f64; 3]],
    sample: Option<&SampleShape>,
) -> Freedom {
    if faces.is_empty() {
        return Freedom::Free;
    }
    let p = points[v as usize];
    let on = if faces.iter().any(|&(_, tag)| is_outer(tag)) {
        match sample {
            Some(s) => {
                let on = OnSample::of(s, p);
                if on.is_empty() {
                    // An outer face off the known sample surface: nothing to slide on.
                    return Freedom::Held;
                }
                on
            }
            None => return Freedom::Held,
        }
    } else {
        OnSample::default()
    };
    // The faces at each edge (v, u): a curve edge where they are not two of one tag.
    let mut edges: Vec<(u32, FaceTag)> = Vec::with_capacity(2 * faces.len());
    for &(f, tag) in faces {
        for &u in &f {
            if u != v {
                edges.push((u, tag));
            }
        }
    }
    edges.sort_unstable_by_key(|&(u, _)| u);
    let mut curve_ends = Vec::new();
    let mut neighbours = 0;
    let mut i = 0;
    while i < edges.len() {
        let mut j = i;
        while j < edges.len() && edges[j].0 == edges[i].0 {
            j += 1;
        }
        neighbours += 1;
        if j - i != 2 || edges[i].1 != edges[i + 1].1 {
            curve_ends.push(edges[i].0);
        }
        i = j;
    }
    match curve_ends.len() {
        // One closed fan of one tag: as many neighbours as faces.
        0 if neighbours == faces.len() => {
            let reference = face_normal(faces[0].0, points);
            let normal = faces.iter().fold([0.0; 3], |acc, &(f, _)| {
                let n = face_normal(f, points);
                let s = if dot(n, reference) < 0.0 { -1.0 } else { 1.0 };
                [0, 1, 2].map(|k| acc[k] + s * n[k])
            });
            match unit(normal) {
                Some(normal) => Freedom::Sheet { normal, on },
                None => Freedom::Held,
            }
        }
        2 => {
            // A curve on one face of the sample (the rim of a cut particle on it)
            // may move within that face: a particle grazing the sample surface then
            // meets it at a steeper angle, for the volume of the thin wedge between.
            if let Some(normal) = sample.and_then(|s| on.single_normal(s, p)) {
                return Freedom::Sheet { normal, on };
            }
            let ends = [curve_ends[0], curve_ends[1]];
            match unit(sub(points[ends[1] as usize], points[ends[0] as usize])) {
                Some(tangent) => Freedom::Curve { tangent, ends, on },
                None => Freedom::Held,
            }
        }
        _ => Freedom::Held,
    }
}

/// Area-weighted normal of triangle `f`.
fn face_normal(f: [u32; 3], points: &[[f64; 3]]) -> [f64; 3] {
    let [a, b, c] = f.map(|i| points[i as usize]);
    cross(sub(b, a), sub(c, a))
}

impl Freedom {
    /// Where a move of the vertex from `from` towards `to` lands, or None if it
    /// cannot move.
    pub(super) fn constrain(
        &self,
        from: [f64; 3],
        to: [f64; 3],
        sample: Option<&SampleShape>,
    ) -> Option<[f64; 3]> {
        let d = sub(to, from);
        let (moved, on) = match *self {
            Freedom::Free => return Some(to),
            Freedom::Held => return None,
            Freedom::Sheet { normal, on } => {
                let h = dot(d, normal);
                ([0, 1, 2].map(|k| to[k] - h * normal[k]), on)
            }
            Freedom::Curve { tangent, on, .. } => {
                let h = dot(d, tangent);
                ([0, 1, 2].map(|k| from[k] + h * tangent[k]), on)
            }
        };
        Some(match sample {
            Some(s) if !on.is_empty() => on.project(s, moved),
            _ => moved,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Cylinder;

    fn cylinder() -> SampleShape {
        SampleShape::Cylinder(Cylinder {
            centre: [0.0, 0.0],
            radius: 10.0,
            z_min: 0.0,
            z_max: 5.0,
        })
    }

    type TaggedFaces = Vec<([u32; 3], FaceTag)>;

    /// A fan of six triangles around vertex 0 on the plane z = `z`, with tags.
    fn fan(z: f64, tags: [FaceTag; 6]) -> (Vec<[f64; 3]>, TaggedFaces) {
        let mut points = vec![[1.0, 2.0, z]];
        for k in 0..6 {
            let a = k as f64 * std::f64::consts::PI / 3.0;
            points.push([1.0 + a.cos(), 2.0 + a.sin(), z]);
        }
        let faces = (0..6)
            .map(|k| ([0, 1 + k as u32, 1 + ((k as u32 + 1) % 6)], tags[k]))
            .collect();
        (points, faces)
    }

    #[test]
    fn a_vertex_of_one_sheet_slides_in_its_plane_and_stays_on_the_sample() {
        let sample = cylinder();
        let (points, faces) = fan(5.0, [FaceTag::Top; 6]);
        let f = freedom(0, &faces, &points, Some(&sample));
        let Freedom::Sheet { normal, on } = f else {
            panic!("{f:?}");
        };
        assert!((normal[2].abs() - 1.0).abs() < 1e-12);
        assert_eq!(on, OnSample(Z_MAX));
        let to = f
            .constrain(points[0], [1.3, 2.1, 5.4], Some(&sample))
            .unwrap();
        assert_eq!(to, [1.3, 2.1, 5.0]);
    }

    #[test]
    fn a_vertex_on_a_junction_slides_along_it_and_one_where_curves_meet_is_held() {
        let sample = cylinder();
        let i = FaceTag::Interface(2);
        let c = FaceTag::Contact(2, 3);
        // Interface on one side of the line through neighbours 1 and 4, contact on
        // the other: a curve through the vertex along x.
        let (points, faces) = fan(2.0, [i, i, i, c, c, c]);
        let f = freedom(0, &faces, &points, Some(&sample));
        let Freedom::Curve { tangent, ends, on } = f else {
            panic!("{f:?}");
        };
        assert_eq!(ends, [1, 4]);
        assert!((tangent[0].abs() - 1.0).abs() < 1e-12);
        assert!(on.is_empty());
        let to = f
            .constrain(points[0], [1.2, 2.5, 2.3], Some(&sample))
            .unwrap();
        assert!((to[0] - 1.2).abs() < 1e-12 && to[1] == 2.0 && to[2] == 2.0);
        // Three tags: three curves meet.
        let (points, faces) = fan(2.0, [i, i, c, c, FaceTag::Interface(3), i]);
        assert_eq!(freedom(0, &faces, &points, Some(&sample)), Freedom::Held);
        // An outer face off the sample surface holds it.
        let (points, faces) = fan(2.0, [FaceTag::Top; 6]);
        assert_eq!(freedom(0, &faces, &points, Some(&sample)), Freedom::Held);
    }

    #[test]
    fn a_vertex_on_the_cylinder_is_projected_back_onto_it() {
        let sample = cylinder();
        let on = OnSample::of(&sample, [10.0, 0.0, 2.0]);
        assert_eq!(on, OnSample(LATERAL_OR_X_MIN));
        let p = on.project(&sample, [10.0, 1.0, 2.5]);
        assert!((sample.axis_distance(p) - 10.0).abs() < 1e-12);
        assert_eq!(p[2], 2.5);
        // The rim: on the cylinder and the top, a circle.
        let on = OnSample::of(&sample, [0.0, 10.0, 5.0]);
        let p = on.project(&sample, [1.0, 10.0, 5.2]);
        assert!((sample.axis_distance(p) - 10.0).abs() < 1e-12);
        assert_eq!(p[2], 5.0);
    }
}
