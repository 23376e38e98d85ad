//! TetGen backend: the surface complex is the PLC, one facet marker per face tag and
//! one region seed per label; TetGen runs in an isolated child process.

mod ffi;

use super::{orient_positive, MeshOptions, TetMesher};
use crate::error::{Error, Result};
use crate::model::{SurfaceComplex, TagTable, TetMesh};
use crate::shared::memory::MESHING_MEMORY_FIX;

/// Conforming constrained Delaunay tetrahedralization with TetGen 1.5.
#[derive(Debug, Clone, Default)]
pub struct Tetgen;

impl TetMesher for Tetgen {
    fn name(&self) -> &'static str {
        "TetGen"
    }

    fn mesh(&self, complex: &SurfaceComplex, options: &MeshOptions) -> Result<TetMesh> {
        let tags = TagTable::new(
            &complex
                .region_seeds
                .iter()
                .map(|(l, _)| *l)
                .collect::<Vec<_>>(),
            &complex.triangles.iter().map(|t| t.tag).collect::<Vec<_>>(),
        )
        .with_pores(complex.first_pore_label)
        .with_itz(complex.itz.as_ref().map(|itz| itz.label));
        let points: Vec<f64> = complex.vertices.iter().flatten().copied().collect();
        let mut facet_offsets = Vec::with_capacity(complex.triangles.len() + 1);
        let mut facet_vertices = Vec::with_capacity(complex.triangles.len() * 3);
        let mut facet_markers = Vec::with_capacity(complex.triangles.len());
        facet_offsets.push(0u32);
        for tri in &complex.triangles {
            facet_vertices.extend(tri.vertices.iter().map(|&v| v as i32));
            facet_offsets.push(facet_vertices.len() as u32);
            facet_markers.push(tags.face_id(tri.tag).expect("every tag is in the table") as i32);
        }
        let regions: Vec<f64> = complex
            .region_seeds
            .iter()
            .flat_map(|(label, p)| [p[0], p[1], p[2], f64::from(*label), -1.0])
            .collect();
        let holes: Vec<f64> = complex
            .itz
            .iter()
            .flat_map(|itz| itz.holes.iter().flatten().copied())
            .collect();
        let switches = switches(options);
        let raw = ffi::tetrahedralize_isolated(&ffi::RawPlc {
            switches: &switches,
            points: &points,
            facet_offsets: &facet_offsets,
            facet_vertices: &facet_vertices,
            facet_markers: &facet_markers,
            regions: &regions,
            holes: &holes,
        })
        .map_err(|failure| match failure {
            f if f.cancelled => Error::Cancelled {
                after: "part of the tetrahedralization: TetGen's process was stopped".into(),
            },
            // Not rerun to find fault with the input: memory was what it lacked.
            f if f.out_of_memory => {
                crate::shared::memory::exhausted(STAGE, "TetGen", f.room_bytes, MESHING_MEMORY_FIX)
            }
            failure => Error::Backend {
                backend: "TetGen",
                reason: format!("{}{}", failure.reason, last_step(&failure.log)),
                details: diagnose(
                    &points,
                    &facet_offsets,
                    &facet_vertices,
                    &facet_markers,
                    &tags,
                ),
                fix: TETGEN_FIX.into(),
            },
        })?;
        into_mesh(raw, tags)
    }
}

/// The stage's name in messages.
pub const STAGE: &str = "tetrahedralization (TetGen)";

/// What to do when TetGen fails on a surface that passed tomomesh's own checks.
const TETGEN_FIX: &str = "report it with the input and parameters; meanwhile another \
    `mesh.max_radius_edge_ratio`, `mesh.max_tet_volume` or `surface.remesh.edge_length_mm` may avoid it";

/// TetGen switches: PLC, quality bound, volume bound, region attributes,
/// zero-based indices. Not quiet: TetGen explains its failures only in its output.
fn switches(options: &MeshOptions) -> String {
    let mut s = format!(
        "pq{:.4}/{:.2}",
        options.max_radius_edge_ratio, options.min_dihedral_deg
    );
    if let Some(v) = options.max_tet_volume {
        s.push_str(&format!("a{v:.9}"));
    }
    if options.preserve_surface {
        s.push('Y');
    }
    s.push_str(&format!("O{}/7", options.optimization_level));
    s.push_str("Az");
    s
}

