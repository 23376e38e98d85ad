//! Multi-label surface extraction: from a label volume to one conforming complex.
//!
//! The complex is a multi-label surface net. Its topology is the voxel faces between
//! different labels (see [`extract`]): every interface exists exactly once, shared by
//! the two regions it separates, and where three or more regions meet the junction
//! is an explicit polyline of shared edges. Its geometry is then smoothed ([`smooth`])
//! with every vertex kept in a box around its voxel corner, junctions smoothed
//! as curves, outer faces projected exactly onto the analytic sample surface, and
//! each particle's volume restored to its voxel volume. Surface nets rather than
//! marching cubes because the dual topology is the same for any number of labels
//! and is valid before any geometry is chosen: the smoother can only move vertices,
//! and any move that flips or intersects a triangle is undone locally.

mod backend;
mod caps;
pub mod cgal;
mod check;
mod contacts;
mod extract;
mod graded;
mod itz;
mod junctions;
mod net;
mod patch;
mod remesh;
mod seeds;
mod sizing;
mod smooth;
mod volume_moves;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::model::{LabelVolume, SampleShape, SurfaceComplex, SurfaceTriangle};
pub use crate::shared::topology::{body_topology, BodyTopology};
use backend::Unchecked;
pub use backend::{PatchInput, RemeshedPatch, SurfaceBackend};
pub use check::{check_complex, check_topology, ComplexCheck};
pub use contacts::{resolve_contacts, ContactReport};
pub use itz::{add_itz, ItzReport};
use net::{Net, VertexKind};
pub use remesh::{RemeshMode, RemeshOptions, RemeshReport};
pub use sizing::{SizingOptions, SizingReport};
pub use smooth::{Smoothing, SmoothingReport, SurfaceOptions};

/// What the surface stage built.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SurfaceReport {
    pub vertices: usize,
    pub triangles: usize,
    pub junction_curves: usize,
    /// Vertices on junction curves, and fixed ones (curve ends and branch points).
    pub curve_vertices: usize,
    pub corner_vertices: usize,
    /// Largest move of a voxel corner onto the analytic sample surface, in voxels.
    pub max_projection_vox: f64,
    /// Voxel contacts (a region touching itself along an edge or at a corner)
    /// resolved before the faces were extracted.
    pub contacts: ContactReport,
    /// Faces against the outside that are not on the sample shape (voids of label
    /// 0 inside the sample, steps in a ragged cap): left where the voxels put them.
    pub outer_faces_off_shape: usize,
    pub smoothing: SmoothingReport,
    /// What remeshing did, when asked for.
    pub remesh: Option<RemeshReport>,
    /// Per particle: triangles, worst angle, needles, back-offs, remeshing.
    pub particles: Vec<ParticleSurface>,
    /// Seconds per step: extraction, classification, smoothing (with volume
    /// correction), checks and back-off, seeds.
    pub seconds: Vec<(&'static str, f64)>,
}

/// Rounds of volume correction followed by a back-off.
const VOLUME_BACKOFF_PASSES: usize = 4;

/// The surface of one particle: its size, its worst triangle and what the checks
/// changed on it.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ParticleSurface {
    pub label: u32,
    pub triangles: usize,
    pub min_angle_deg: f64,
    /// Triangles with an angle below 5 degrees.
    pub needles: usize,
    /// Its vertices moved back towards the voxel surface by the back-off.
    pub backed_off_vertices: usize,
    /// Whether any of its patches kept its smoothed triangles when remeshing.
    pub kept_smoothed: bool,
    /// Its boundary's bodies, genus and any non-manifold edges or vertices.
    pub topology: BodyTopology,
}

/// Triangles with an angle below this are needles.
const NEEDLE_DEG: f64 = 5.0;

