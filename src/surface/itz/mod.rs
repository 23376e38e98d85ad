//! The interfacial transition zone (ITZ): a layer of given thickness around every
//! particle, on the matrix side, as a region of its own (`itz`).
//!
//! Every particle/matrix triangle keeps its place (now particle/ITZ, same tag) and
//! gets an offset twin into the matrix (`itz_<l>_mortar`); the two are the ends of
//! one prism. A vertex has one offset per piece of matrix around it (`cones`): along
//! the direction widest over that piece's interface triangles, lengthened so that
//! they are on average `thickness` away, and where the vertex is also on a wall of
//! the matrix (the sample surface, a pore) along that wall, staying on the analytic
//! sample surface (`offsets`). The matrix's faces on a wall follow its offsets, and
//! the strip between an interface edge on a wall and its offset becomes an ITZ face
//! of that wall's tag. Around touching particles the layers of both meet along the
//! offset of their junction.
//!
//! Where the offset surfaces would cross each other or another surface (the matrix
//! between two particles thinner than two layers), the offsets there are halved
//! until nothing does, or given up where halving does not help: the layer thins
//! near contacts, and the report says where.

use serde::Serialize;

use super::backend::SurfaceBackend;
use super::check::check_topology;
use crate::error::{Error, Result};
use crate::model::mesh_math::{cross, dot, norm, signed_volume, sub};
use crate::model::{FaceTag, ItzShell, SampleShape, SurfaceComplex, SurfaceTriangle, MATRIX_LABEL};

mod cones;
mod offsets;
use cones::{matrix_cones, NO_CONE};
use offsets::{constrained, walls_at, Keep};

/// What the layer is and where it had to thin.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ItzReport {
    pub thickness_mm: f64,
    /// Particles with a layer, and its prisms (one per interface triangle).
    pub particles: usize,
    pub prisms: usize,
    /// Areas of the layer's particle side and matrix side, and its volume.
    pub inner_area_mm2: f64,
    pub outer_area_mm2: f64,
    pub volume_mm3: f64,
    /// The thickness times the mean of the two areas: what the volume is where the
    /// layer kept its thickness everywhere.
    pub expected_volume_mm3: f64,
    /// Offsets (one per vertex and piece of matrix around it) shortened where
    /// they crossed something, and those given up: the layer thins to nothing at
    /// those vertices (see [`add_itz`]).
    pub offsets: usize,
    pub thinned_offsets: usize,
    pub collapsed_offsets: usize,
    /// Rounds of checks (and shortening) it took.
    pub rounds: usize,
}

/// Shortest offset, relative to the thickness, before it is given up (four
/// halvings): the layer then thins to nothing at that vertex.
const MIN_THICKNESS_FRACTION: f64 = 1.0 / 16.0;
/// Rounds of halving offsets that cross something: enough for every offset to
/// be given up, and for its neighbours after it.
const MAX_ROUNDS: usize = 12;
/// An offset is lengthened at most this much over the thickness (at a crease).
const MAX_STRETCH: f64 = 2.0;

/// The complex with an ITZ of `thickness` mm around every particle (not pores),
/// and what it is. `shape` keeps the offsets on the sample surface exactly.
///
/// Where an offset cannot be made (it still crosses something at a sixteenth of
/// the thickness, or has no direction: a particle that touches the sample surface
/// at a point or along a line), the layer thins to nothing at that vertex: its
/// prisms there become pyramids and tets, and the report counts such vertices.
pub fn add_itz(
    complex: SurfaceComplex,
    thickness: f64,
    shape: Option<SampleShape>,
    backend: &dyn SurfaceBackend,
) -> Result<(SurfaceComplex, ItzReport)> {
    let mut report = ItzReport {
        thickness_mm: thickness,
        ..ItzReport::default()
    };
    let layer = Layer::new(&complex, shape)?;
    let mut lengths: Vec<f64> = layer
        .direction
        .iter()
        .map(|d| if d.is_some() { thickness } else { 0.0 })
        .collect();
    let mut before: Vec<usize> = Vec::new();
    for round in 1..=MAX_ROUNDS {
        report.rounds = round;
        let built = layer.assemble(&complex, &lengths);
        let bad = layer.crossing_offsets(&built, backend)?;
        if bad.is_empty() {
            return finish(built, &layer, &lengths, report);
        }
        // The same offsets crossing after halving: it is the topology there, not
        // the length, so no length will do.
        let stuck = bad == before;
        for &k in &bad {
            lengths[k] *= 0.5;
            if stuck || lengths[k] < thickness * MIN_THICKNESS_FRACTION {
                lengths[k] = 0.0;
            }
        }
        before = bad;
    }
    Err(Error::stage(
        "surface",
        format!(
            "an ITZ of {thickness} mm does not fit: after {MAX_ROUNDS} rounds of thinning it where \
             it crosses other surfaces, some of its faces still do"
        ),
        "use a thinner `surface.itz_thickness_mm`, or report it with the input",
    ))
}

