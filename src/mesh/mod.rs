//! The mesh stage ([`mesh`]): volume meshing of a surface complex, behind the
//! [`TetMesher`] trait, and the quality of the result.

mod bodies;
mod improve;
mod itz;
mod quality;
mod slide;
pub mod tetgen;
mod voids;

pub use bodies::{region_bodies, RegionBody};
pub use improve::{improve, ImproveOptions, ImproveReport};
pub use quality::{
    dihedral_range, mesh_quality, mesh_quality_with, radius_ratio, MeshQuality, QualityBound,
    WorstTet,
};
pub use voids::remove_pores;

use crate::error::{Error, Result};
use crate::model::{FaceTag, SurfaceComplex, TetMesh, OUTSIDE_LABEL};

/// Options common to the mesh backends.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshOptions {
    /// Upper bound on a tet's circumradius / shortest edge (TetGen `-q`), default 1.5.
    pub max_radius_edge_ratio: f64,
    /// Lower bound on dihedral angles TetGen aims for, degrees, default 10.
    pub min_dihedral_deg: f64,
    /// Upper bound on tet volume in mm^3 (TetGen `-a`). `None` (default): no bound,
    /// tets grow away from the surfaces as the quality bound lets them.
    pub max_tet_volume: Option<f64>,
    /// Keep the surface triangles as they are (TetGen `-Y`): no point is added on a
    /// surface, so the mesh's boundary is exactly the complex (default true).
    /// Letting TetGen split the smoothed surfaces makes it refine without end
    /// into the thin matrix wedges between touching particles (measured on the
    /// 128^3 demo: over 15 min and 11 M tets, against 40-60 s and 2.8 M tets).
    pub preserve_surface: bool,
    /// TetGen's mesh optimisation level (`-O`, 0-10, all operations): higher
    /// removes more slivers, at some cost in time (default 2, TetGen's own).
    pub optimization_level: u8,
    /// Sliver removal after the mesher, surfaces untouched (see [`improve`]).
    pub improve: ImproveOptions,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions {
            max_radius_edge_ratio: 1.5,
            min_dihedral_deg: 10.0,
            max_tet_volume: None,
            preserve_surface: true,
            optimization_level: 2,
            improve: ImproveOptions::default(),
        }
    }
}

/// A volume mesher: from a closed, non-intersecting surface complex to a tet mesh
/// with one region id per tet (the label of the region) and one tag per face.
pub trait TetMesher {
    fn name(&self) -> &'static str;
    fn mesh(&self, complex: &SurfaceComplex, options: &MeshOptions) -> Result<TetMesh>;
}

/// The mesh stage's result: the mesh, and the tets of sealed pockets that took the
/// label their faces give (see [`relabel_unseeded_pockets`]).
pub struct Meshed {
    pub mesh: TetMesh,
    pub pocket_tets_relabelled: usize,
}

/// The mesh stage: checks the complex (the backends do not validate input), meshes
/// it with `mesher`, and labels any tets no region seed reached.
pub fn mesh(
    complex: &SurfaceComplex,
    options: &MeshOptions,
    mesher: &dyn TetMesher,
) -> Result<Meshed> {
    validate_plc(complex, options)?;
    let mut mesh = mesher.mesh(complex, options)?;
    if let Some(itz) = &complex.itz {
        itz::fill_itz(&mut mesh, complex, itz)?;
    }
    let pocket_tets_relabelled = relabel_unseeded_pockets(&mut mesh)?;
    drop_unused_points(&mut mesh);
    Ok(Meshed {
        mesh,
        pocket_tets_relabelled,
    })
}

/// Removes points no tet uses and renumbers the rest in order: a surface vertex the
/// mesher merged with another or left outside the domain would be a node without
/// an element, which makes a solver's stiffness matrix singular.
pub fn drop_unused_points(mesh: &mut TetMesh) {
    let mut used = vec![false; mesh.points.len()];
    for &v in mesh.tets.iter().flatten() {
        used[v as usize] = true;
    }
    if used.iter().all(|&u| u) {
        return;
    }
    let mut new_index = vec![u32::MAX; mesh.points.len()];
    let mut kept = 0u32;
    for (i, &u) in used.iter().enumerate() {
        if u {
            new_index[i] = kept;
            kept += 1;
        }
    }
    let mut next = 0;
    mesh.points.retain(|_| {
        next += 1;
        used[next - 1]
    });
    for v in mesh
        .tets
        .iter_mut()
        .flatten()
        .chain(mesh.faces.iter_mut().flatten())
    {
        *v = new_index[*v as usize];
    }
}