/// The step TetGen was in when it failed, from its progress output.
fn last_step(log: &str) -> String {
    log.lines()
        .rev()
        .map(str::trim)
        .find(|l| l.ends_with("...") && !l.is_empty())
        .map(|l| format!(" during \"{}\"", l.trim_end_matches('.').trim()))
        .unwrap_or_default()
}

/// Reruns TetGen's own self-intersection detection (`-d`, which does not mesh) and
/// names the tags and labels of the facets it finds intersecting.
fn diagnose(
    points: &[f64],
    facet_offsets: &[u32],
    facet_vertices: &[i32],
    facet_markers: &[i32],
    tags: &TagTable,
) -> String {
    let Ok(found) = ffi::tetrahedralize_isolated(&ffi::RawPlc {
        switches: "pdzQ",
        points,
        facet_offsets,
        facet_vertices,
        facet_markers,
        regions: &[],
        holes: &[],
    }) else {
        return "TetGen's self-intersection detection (-d) failed too; the input may be degenerate"
            .into();
    };
    if found.faces.is_empty() {
        return "TetGen -d finds no intersecting facets; the input may have facets that are too close \
                or too small for TetGen's tolerance"
            .into();
    }
    let mut names: Vec<u32> = found
        .face_markers
        .iter()
        .map(|&m| m.max(0) as u32)
        .collect();
    names.sort_unstable();
    names.dedup();
    let described: Vec<String> = names
        .iter()
        .map(|&id| {
            tags.face_name(id)
                .map_or(format!("marker {id}"), str::to_string)
        })
        .collect();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &v in &found.faces {
        let p = &found.points[3 * v as usize..3 * v as usize + 3];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    format!(
        "self-intersecting input surfaces: TetGen -d finds {} intersecting facets, on {}, \
         within x {:.3}..{:.3}, y {:.3}..{:.3}, z {:.3}..{:.3} mm",
        found.faces.len() / 3,
        described.join(", "),
        lo[0],
        hi[0],
        lo[1],
        hi[1],
        lo[2],
        hi[2]
    )
}

fn into_mesh(raw: ffi::RawMesh, tags: TagTable) -> Result<TetMesh> {
    let backend_error = |reason: String| Error::Backend {
        backend: "TetGen",
        reason,
        details: String::new(),
        fix: TETGEN_FIX.into(),
    };
    let points: Vec<[f64; 3]> = raw
        .points
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let n = points.len();
    let index = |v: i32| -> Result<u32> {
        usize::try_from(v)
            .ok()
            .filter(|&i| i < n)
            .map(|i| i as u32)
            .ok_or_else(|| backend_error(format!("output refers to vertex {v} of {n}")))
    };
    let mut tets = Vec::with_capacity(raw.tets.len() / 4);
    for c in raw.tets.chunks_exact(4) {
        tets.push([index(c[0])?, index(c[1])?, index(c[2])?, index(c[3])?]);
    }
    let mut tet_region = Vec::with_capacity(tets.len());
    // A pocket no seed reached comes back as 0 or a number of TetGen's own; the
    // caller relabels it from its faces (`relabel_unseeded_pockets`).
    for &attr in &raw.tet_regions {
        if attr < 0.0 || attr.fract() != 0.0 {
            return Err(backend_error(format!(
                "a tetrahedron has region attribute {attr}: some region was not reached by its seed point"
            )));
        }
        tet_region.push(attr as u32);
    }
    let mut faces = Vec::with_capacity(raw.faces.len() / 3);
    for c in raw.faces.chunks_exact(3) {
        faces.push([index(c[0])?, index(c[1])?, index(c[2])?]);
    }
    let face_tag: Vec<u32> = raw.face_markers.iter().map(|&m| m.max(0) as u32).collect();
    let mut mesh = TetMesh {
        points,
        tets,
        tet_region,
        faces,
        face_tag,
        tags,
        sample: None,
    };
    orient_positive(&mut mesh);
    Ok(mesh)
}