/// The layer's topology and offset directions; positions come per round.
struct Layer {
    /// Label of the layer.
    label: u32,
    /// Interface triangles (indices into the complex).
    interface: Vec<usize>,
    /// The original vertex of each offset (one per cone of matrix with an
    /// interface face), and each face corner's offset (index into `offsets`).
    offsets: Vec<u32>,
    corner_offset: Vec<u32>,
    /// Per matrix face edge: the matrix face across it (see `cones`).
    across: Vec<u32>,
    /// Per offset: unit direction (None: there is none, and the offset is its
    /// vertex), stretch over the thickness, what it keeps.
    direction: Vec<Option<[f64; 3]>>,
    stretch: Vec<f64>,
    keep: Vec<Keep>,
}

impl Layer {
    fn new(complex: &SurfaceComplex, shape: Option<SampleShape>) -> Result<Layer> {
        let is_particle =
            |l: u32| l > MATRIX_LABEL && complex.first_pore_label.is_none_or(|first| l < first);
        let label = complex
            .triangles
            .iter()
            .flat_map(|t| [t.inside, t.outside])
            .chain(complex.region_seeds.iter().map(|s| s.0))
            .max()
            .unwrap_or(MATRIX_LABEL)
            + 1;
        let cones = matrix_cones(complex)?;
        let mut interface = Vec::new();
        // Per cone: the sum of its interface faces' normals into the matrix, their
        // unit normals with areas, and its vertex.
        let mut normal_sum = vec![[0.0; 3]; cones.count];
        let mut face_normals: Vec<Vec<([f64; 3], f64)>> = vec![Vec::new(); cones.count];
        let mut cone_vertex = vec![u32::MAX; cones.count];
        for (t, tri) in complex.triangles.iter().enumerate() {
            if interface_particle(tri, &is_particle).is_none() {
                continue;
            }
            interface.push(t);
            let into_matrix = scaled(
                triangle_normal(complex, tri.vertices),
                if tri.outside == MATRIX_LABEL {
                    1.0
                } else {
                    -1.0
                },
            );
            let area = norm(into_matrix);
            let unit = scaled(into_matrix, 1.0 / area.max(f64::MIN_POSITIVE));
            for (k, &v) in tri.vertices.iter().enumerate() {
                let c = cones.corner_cone[3 * t + k] as usize;
                // Angle-weighted: irregular triangles around a vertex do not
                // tilt it the way area weights do.
                normal_sum[c] = add(
                    normal_sum[c],
                    scaled(unit, corner_angle(complex, tri.vertices, k)),
                );
                face_normals[c].push((unit, area));
                cone_vertex[c] = v;
            }
        }
        if interface.is_empty() {
            return Err(Error::parameter(
                "an ITZ was asked for, but no particle touches the matrix",
                "leave `surface.itz_thickness_mm` unset for this sample",
            ));
        }
        let mut offsets = Vec::new();
        let mut cone_offset = vec![NO_CONE; cones.count];
        for (c, &v) in cone_vertex.iter().enumerate() {
            if v != u32::MAX {
                cone_offset[c] = offsets.len() as u32;
                offsets.push(v);
            }
        }
        let corner_offset: Vec<u32> = cones
            .corner_cone
            .iter()
            .map(|&c| {
                if c == NO_CONE {
                    NO_CONE
                } else {
                    cone_offset[c as usize]
                }
            })
            .collect();
        let walls = walls_at(complex, &corner_offset, offsets.len(), &is_particle, shape);
        let mut direction = Vec::with_capacity(offsets.len());
        let mut stretch = Vec::with_capacity(offsets.len());
        let mut keep = Vec::with_capacity(offsets.len());
        let cones_with_offset = (0..cones.count).filter(|&c| cone_offset[c] != NO_CONE);
        for (k, c) in cones_with_offset.enumerate() {
            let units: Vec<[f64; 3]> = face_normals[c].iter().map(|f| f.0).collect();
            let direction_of = || constrained(normal_sum[c], &walls[k], &units);
            let Some((d, kept)) = direction_of() else {
                direction.push(None);
                stretch.push(0.0);
                keep.push(Keep::default());
                continue;
            };
            // Lengthened so that the faces around are `thickness` away on average.
            let (cosines, areas) = face_normals[c]
                .iter()
                .fold((0.0, 0.0), |(s, a), &(n, area)| {
                    (s + area * dot(d, n), a + area)
                });
            direction.push(Some(d));
            stretch.push(1.0 / (cosines / areas).clamp(1.0 / MAX_STRETCH, 1.0));
            keep.push(kept);
        }
        Ok(Layer {
            label,
            interface,
            offsets,
            corner_offset,
            across: cones.across,
            direction,
            stretch,
            keep,
        })
    }