/// Largest minimum dihedral angle TetGen is asked for, in degrees: beyond about 20
/// its refinement need not end.
const MAX_TETGEN_DIHEDRAL_DEG: f64 = 25.0;
/// Most rounds of the sliver removal: each round after the first few changes little.
const MAX_IMPROVE_PASSES: usize = 100;

impl MeshOptions {
    /// Every mesh option's own check, before any work.
    pub fn validate(&self) -> Result<()> {
        Error::check_option(
            self.max_radius_edge_ratio.is_finite() && self.max_radius_edge_ratio >= 1.0,
            "mesh.max_radius_edge_ratio",
            self.max_radius_edge_ratio,
            "a ratio of 1 or more (TetGen cannot reach less)",
            "use a ratio of 1.2 or more (default 1.5)",
        )?;
        Error::check_option(
            (0.0..=MAX_TETGEN_DIHEDRAL_DEG).contains(&self.min_dihedral_deg),
            "mesh.min_dihedral_deg",
            self.min_dihedral_deg,
            &format!("an angle from 0 to {MAX_TETGEN_DIHEDRAL_DEG} degrees"),
            "use the default 10: the sliver removal raises the angles after TetGen",
        )?;
        Error::check_option(
            self.optimization_level <= 10,
            "mesh.optimization_level",
            self.optimization_level,
            "a TetGen optimisation level from 0 to 10",
            "use a level from 0 (none) to 10 (default 2)",
        )?;
        if let Some(v) = self.max_tet_volume {
            Error::check_option(
                v.is_finite() && v > 0.0,
                "mesh.max_tet_volume",
                v,
                "a positive volume in mm^3",
                "give a positive volume in mm^3, or leave it unset (no bound)",
            )?;
        }
        let improve = &self.improve;
        Error::check_option(
            improve.target_min_dihedral_deg > 0.0 && improve.target_min_dihedral_deg < 60.0,
            "mesh.improve.target_min_dihedral_deg",
            improve.target_min_dihedral_deg,
            "an angle between 0 and 60 degrees",
            "use the default 20",
        )?;
        for (key, passes) in [
            ("mesh.improve.passes", improve.passes),
            ("mesh.improve.bound_passes", improve.bound_passes),
        ] {
            Error::check_option(
                passes <= MAX_IMPROVE_PASSES,
                key,
                passes,
                &format!("a count of rounds up to {MAX_IMPROVE_PASSES}"),
                "use the defaults (3 and 6)",
            )?;
        }
        Error::check_option(
            (0.0..1.0).contains(&improve.max_region_volume_change),
            "mesh.improve.max_region_volume_change",
            improve.max_region_volume_change,
            "a fraction from 0 to below 1",
            "use the default 0.005 (half a percent of a region's volume)",
        )
    }
}