/// Smallest angle of a triangle, degrees (0 at a repeated point): the one
/// opposite the shortest side, so one `acos` instead of three.
pub(crate) fn min_angle_deg(p: [[f64; 3]; 3]) -> f64 {
    use crate::model::mesh_math::{dot, sub};
    let side = |i: usize| {
        let d = sub(p[(i + 2) % 3], p[(i + 1) % 3]);
        dot(d, d)
    };
    let squared = [side(0), side(1), side(2)];
    let i = (0..3)
        .min_by(|&x, &y| squared[x].total_cmp(&squared[y]))
        .expect("three sides");
    let (b, c) = (squared[(i + 1) % 3], squared[(i + 2) % 3]);
    if b == 0.0 || c == 0.0 {
        return 0.0;
    }
    ((b + c - squared[i]) / (2.0 * (b * c).sqrt()))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// The angles of a triangle at its three corners, degrees (0 at a repeated point).
pub(crate) fn triangle_angles(p: [[f64; 3]; 3]) -> [f64; 3] {
    use crate::model::mesh_math::{dot, sub};
    [0, 1, 2].map(|i| {
        let (u, v) = (sub(p[(i + 1) % 3], p[i]), sub(p[(i + 2) % 3], p[i]));
        let d = (dot(u, u) * dot(v, v)).sqrt();
        if d == 0.0 {
            0.0
        } else {
            (dot(u, v) / d).clamp(-1.0, 1.0).acos().to_degrees()
        }
    })
}

/// The per-particle part of the report.
fn particle_surfaces(
    complex: &SurfaceComplex,
    net: &Net,
    frozen: &[bool],
    kept_smoothed: &[crate::model::FaceTag],
    max_label: usize,
) -> Vec<ParticleSurface> {
    use crate::model::FaceTag;
    let mut out: Vec<ParticleSurface> = (0..=max_label as u32)
        .map(|label| ParticleSurface {
            label,
            min_angle_deg: 180.0,
            ..ParticleSurface::default()
        })
        .collect();
    let mut boundaries: Vec<Vec<[u32; 3]>> = vec![Vec::new(); max_label + 1];
    for t in &complex.triangles {
        let [a, b, c] = t.vertices.map(|v| complex.vertices[v as usize]);
        let angle = min_angle_deg([a, b, c]);
        for l in [t.inside, t.outside] {
            if l as usize >= 2 && (l as usize) <= max_label {
                let p = &mut out[l as usize];
                p.triangles += 1;
                p.min_angle_deg = p.min_angle_deg.min(angle);
                p.needles += usize::from(angle < NEEDLE_DEG);
                boundaries[l as usize].push(t.vertices);
            }
        }
    }
    let topologies: Vec<BodyTopology> = boundaries
        .par_iter()
        .map(|triangles| body_topology(triangles))
        .collect();
    for (p, topology) in out.iter_mut().zip(topologies) {
        p.topology = topology;
    }
    let mut backed: std::collections::BTreeSet<(u32, u32)> = std::collections::BTreeSet::new();
    for quad in &net.quads {
        for &v in &quad.corners {
            if frozen[v as usize] {
                for l in [quad.inside, quad.outside] {
                    if l >= 2 {
                        backed.insert((l, v));
                    }
                }
            }
        }
    }
    for (l, _) in backed {
        out[l as usize].backed_off_vertices += 1;
    }
    for tag in kept_smoothed {
        let labels = match *tag {
            FaceTag::Interface(l) | FaceTag::Cut(l, _) => vec![l],
            FaceTag::Contact(a, b) => vec![a, b],
            _ => vec![],
        };
        for l in labels {
            out[l as usize].kept_smoothed = true;
        }
    }
    out.drain(..2.min(out.len()));
    out.retain(|p| p.triangles > 0);
    out
}

/// A projection farther than this means the sample shape does not fit the labels.
const MAX_PROJECTION_VOX: f64 = 2.0;

/// How far (in voxels) the outer vertices were projected onto the sample shape; an
/// error when the shape does not fit the labels.
fn check_projection(net: &Net, voxel: f64) -> Result<f64> {
    let (worst, max_projection) = (0..net.len())
        .map(|v| (v, distance(net.anchors[v], net.voxel_positions[v]) / voxel))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    if net.outer_faces_off_shape * 20 > net.outer_faces {
        return Err(Error::stage(
            "surface",
            format!(
                "{} of the {} faces against the outside are farther than 1.5 voxels from the sample shape",
                net.outer_faces_off_shape, net.outer_faces
            ),
            "give the cylinder or box the labels were made with (the one in the labelling report)",
        ));
    }
    if max_projection > MAX_PROJECTION_VOX {
        let p = net.voxel_positions[worst];
        return Err(Error::stage(
            "surface",
            format!(
                "the sample surface is {max_projection:.1} voxels away from the labelled sample's outer faces (at x {:.3}, y {:.3}, z {:.3} mm)",
                p[0], p[1], p[2]
            ),
            "give the cylinder or box the labels were made with (the one in the labelling report)",
        ));
    }
    Ok(max_projection)
}

/// Vertices a back-off froze, and how many rounds it took.
struct BackOff {
    frozen: Vec<bool>,
    backed_off: usize,
    rounds: usize,
}

/// The smoothed positions `pos` checked: volume correction (with `correct`, to the
/// voxel volumes about `centre`) and back-off alternate.
fn smooth_and_back_off(
    net: &Net,
    pos: &mut [[f64; 3]],
    (voxel_volume, centre): (&[f64], [f64; 3]),
    correct: bool,
    repair: &dyn SurfaceBackend,
) -> Result<(Vec<[u32; 3]>, BackOff)> {
    // Volume correction and back-off alternate: vertices backed off are frozen, and
    // the other vertices of their particle make up the volume. The last step is
    // always a checked back-off.
    let mut backoff = BackOff {
        frozen: vec![false; net.len()],
        backed_off: 0,
        rounds: 0,
    };
    let mut triangles = Vec::new();
    for _ in 0..VOLUME_BACKOFF_PASSES {
        if correct {
            smooth::correct_volumes(
                net,
                pos,
                voxel_volume,
                centre,
                &backoff.frozen,
                smooth::VOLUME_PASSES,
            );
        }
        let (t, touched, r) = smooth::back_off(net, pos, repair)?;
        triangles = t;
        backoff.rounds += r;
        for &v in &touched {
            backoff.backed_off += usize::from(!backoff.frozen[v as usize]);
            backoff.frozen[v as usize] = true;
        }
        if touched.is_empty() || !correct {
            break;
        }
    }
    Ok((triangles, backoff))
}

/// The remeshed complex's positions and triangles, and its junction curves in
/// its numbering (resampled junction vertices are gone from them).
fn take_remeshed(
    remeshed: &mut remesh::Remeshed,
    junctions: &mut Vec<Vec<u32>>,
) -> (Vec<[f64; 3]>, Vec<SurfaceTriangle>) {
    let triangles = remeshed
        .triangles
        .iter()
        .map(|t| SurfaceTriangle {
            vertices: t.vertices,
            inside: t.inside,
            outside: t.outside,
            tag: t.tag,
        })
        .collect();
    for curve in junctions.iter_mut() {
        curve.retain(|&v| remeshed.new_ids[v as usize] != u32::MAX);
        for v in curve.iter_mut() {
            *v = remeshed.new_ids[*v as usize];
        }
    }
    junctions.retain(|curve| curve.len() >= 2);
    (std::mem::take(&mut remeshed.positions), triangles)
}

/// The surface stage: the smoothed, checked surface complex of `labels`. Outer
/// faces are projected onto `shape` when given. `repair` finds intersecting
/// triangles (steps that create any are backed off) and remeshes patches when
/// `options.remesh` asks for it.
pub fn build(
    labels: &LabelVolume,
    shape: Option<SampleShape>,
    options: &SurfaceOptions,
    repair: &dyn SurfaceBackend,
) -> Result<(SurfaceComplex, SurfaceReport)> {
    validate(options)?;
    build_validated(labels, shape, options, repair)
}

/// [`build`] with `options` already validated (a job checks them all before any
/// stage runs).
pub(crate) fn build_validated(
    labels: &LabelVolume,
    shape: Option<SampleShape>,
    options: &SurfaceOptions,
    repair: &dyn SurfaceBackend,
) -> Result<(SurfaceComplex, SurfaceReport)> {
    let grid = labels.grid;
    let voxel = grid.spacing.iter().copied().fold(f64::INFINITY, f64::min);
    let mut clock = std::time::Instant::now();
    let (labels, contacts) = contacts::resolved(labels);
    let labels = labels.as_ref();
    let mut seconds = Vec::new();
    let mut lap = |step: &'static str| {
        seconds.push((step, clock.elapsed().as_secs_f64()));
        clock = std::time::Instant::now();
    };
    let faces = extract::voxel_faces(labels);
    lap("extraction");
    let net = Net::new(faces, &grid, shape, options.constraint_vox);
    lap("classification");
    let max_projection = check_projection(&net, voxel)?;
    let max_label = labels.data.iter().copied().max().unwrap_or(0) as usize;
    let mut voxel_volume = vec![0.0f64; max_label + 1];
    for &l in labels.data.iter() {
        voxel_volume[l as usize] += grid.voxel_volume();
    }
    let centre = grid.world_f(grid.shape.map(|n| (n as f64 - 1.0) / 2.0));
    let correct = options.preserve_volume && options.smoothing != Smoothing::None;
    let mut pos = smooth::smooth_positions(&net, options);
    lap("smoothing");
    let (triangles, backoff) =
        smooth_and_back_off(&net, &mut pos, (&voxel_volume, centre), correct, repair)?;
    let frozen = backoff.frozen;
    lap("checks and back-off");
    let volumes = smooth::region_volumes(&net, &pos, &triangles, max_label, centre);
    let relative =
        |l: usize| (volumes[l] - voxel_volume[l]).abs() / voxel_volume[l].max(f64::MIN_POSITIVE);
    let max_particle_volume_error = (2..=max_label)
        .filter(|&l| voxel_volume[l] > 0.0)
        .map(relative)
        .fold(0.0, f64::max);
    let matrix_volume_error = if max_label >= 1 { relative(1) } else { 0.0 };
    let max_displacement_vox = (0..net.len())
        .map(|v| distance(pos[v], net.voxel_positions[v]))
        .fold(0.0, f64::max)
        / voxel;
    let mut junctions = net.junction_curves();
    let mut complex_triangles: Vec<SurfaceTriangle> = triangles
        .iter()
        .enumerate()
        .map(|(t, &vertices)| {
            let quad = &net.quads[t / 2];
            SurfaceTriangle {
                vertices,
                inside: quad.inside,
                outside: quad.outside,
                tag: quad.tag,
            }
        })
        .collect();
    let mut remesh_report = None;
    let complex = remesh::SmoothedComplex {
        net: &net,
        positions: &pos,
        triangles: &triangles,
        voxel_volume: &voxel_volume,
        voxel,
    };
    if let Some(mut remeshed) = remesh::remesh(&complex, &options.remesh, repair)? {
        lap("remeshing, with its CGAL checks");
        if remeshed.report.failed.is_none() {
            (pos, complex_triangles) = take_remeshed(&mut remeshed, &mut junctions);
        }
        remesh_report = Some(remeshed.report);
    }
    let mut complex = SurfaceComplex {
        triangles: complex_triangles,
        vertices: pos,
        region_seeds: Vec::new(),
        junctions,
        first_pore_label: None,
        itz: None,
    };
    complex.region_seeds = seeds::region_seeds(labels, &complex)?;
    lap("seeds");
    let kept_smoothed: Vec<crate::model::FaceTag> = remesh_report
        .as_ref()
        .filter(|r| r.failed.is_none())
        .map(|r| r.kept_smoothed_tags.clone())
        .unwrap_or_default();
    let particles = particle_surfaces(&complex, &net, &frozen, &kept_smoothed, max_label);
    let count = |kind| net.kinds.iter().filter(|&&k| k == kind).count();
    let report = SurfaceReport {
        vertices: complex.vertices.len(),
        triangles: complex.triangles.len(),
        junction_curves: complex.junctions.len(),
        curve_vertices: count(VertexKind::Curve),
        corner_vertices: count(VertexKind::Corner),
        max_projection_vox: max_projection,
        contacts,
        outer_faces_off_shape: net.outer_faces_off_shape,
        smoothing: SmoothingReport {
            smoothing: Some(options.smoothing),
            iterations: options.iterations,
            max_displacement_vox,
            max_particle_volume_error,
            matrix_volume_error,
            backed_off_vertices: backoff.backed_off,
            backoff_rounds: backoff.rounds,
        },
        remesh: remesh_report,
        particles,
        seconds,
    };
    Ok((complex, report))
}