    /// The offsets' positions for offset lengths `lengths` (mm, before stretch).
    fn position(&self, complex: &SurfaceComplex, k: usize, length: f64) -> [f64; 3] {
        let p = complex.vertices[self.offsets[k] as usize];
        let d = self.direction[k].unwrap_or_default();
        self.keep[k].apply(add(p, scaled(d, length * self.stretch[k])))
    }

    /// The complex with the layer, offsets `lengths` (mm, before stretch) long;
    /// an offset of length 0 is its vertex itself.
    fn assemble(&self, complex: &SurfaceComplex, lengths: &[f64]) -> Built {
        let label = self.label;
        let mut vertices = complex.vertices.clone();
        let mut offset_vertex = vec![u32::MAX; self.offsets.len()];
        let mut offset_of_vertex = Vec::new();
        for (k, &length) in lengths.iter().enumerate() {
            offset_vertex[k] = if length > 0.0 {
                offset_of_vertex.push(k as u32);
                vertices.push(self.position(complex, k, length));
                (vertices.len() - 1) as u32
            } else {
                self.offsets[k]
            };
        }
        let corner = |t: usize, k: usize| match self.corner_offset[3 * t + k] {
            NO_CONE => complex.triangles[t].vertices[k],
            o => offset_vertex[o as usize],
        };
        let mut triangles = Vec::with_capacity(complex.triangles.len() + 2 * self.interface.len());
        let mut prisms = Vec::with_capacity(self.interface.len());
        let mut is_interface = vec![false; complex.triangles.len()];
        for &t in &self.interface {
            is_interface[t] = true;
        }
        let into_layer = |l: u32| if l == MATRIX_LABEL { label } else { l };
        for (t, tri) in complex.triangles.iter().enumerate() {
            let moved = [0, 1, 2].map(|k| corner(t, k));
            if is_interface[t] && moved != tri.vertices {
                let layer_side = |l: u32| if l == MATRIX_LABEL { l } else { label };
                triangles.push(SurfaceTriangle {
                    inside: into_layer(tri.inside),
                    outside: into_layer(tri.outside),
                    ..*tri
                });
                triangles.push(SurfaceTriangle {
                    vertices: moved,
                    inside: layer_side(tri.inside),
                    outside: layer_side(tri.outside),
                    tag: FaceTag::ItzMortar(tri.inside.max(tri.outside)),
                });
                let [a, b, c] = tri.vertices;
                let [d, e, f] = moved;
                prisms.push([a, b, c, d, e, f]);
            } else if !is_interface[t]
                && (tri.inside == MATRIX_LABEL || tri.outside == MATRIX_LABEL)
            {
                // A wall of the matrix: it follows the offsets, and each of its
                // edges on an interface leaves a strip of the layer on the wall.
                for k in 0..3 {
                    let across = self.across[3 * t + k];
                    if across == u32::MAX || !is_interface[across as usize] {
                        continue;
                    }
                    let (v, w) = (tri.vertices[k], tri.vertices[(k + 1) % 3]);
                    let strip = [v, w, corner(t, (k + 1) % 3), corner(t, k)];
                    for vertices in ItzShell::quad_triangles(strip) {
                        if vertices[0] != vertices[1]
                            && vertices[1] != vertices[2]
                            && vertices[0] != vertices[2]
                        {
                            triangles.push(SurfaceTriangle {
                                vertices,
                                inside: into_layer(tri.inside),
                                outside: into_layer(tri.outside),
                                tag: tri.tag,
                            });
                        }
                    }
                }
                triangles.push(SurfaceTriangle {
                    vertices: moved,
                    ..*tri
                });
            } else {
                // Not on the matrix, or an interface whose offsets all gave up.
                triangles.push(*tri);
            }
        }
        Built {
            complex: SurfaceComplex {
                vertices,
                triangles,
                region_seeds: complex.region_seeds.clone(),
                junctions: complex.junctions.clone(),
                first_pore_label: complex.first_pore_label,
                itz: None,
            },
            prisms,
            base: complex.vertices.len() as u32,
            offset_of_vertex,
        }
    }