fn validate_plc(complex: &SurfaceComplex, options: &MeshOptions) -> Result<()> {
    options.validate()?;
    // The surface stage guarantees these: a violation is a bug, not bad input.
    let invalid = |what: String| {
        Error::internal(format!(
            "the surface complex given to the mesher is invalid: {what}"
        ))
    };
    let n = complex.vertices.len();
    if complex.triangles.is_empty() {
        return Err(Error::stage(
            "mesh",
            "the surface complex has no triangles",
            "check that the sample mask is not empty",
        ));
    }
    if n > i32::MAX as usize || complex.triangles.len() > i32::MAX as usize {
        return Err(Error::stage(
            "mesh",
            "the surface complex is too large for TetGen's 32-bit indices",
            "downscale the labels or coarsen the surface",
        ));
    }
    if let Some(p) = complex
        .vertices
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(invalid(format!("vertex {p} has a non-finite coordinate")));
    }
    for (i, t) in complex.triangles.iter().enumerate() {
        if t.vertices.iter().any(|&v| v as usize >= n) {
            return Err(invalid(format!(
                "triangle {i} refers to a vertex beyond the {n} vertices"
            )));
        }
        if t.vertices[0] == t.vertices[1]
            || t.vertices[1] == t.vertices[2]
            || t.vertices[0] == t.vertices[2]
        {
            return Err(invalid(format!("triangle {i} repeats a vertex")));
        }
    }
    let mut labels: Vec<u32> = complex
        .triangles
        .iter()
        .flat_map(|t| [t.inside, t.outside])
        .filter(|&l| l != crate::model::OUTSIDE_LABEL)
        .collect();
    labels.sort_unstable();
    labels.dedup();
    let itz = complex.itz.as_ref().map(|itz| itz.label);
    for label in labels.into_iter().filter(|&l| Some(l) != itz) {
        if !complex.region_seeds.iter().any(|(l, _)| *l == label) {
            return Err(invalid(format!("region {label} has no seed point")));
        }
    }
    if itz.is_some() && !options.preserve_surface {
        return Err(Error::parameter(
            "an ITZ needs the surfaces kept as they are: its prisms are built on their triangles",
            "leave `mesh.preserve_surface` at true, or leave `surface.itz_thickness_mm` unset",
        ));
    }
    Ok(())
}

/// Gives every pocket of tets whose region has no seed (TetGen's `-A` gives such
/// regions 0 or numbers of its own: a cavity of a tet or two that remeshed surfaces sealed off; a
/// backend may also leave them unlabelled) the
/// label its bounding faces' tags give for its side. Returns the tets relabelled.
pub fn relabel_unseeded_pockets(mesh: &mut TetMesh) -> Result<usize> {
    use std::collections::{BTreeMap, BTreeSet, HashMap};
    let seeded: BTreeSet<u32> = mesh.tags.regions.iter().map(|(id, _)| *id).collect();
    let pocket: Vec<usize> = (0..mesh.tets.len())
        .filter(|&t| !seeded.contains(&mesh.tet_region[t]))
        .collect();
    if pocket.is_empty() {
        return Ok(0);
    }
    let key = |mut f: [u32; 3]| {
        f.sort_unstable();
        f
    };
    let faces_of = |t: usize| {
        let [a, b, c, d] = mesh.tets[t];
        [[b, c, d], [a, c, d], [a, b, d], [a, b, c]].map(key)
    };
    // Only the faces of pocket tets matter: the tets on them, found in one pass.
    let mut by_face: HashMap<[u32; 3], Vec<usize>> = pocket
        .iter()
        .flat_map(|&t| faces_of(t))
        .map(|f| (f, Vec::new()))
        .collect();
    for t in 0..mesh.tets.len() {
        for f in faces_of(t) {
            if let Some(tets) = by_face.get_mut(&f) {
                tets.push(t);
            }
        }
    }
    let tagged: HashMap<[u32; 3], FaceTag> = mesh
        .faces
        .iter()
        .zip(&mesh.face_tag)
        .map(|(&f, &id)| (key(f), id))
        .filter(|(f, _)| by_face.contains_key(f))
        .filter_map(|(f, id)| Some((f, mesh.tags.face_tag(id)?)))
        .collect();
    let in_pocket: BTreeSet<usize> = pocket.iter().copied().collect();
    let around_particles = mesh.tags.itz().unwrap_or(crate::model::MATRIX_LABEL);
    let mut label: BTreeMap<usize, u32> = BTreeMap::new();
    for &start in &pocket {
        if label.contains_key(&start) {
            continue;
        }
        // The pocket: tets without a seeded region joined by untagged faces.
        let mut component = vec![start];
        let mut seen: BTreeSet<usize> = [start].into_iter().collect();
        let mut votes: BTreeMap<u32, usize> = BTreeMap::new();
        let mut k = 0;
        while k < component.len() {
            let t = component[k];
            k += 1;
            for f in faces_of(t) {
                let other = by_face[&f].iter().copied().find(|&o| o != t);
                match tagged.get(&f) {
                    Some(tag) => {
                        let across = other.map_or(OUTSIDE_LABEL, |o| mesh.tet_region[o]);
                        let (a, b) = match *tag {
                            FaceTag::Top | FaceTag::Bottom | FaceTag::Lateral => {
                                (crate::model::MATRIX_LABEL, OUTSIDE_LABEL)
                            }
                            // With an ITZ, a particle's interface is with the layer.
                            FaceTag::Interface(p) => (around_particles, p),
                            FaceTag::ItzMortar(_) => (crate::model::MATRIX_LABEL, around_particles),
                            FaceTag::Cut(p, _) | FaceTag::Pore(p) => (p, OUTSIDE_LABEL),
                            FaceTag::Contact(p, q) => (p, q),
                        };
                        let side = if across == a { b } else { a };
                        if side != OUTSIDE_LABEL {
                            *votes.entry(side).or_default() += 1;
                        }
                    }
                    None => {
                        if let Some(o) = other.filter(|o| in_pocket.contains(o)) {
                            if seen.insert(o) {
                                component.push(o);
                            }
                        }
                    }
                }
            }
        }
        let Some((&side, _)) = votes.iter().max_by(|x, y| x.1.cmp(y.1).then(y.0.cmp(x.0))) else {
            return Err(Error::internal(format!(
                "{} tets of an unseeded region are bounded by no tagged face",
                component.len()
            )));
        };
        for t in component {
            label.insert(t, side);
        }
    }
    let relabelled = label.len();
    for (t, l) in label {
        mesh.tet_region[t] = l;
    }
    Ok(relabelled)
}

