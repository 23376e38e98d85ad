//! Pores as holes: the tets of pore regions taken out of a mesh, their surfaces
//! left as boundary faces.

use std::collections::BTreeMap;

use super::drop_unused_points;
use crate::model::{FaceTag, TagTable, TetMesh};

/// Takes the tets of every pore region out of `mesh` (see [`TagTable::is_pore`]).
/// Each pore's surface becomes one boundary tag, [`FaceTag::Pore`] (`pore_<p>`):
/// its faces with the matrix and with particles take it; faces between the pore
/// and the outside or another pore go. Returns each pore's volume, the volume of
/// the hole it leaves.
pub fn remove_pores(mesh: &mut TetMesh) -> BTreeMap<u32, f64> {
    let mut volumes: BTreeMap<u32, f64> = BTreeMap::new();
    let mut kept_tets = Vec::with_capacity(mesh.tets.len());
    let mut kept_regions = Vec::with_capacity(mesh.tets.len());
    for (t, (&tet, &r)) in mesh.tets.iter().zip(&mesh.tet_region).enumerate() {
        if mesh.tags.is_pore(r) {
            *volumes.entry(r).or_default() += mesh.tet_volume(t);
        } else {
            kept_tets.push(tet);
            kept_regions.push(r);
        }
    }
    if volumes.is_empty() {
        return volumes;
    }
    let is_pore = |l: u32| mesh.tags.is_pore(l);
    let mut faces = Vec::with_capacity(mesh.faces.len());
    let mut tags = Vec::with_capacity(mesh.faces.len());
    for (&f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let tag = mesh
            .tags
            .face_tag(id)
            .expect("every face tag is in the table");
        let tag = match tag {
            FaceTag::Cut(p, _) if is_pore(p) => None,
            FaceTag::Contact(a, b) if is_pore(a) && is_pore(b) => None,
            FaceTag::Interface(p) if is_pore(p) => Some(FaceTag::Pore(p)),
            FaceTag::Contact(a, p) | FaceTag::Contact(p, a) if is_pore(p) && !is_pore(a) => {
                Some(FaceTag::Pore(p))
            }
            t => Some(t),
        };
        if let Some(tag) = tag {
            faces.push(f);
            tags.push(tag);
        }
    }
    let mut regions = kept_regions.clone();
    regions.sort_unstable();
    regions.dedup();
    let table = TagTable::new(&regions, &tags).with_pores(mesh.tags.first_pore());
    mesh.face_tag = tags
        .iter()
        .map(|&t| {
            table
                .face_id(t)
                .expect("every kept tag is in the new table")
        })
        .collect();
    mesh.faces = faces;
    mesh.tets = kept_tets;
    mesh.tet_region = kept_regions;
    mesh.tags = table;
    drop_unused_points(mesh);
    volumes
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two tets sharing face 0-1-2: matrix (region 1) and pore (region 3), and a
    /// third tet, particle 2, on face 0-1-3 of the pore.
    #[test]
    fn a_pore_leaves_a_hole_bounded_by_one_tag() {
        let points = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.3, 0.3, -1.0],
            [0.2, -1.0, 0.3],
        ];
        let tags = TagTable::new(
            &[1, 2, 3],
            &[
                FaceTag::Interface(3),
                FaceTag::Contact(2, 3),
                FaceTag::Cut(3, crate::model::SampleFace::Lateral),
                FaceTag::Lateral,
            ],
        )
        .with_pores(Some(3));
        let id = |t| tags.face_id(t).unwrap();
        let mut mesh = TetMesh {
            points,
            tets: vec![[0, 1, 2, 3], [0, 2, 1, 4], [0, 1, 3, 5]],
            tet_region: vec![3, 1, 2],
            faces: vec![[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 4]],
            face_tag: vec![
                id(FaceTag::Interface(3)),
                id(FaceTag::Contact(2, 3)),
                id(FaceTag::Cut(3, crate::model::SampleFace::Lateral)),
                id(FaceTag::Lateral),
            ],
            tags,
            sample: None,
        };
        let pore_volume = mesh.tet_volume(0).abs();
        let volumes = remove_pores(&mut mesh);
        assert_eq!(volumes.len(), 1);
        assert!((volumes[&3].abs() - pore_volume).abs() < 1e-12);
        assert_eq!(mesh.tets.len(), 2);
        assert_eq!(mesh.tet_region, [1, 2]);
        // The pore's cut face is gone, its matrix and particle faces are one tag.
        assert_eq!(mesh.faces.len(), 3);
        let names: Vec<&str> = mesh
            .face_tag
            .iter()
            .map(|&t| mesh.tags.face_name(t).unwrap())
            .collect();
        assert_eq!(names, ["pore_3", "pore_3", "lateral"]);
        assert_eq!(mesh.tags.face_tag(mesh.face_tag[0]), Some(FaceTag::Pore(3)));
        assert!(mesh.tags.regions.iter().all(|(l, _)| *l != 3));
        // Point 0..5 all still used.
        assert_eq!(mesh.points.len(), 6);
    }
}