    /// The offsets (indices into `offsets`) of the prisms that are not all
    /// positive and of the triangles that are degenerate or cross another.
    fn crossing_offsets(&self, built: &Built, backend: &dyn SurfaceBackend) -> Result<Vec<usize>> {
        let mut bad = vec![false; self.offsets.len()];
        let mut mark = |v: u32| {
            if v >= built.base {
                bad[built.offset_of_vertex[(v - built.base) as usize] as usize] = true;
            }
        };
        let points = &built.complex.vertices;
        for prism in &built.prisms {
            if !prism_is_positive(points, *prism) {
                prism.iter().for_each(|&v| mark(v));
            }
        }
        let tris: Vec<[u32; 3]> = built.complex.triangles.iter().map(|t| t.vertices).collect();
        for t in backend.offending_triangles(points, &tris)? {
            tris[t as usize].iter().for_each(|&v| mark(v));
        }
        Ok(bad
            .iter()
            .enumerate()
            .filter(|(_, &b)| b)
            .map(|(k, _)| k)
            .collect())
    }
}

/// A complex with its layer's prisms, and the offset each added vertex is.
struct Built {
    complex: SurfaceComplex,
    prisms: Vec<[u32; 6]>,
    base: u32,
    offset_of_vertex: Vec<u32>,
}

/// The finished complex: checked closed, with the layer's holes and report.
fn finish(
    mut built: Built,
    layer: &Layer,
    lengths: &[f64],
    mut report: ItzReport,
) -> Result<(SurfaceComplex, ItzReport)> {
    let check = check_topology(&built.complex);
    if !check.open_regions.is_empty() || check.duplicated_triangles > 0 {
        return Err(Error::internal(format!(
            "the ITZ left the surface complex open (regions {:?}) or with {} duplicated triangles",
            check.open_regions, check.duplicated_triangles
        )));
    }
    let points = &built.complex.vertices;
    let area = |t: [u32; 3]| 0.5 * norm(triangle_normal_at(points, t));
    for prism in &built.prisms {
        report.inner_area_mm2 += area([prism[0], prism[1], prism[2]]);
        report.outer_area_mm2 += area([prism[3], prism[4], prism[5]]);
        report.volume_mm3 += prism_volume(points, *prism);
    }
    report.expected_volume_mm3 =
        report.thickness_mm * 0.5 * (report.inner_area_mm2 + report.outer_area_mm2);
    report.prisms = built.prisms.len();
    let mut particles: Vec<u32> = built
        .complex
        .triangles
        .iter()
        .filter_map(|t| match t.tag {
            FaceTag::ItzMortar(l) => Some(l),
            _ => None,
        })
        .collect();
    particles.sort_unstable();
    particles.dedup();
    report.particles = particles.len();
    report.offsets = lengths.len();
    report.thinned_offsets = lengths
        .iter()
        .filter(|&&l| l > 0.0 && l < report.thickness_mm)
        .count();
    report.collapsed_offsets = lengths.iter().filter(|&&l| l == 0.0).count();
    let holes = hole_points(points, &built.prisms);
    built.complex.itz = Some(ItzShell {
        label: layer.label,
        prisms: built.prisms,
        holes,
    });
    Ok((built.complex, report))
}