/// Checks that the mesh is closed where its tags say so: every face with a tet on
/// one side only is an outer face (top, bottom, lateral, a particle's cut, a pore's
/// hole), and every interface or contact face has a tet on each side. A face that
/// breaks this is a hole in the mesh or matrix outside the sample, which a solver
/// would not notice; the mesh is not written then.
pub fn check_closed(mesh: &TetMesh) -> Result<()> {
    use rayon::prelude::*;
    let key = |mut f: [u32; 3]| {
        f.sort_unstable();
        f
    };
    let mut faces: Vec<[u32; 3]> = mesh
        .tets
        .par_iter()
        .flat_map_iter(|&[a, b, c, d]| [[b, c, d], [a, c, d], [a, b, d], [a, b, c]].map(key))
        .collect();
    faces.par_sort_unstable();
    let tets_on = |f: &[u32; 3]| {
        let first = faces.partition_point(|x| x < f);
        faces[first..].iter().take_while(|x| *x == f).count()
    };
    let mut tagged_once: Vec<[u32; 3]> = Vec::new();
    let mut wrong: Vec<(FaceTag, usize, [u32; 3])> = Vec::new();
    for (&f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let Some(tag) = mesh.tags.face_tag(id) else {
            continue;
        };
        let f = key(f);
        let outer = tag.is_outer();
        let n = tets_on(&f);
        if n == 1 {
            tagged_once.push(f);
        }
        let inner = matches!(
            tag,
            FaceTag::Interface(_) | FaceTag::Contact(..) | FaceTag::ItzMortar(_)
        );
        if n == 0 || (n == 1 && !outer) || (n == 2 && !inner && !matches!(tag, FaceTag::Pore(_))) {
            wrong.push((tag, n, f));
        }
    }
    tagged_once.sort_unstable();
    // Faces on one tet that carry no tag: a hole with nothing to say so.
    let mut untagged = 0;
    let mut first_untagged = None;
    let mut i = 0;
    while i < faces.len() {
        let mut j = i + 1;
        while j < faces.len() && faces[j] == faces[i] {
            j += 1;
        }
        if j - i == 1 && tagged_once.binary_search(&faces[i]).is_err() {
            untagged += 1;
            first_untagged.get_or_insert(faces[i]);
        }
        i = j;
    }
    if wrong.is_empty() && untagged == 0 {
        return Ok(());
    }
    let at = |f: [u32; 3]| {
        let c = f
            .iter()
            .map(|&v| mesh.points[v as usize])
            .fold([0.0; 3], |a, p| [a[0] + p[0], a[1] + p[1], a[2] + p[2]])
            .map(|x| x / 3.0);
        format!("({:.3}, {:.3}, {:.3}) mm", c[0], c[1], c[2])
    };
    let mut problem = format!(
        "the mesh is not closed where its tags say: {} tagged faces with the wrong number of tets, {} faces on one tet without a tag",
        wrong.len(),
        untagged
    );
    if let Some(&(tag, n, f)) = wrong.first() {
        problem += &format!("; first: {tag:?} face on {n} tets at {}", at(f));
    }
    if let Some(f) = first_untagged {
        problem += &format!("; first untagged at {}", at(f));
    }
    Err(Error::internal(problem))
}