/// The unsmoothed voxel-face complex (staircase surfaces, exact voxel volumes).
pub fn extract_voxel_faces(labels: &LabelVolume) -> Result<SurfaceComplex> {
    let options = SurfaceOptions {
        smoothing: Smoothing::None,
        preserve_volume: false,
        remesh: RemeshOptions::off(),
        ..SurfaceOptions::default()
    };
    build(labels, None, &options, &Unchecked).map(|(c, _)| c)
}

/// The surface options' own checks, before any work.
pub fn validate(options: &SurfaceOptions) -> Result<()> {
    if let Some(t) = options.itz_thickness_mm {
        if !(t.is_finite() && t > 0.0) {
            return Err(Error::parameter(
                format!("ITZ thickness {t} mm is not a positive length"),
                "give `surface.itz_thickness_mm` in mm, e.g. 0.05, or leave it unset",
            ));
        }
    }
    if !(options.strength > 0.0 && options.strength <= 1.0) {
        return Err(Error::parameter(
            format!("smoothing strength {} is outside (0, 1]", options.strength),
            "use a strength between 0.1 and 1 (default 0.5)",
        ));
    }
    match &options.remesh.mode {
        RemeshMode::Uniform { edge_length_mm: e } if !(e.is_finite() && *e > 0.0) => {
            return Err(Error::parameter(
                format!("edge length {e} mm is not positive"),
                "give `surface.remesh.edge_length_mm` in mm, e.g. two voxel edges",
            ));
        }
        RemeshMode::Graded(sizing) => sizing.validate()?,
        _ => {}
    }
    if options.remesh.iterations == 0 && options.remesh.mode != RemeshMode::Off {
        return Err(Error::parameter(
            "0 remeshing iterations (`surface.remesh.iterations`) remesh nothing",
            "give 1 or more (default 3), or `surface.remesh.mode = \"off\"` (`--no-remesh`)",
        ));
    }
    if !(options.constraint_vox >= 0.0 && options.constraint_vox <= 0.5) {
        return Err(Error::parameter(
            format!(
                "the smoothing constraint {} voxels is outside [0, 0.5]",
                options.constraint_vox
            ),
            "use 0.35 (the default) or anything up to 0.5 (the surface-nets cell)",
        ));
    }
    Ok(())
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mesh_math::{cross, dot};
    use crate::model::FaceTag;
    use crate::model::Grid;
    use ndarray::Array3;

    /// Volume enclosed by the triangles oriented outward from `label`.
    fn enclosed_volume(c: &SurfaceComplex, label: u32) -> f64 {
        c.triangles
            .iter()
            .map(|t| {
                let [a, b, d] = t.vertices.map(|v| c.vertices[v as usize]);
                let v = dot(a, cross(b, d)) / 6.0;
                if t.inside == label {
                    v
                } else if t.outside == label {
                    -v
                } else {
                    0.0
                }
            })
            .sum()
    }

    #[test]
    fn every_region_encloses_its_voxel_volume_with_outward_normals() {
        let mut data = Array3::from_elem((6, 5, 7), 1u32);
        data[[0, 0, 0]] = 0;
        data[[2, 2, 2]] = 2;
        data[[2, 2, 3]] = 2;
        data[[3, 3, 3]] = 3; // diagonal to particle 2
        data[[3, 2, 3]] = 4; // touches 2 and 3
        data[[5, 4, 6]] = 5; // cut by the volume's corner
        let grid = Grid {
            shape: [6, 5, 7],
            spacing: [0.5, 0.7, 1.1],
            origin: [1.0, -2.0, 3.0],
        };
        let labels = LabelVolume::new(grid, data.clone());
        let c = extract_voxel_faces(&labels).unwrap();
        for label in 1..=5u32 {
            let voxels = data.iter().filter(|&&l| l == label).count() as f64;
            let v = enclosed_volume(&c, label);
            assert!(
                (v - voxels * grid.voxel_volume()).abs() < 1e-9,
                "label {label}: {v}"
            );
        }
        let tags: std::collections::BTreeSet<_> = c.triangles.iter().map(|t| t.tag).collect();
        for expected in [
            FaceTag::Top,
            FaceTag::Bottom,
            FaceTag::Lateral,
            FaceTag::Interface(2),
            FaceTag::Contact(2, 4),
            FaceTag::Contact(3, 4),
            FaceTag::Cut(5, crate::model::SampleFace::Lateral),
        ] {
            assert!(tags.contains(&expected), "{expected:?} missing");
        }
        assert!(
            !tags.contains(&FaceTag::Contact(2, 3)),
            "diagonal voxels share no face"
        );
        // One seed per component: matrix, particles 2..5.
        assert_eq!(c.region_seeds.len(), 5);
    }
}