/// A point inside every prism of the layer: the centre of its largest tet. One
/// per prism rather than per connected piece, so that no piece is missed where
/// the layer thins to nothing, and none can be nearer to a face than a quarter
/// of its tet's height.
fn hole_points(points: &[[f64; 3]], prisms: &[[u32; 6]]) -> Vec<[f64; 3]> {
    prisms
        .iter()
        .filter_map(|&prism| {
            ItzShell::prism_tets(prism)
                .map(|t| {
                    let corners = t.map(|v| points[v as usize]);
                    let [a, b, c, d] = corners;
                    (signed_volume(a, b, c, d).abs(), corners)
                })
                .max_by(|x, y| x.0.total_cmp(&y.0))
                .map(|(_, corners)| scaled(corners.iter().fold([0.0; 3], |s, &p| add(s, p)), 0.25))
        })
        .collect()
}

/// The volume of a prism, as the mesh stage splits it.
fn prism_volume(points: &[[f64; 3]], prism: [u32; 6]) -> f64 {
    ItzShell::prism_tets(prism)
        .map(|t| {
            let [a, b, c, d] = t.map(|v| points[v as usize]);
            signed_volume(a, b, c, d).abs()
        })
        .sum()
}

/// Whether the prism's tets all have the orientation of the prism (its particle
/// face towards its offsets): none is flat or folded back.
fn prism_is_positive(points: &[[f64; 3]], prism: [u32; 6]) -> bool {
    // The split of the reference prism (bottom counter-clockwise seen from the
    // top) gives each tet's orientation relative to its prism's.
    const REFERENCE: [[f64; 3]; 6] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [0.0, 1.0, 1.0],
    ];
    let at = |k: usize| points[prism[k] as usize];
    let up = cross(sub(at(1), at(0)), sub(at(2), at(0)));
    let rise = (0..3).fold([0.0; 3], |s, k| add(s, sub(at(k + 3), at(k))));
    let side = dot(up, rise).signum();
    ItzShell::prism_split(prism).iter().all(|t| {
        let repeats = (0..4).any(|i| (i + 1..4).any(|j| prism[t[i]] == prism[t[j]]));
        let [p, q, r, s] = t.map(at);
        let [e, f, g, h] = t.map(|k| REFERENCE[k]);
        repeats || side * signed_volume(p, q, r, s) * signed_volume(e, f, g, h).signum() > 0.0
    })
}

/// The particle of an interface triangle (particle/matrix), if it is one.
fn interface_particle(tri: &SurfaceTriangle, is_particle: &impl Fn(u32) -> bool) -> Option<u32> {
    match (tri.inside, tri.outside) {
        (MATRIX_LABEL, l) | (l, MATRIX_LABEL) if is_particle(l) => Some(l),
        _ => None,
    }
}

/// The angle of triangle `t` at its corner `k`, in radians.
fn corner_angle(complex: &SurfaceComplex, t: [u32; 3], k: usize) -> f64 {
    let at = |i: usize| complex.vertices[t[i % 3] as usize];
    let (u, w) = (sub(at(k + 1), at(k)), sub(at(k + 2), at(k)));
    (dot(u, w) / (norm(u) * norm(w)).max(f64::MIN_POSITIVE))
        .clamp(-1.0, 1.0)
        .acos()
}

fn triangle_normal(complex: &SurfaceComplex, t: [u32; 3]) -> [f64; 3] {
    triangle_normal_at(&complex.vertices, t)
}

/// Twice the triangle's area along its normal (right-hand rule).
fn triangle_normal_at(points: &[[f64; 3]], [a, b, c]: [u32; 3]) -> [f64; 3] {
    let (a, b, c) = (points[a as usize], points[b as usize], points[c as usize]);
    cross(sub(b, a), sub(c, a))
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn scaled(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[cfg(test)]
mod tests;