/// Reorders tets so that every signed volume is non-negative.
pub(crate) fn orient_positive(mesh: &mut TetMesh) {
    for t in 0..mesh.tets.len() {
        if mesh.tet_volume(t) < 0.0 {
            mesh.tets[t].swap(2, 3);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TagTable;

    /// A matrix tet above the face (0, 1, 2) and a tet of region `below` under it.
    fn two_tets(tags: TagTable, below: u32, faces: Vec<[u32; 3]>, face_tag: Vec<u32>) -> TetMesh {
        TetMesh {
            points: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, -1.0],
            ],
            tets: vec![[0, 1, 2, 3], [0, 2, 1, 4]],
            tet_region: vec![1, below],
            faces,
            face_tag,
            tags,
            sample: None,
        }
    }

    /// Matrix above an interface, a cut particle below: closed. Without the
    /// particle's tet, or without one outer face's tag, it is not.
    #[test]
    fn a_mesh_is_closed_only_where_its_tags_say() {
        let tags = TagTable::new(
            &[1, 2],
            &[
                FaceTag::Interface(2),
                FaceTag::Lateral,
                FaceTag::Cut(2, crate::model::SampleFace::Lateral),
            ],
        );
        let id = |t| tags.face_id(t).unwrap();
        let (interface, lateral, cut) = (
            id(FaceTag::Interface(2)),
            id(FaceTag::Lateral),
            id(FaceTag::Cut(2, crate::model::SampleFace::Lateral)),
        );
        let faces = vec![
            [0, 1, 2],
            [1, 2, 3],
            [0, 2, 3],
            [0, 1, 3],
            [1, 2, 4],
            [0, 2, 4],
            [0, 1, 4],
        ];
        let face_tag = vec![interface, lateral, lateral, lateral, cut, cut, cut];
        let mut mesh = two_tets(tags.clone(), 2, faces, face_tag);
        check_closed(&mesh).expect("closed");
        let mut holed = mesh.clone();
        holed.tets.pop();
        holed.tet_region.pop();
        let Err(Error::Internal { problem }) = check_closed(&holed) else {
            panic!("an interface face on one tet passed");
        };
        assert!(problem.contains("Interface(2) face on 1 tets"), "{problem}");
        mesh.faces.remove(1);
        mesh.face_tag.remove(1);
        let Err(Error::Internal { problem }) = check_closed(&mesh) else {
            panic!("an untagged face on one tet passed");
        };
        assert!(
            problem.contains("1 faces on one tet without a tag"),
            "{problem}"
        );
    }

    #[test]
    fn a_sealed_pocket_takes_the_label_its_faces_give_it() {
        let tags = TagTable::new(&[1, 2], &[FaceTag::Interface(2)]);
        let interface = tags.face_id(FaceTag::Interface(2)).unwrap();
        // An unseeded region 3 below the interface.
        let mut mesh = two_tets(tags, 3, vec![[0, 1, 2]], vec![interface]);
        assert_eq!(relabel_unseeded_pockets(&mut mesh).unwrap(), 1);
        assert_eq!(mesh.tet_region, vec![1, 2]);
        assert_eq!(relabel_unseeded_pockets(&mut mesh).unwrap(), 0);
        // A pocket bounded by no tagged face is a bug, not a guess.
        mesh.tet_region[1] = 3;
        mesh.faces.clear();
        mesh.face_tag.clear();
        assert!(matches!(
            relabel_unseeded_pockets(&mut mesh),
            Err(Error::Internal { .. })
        ));
    }
}
