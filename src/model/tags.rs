//! Label and tag numbering (docs/ARCHITECTURE.md): what a face separates, and the table of
//! region and face tag ids with their names.

use serde::Serialize;

/// Label of voxels outside the sample.
pub const OUTSIDE_LABEL: u32 = 0;
/// Label of the matrix (mortar).
pub const MATRIX_LABEL: u32 = 1;

/// The part of the sample surface a face lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleFace {
    Top,
    Bottom,
    Lateral,
}

impl SampleFace {
    pub fn name(self) -> &'static str {
        match self {
            SampleFace::Top => "top",
            SampleFace::Bottom => "bottom",
            SampleFace::Lateral => "lateral",
        }
    }

    /// The tag of a face of `label` on this part: the plane's own for the matrix,
    /// a cut face for a particle or pore.
    pub fn tag_of(self, label: u32) -> FaceTag {
        match (label, self) {
            (MATRIX_LABEL, SampleFace::Top) => FaceTag::Top,
            (MATRIX_LABEL, SampleFace::Bottom) => FaceTag::Bottom,
            (MATRIX_LABEL, SampleFace::Lateral) => FaceTag::Lateral,
            (l, part) => FaceTag::Cut(l, part),
        }
    }
}

/// What a boundary or interface face separates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FaceTag {
    /// Matrix / outside on the top plane.
    Top,
    Bottom,
    Lateral,
    /// Matrix / particle `label`.
    Interface(u32),
    /// Particle `label` / outside on one part of the sample surface: where the
    /// sample surface cuts a particle. A subset of that part's tag (`top` holds
    /// every face on the top plane).
    Cut(u32, SampleFace),
    /// Particle / particle, with `a < b`.
    Contact(u32, u32),
    /// The surface of pore `label` left as a hole (see `mesh::remove_pores`).
    Pore(u32),
    /// The interfacial transition zone around particle `label` / matrix: the outer
    /// side of the layer whose inner side is `Interface(label)`.
    ItzMortar(u32),
}

impl FaceTag {
    pub fn name(&self) -> String {
        match *self {
            FaceTag::Top => "top".into(),
            FaceTag::Bottom => "bottom".into(),
            FaceTag::Lateral => "lateral".into(),
            FaceTag::Interface(l) => format!("interface_{l}"),
            FaceTag::Cut(l, part) => format!("particle_{l}_cut_{}", part.name()),
            FaceTag::Contact(a, b) => format!("contact_{a}_{b}"),
            FaceTag::Pore(l) => format!("pore_{l}"),
            FaceTag::ItzMortar(l) => format!("itz_{l}_mortar"),
        }
    }

    /// The part of the sample surface the face lies on, for an outer face of the
    /// matrix, a particle or a pore region (not a pore left as a hole).
    pub fn sample_face(&self) -> Option<SampleFace> {
        match *self {
            FaceTag::Top => Some(SampleFace::Top),
            FaceTag::Bottom => Some(SampleFace::Bottom),
            FaceTag::Lateral => Some(SampleFace::Lateral),
            FaceTag::Cut(_, part) => Some(part),
            _ => None,
        }
    }

    /// Whether the face is on the outside of the mesh: the sample surface, or the
    /// surface of a pore left as a hole.
    pub fn is_outer(&self) -> bool {
        self.sample_face().is_some() || matches!(self, FaceTag::Pore(_))
    }
}

/// Region and face tag ids with their names, shared by every output format.
///
/// Region ids equal labels (`1` matrix, `l` particle or pore). Face ids: `top` 1,
/// `bottom` 2, `lateral` 3, then the other tags present, numbered from 4 in the
/// order of [`FaceTag`] (interfaces by label, cut faces by label and part of the
/// surface, contacts by label pair, the surfaces of holes by label). With pores
/// ([`TagTable::with_pores`]), a pore `p` is the region `pore_<p>`, its faces with
/// the matrix `interface_<p>`, with a particle `a` `contact_<a>_<p>`, and with the
/// outside `pore_<p>_cut_<part>`; a pore left as a hole is bounded by `pore_<p>`
/// faces alone.
///
/// Every face has one id, its patch of the surface complex. The sample surface's
/// three parts are also groups: [`TagTable::group_of`] gives a cut face the id of
/// `top`, `bottom` or `lateral`, so that those hold every face on their part,
/// whatever region is behind it; the cut ids are subsets of them.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TagTable {
    pub regions: Vec<(u32, String)>,
    pub faces: Vec<(u32, String)>,
    #[serde(skip)]
    face_tags: Vec<FaceTag>,
    /// The group of face id `i + 1` (see [`TagTable::group_of`]).
    #[serde(skip)]
    face_group: Vec<u32>,
    /// Labels from this one on are pores.
    #[serde(skip)]
    first_pore: Option<u32>,
    /// The label of the interfacial transition zone, when the mesh has one.
    #[serde(skip)]
    itz: Option<u32>,
}

impl TagTable {
    /// Builds the table from the region labels and face tags present.
    pub fn new(region_labels: &[u32], face_tags: &[FaceTag]) -> Self {
        let mut labels = region_labels.to_vec();
        labels.sort_unstable();
        labels.dedup();
        let regions = labels.iter().map(|&l| (l, String::new())).collect();
        let mut tags: Vec<FaceTag> = vec![FaceTag::Top, FaceTag::Bottom, FaceTag::Lateral];
        let mut rest: Vec<FaceTag> = face_tags
            .iter()
            .copied()
            .filter(|t| !matches!(t, FaceTag::Top | FaceTag::Bottom | FaceTag::Lateral))
            .collect();
        rest.sort_unstable();
        rest.dedup();
        tags.extend(rest);
        let faces = tags
            .iter()
            .enumerate()
            .map(|(i, _)| (i as u32 + 1, String::new()))
            .collect();
        TagTable {
            regions,
            faces,
            face_tags: tags,
            face_group: Vec::new(),
            first_pore: None,
            itz: None,
        }
        .with_pores(None)
    }

    /// The same table with the labels from `first_pore` on named as pores.
    pub fn with_pores(mut self, first_pore: Option<u32>) -> Self {
        self.first_pore = first_pore;
        let itz = self.itz;
        let is_pore = |l: u32| first_pore.is_some_and(|f| l >= f) && Some(l) != itz;
        for (l, name) in &mut self.regions {
            *name = if *l == MATRIX_LABEL {
                "matrix".to_string()
            } else if Some(*l) == itz {
                "itz".to_string()
            } else if is_pore(*l) {
                format!("pore_{l}")
            } else {
                format!("particle_{l}")
            };
        }
        for ((_, name), tag) in self.faces.iter_mut().zip(&self.face_tags) {
            *name = match *tag {
                FaceTag::Cut(p, part) if is_pore(p) => format!("pore_{p}_cut_{}", part.name()),
                t => t.name(),
            };
        }
        self.with_groups()
    }

    /// The same table with label `itz` (added to the regions if missing) named as
    /// the interfacial transition zone, `itz`.
    pub fn with_itz(mut self, itz: Option<u32>) -> Self {
        self.itz = itz;
        if let Some(l) = itz {
            if let Err(at) = self.regions.binary_search_by_key(&l, |r| r.0) {
                self.regions.insert(at, (l, String::new()));
            }
        }
        let first_pore = self.first_pore;
        self.with_pores(first_pore)
    }

    /// The label of the interfacial transition zone, if the mesh has one.
    pub fn itz(&self) -> Option<u32> {
        self.itz
    }

    /// Whether label `l` is a pore.
    pub fn is_pore(&self, l: u32) -> bool {
        self.first_pore.is_some_and(|f| l >= f) && Some(l) != self.itz
    }

    /// The first pore label, if pores are named.
    pub fn first_pore(&self) -> Option<u32> {
        self.first_pore
    }

    /// A table of names only, as a mesh file read back gives them (no [`FaceTag`]s).
    pub fn named(regions: Vec<(u32, String)>, faces: Vec<(u32, String)>) -> Self {
        TagTable {
            regions,
            faces,
            face_tags: Vec::new(),
            face_group: Vec::new(),
            first_pore: None,
            itz: None,
        }
        .with_groups()
    }

    /// The id of a face tag, if it is in the table.
    pub fn face_id(&self, tag: FaceTag) -> Option<u32> {
        // `face_tags` is sorted: top, bottom, lateral lead, as in `FaceTag`'s order.
        self.face_tags
            .binary_search(&tag)
            .ok()
            .map(|i| i as u32 + 1)
    }

    /// The id of the group face `id` is in: `top`, `bottom` or `lateral` for a
    /// face on that part of the sample surface (a cut face of a particle or pore
    /// too), else `id` itself. A table read back from a file, which has no
    /// [`FaceTag`]s, takes the names: `<...>_cut_<part>` is in `<part>`.
    pub fn group_of(&self, id: u32) -> u32 {
        self.face_group
            .get(id.checked_sub(1).map_or(usize::MAX, |i| i as usize))
            .copied()
            .unwrap_or(id)
    }

    /// `face_group` from the tags, or from the names where there are none.
    fn with_groups(mut self) -> Self {
        let id_of = |part: SampleFace| {
            self.faces
                .iter()
                .find(|(_, name)| name == part.name())
                .map(|&(id, _)| id)
        };
        let parts = [SampleFace::Top, SampleFace::Bottom, SampleFace::Lateral];
        let ids = parts.map(id_of);
        let group: Vec<u32> = self
            .faces
            .iter()
            .map(|(id, name)| {
                let part = match self.face_tag(*id) {
                    Some(tag) => tag.sample_face(),
                    None => parts
                        .into_iter()
                        .find(|p| name.ends_with(&format!("_cut_{}", p.name()))),
                };
                part.and_then(|p| ids[p as usize]).unwrap_or(*id)
            })
            .collect();
        // Ids are positions + 1 in a table of our own; a table read back may skip some.
        let dense = self
            .faces
            .iter()
            .enumerate()
            .all(|(i, (id, _))| *id == i as u32 + 1);
        self.face_group = if dense {
            group
        } else {
            let max = self.faces.iter().map(|(id, _)| *id).max().unwrap_or(0);
            let mut by_id: Vec<u32> = (1..=max).collect();
            for ((id, _), g) in self.faces.iter().zip(group) {
                by_id[*id as usize - 1] = g;
            }
            by_id
        };
        self
    }

    /// Whether face `id` is a subset of a group ([`TagTable::group_of`]): a cut face.
    pub fn is_subset(&self, id: u32) -> bool {
        self.group_of(id) != id
    }

    pub fn face_tag(&self, id: u32) -> Option<FaceTag> {
        self.face_tags.get(id.checked_sub(1)? as usize).copied()
    }

    pub fn face_name(&self, id: u32) -> Option<&str> {
        self.faces
            .get(id.checked_sub(1)? as usize)
            .map(|(_, n)| n.as_str())
    }

    pub fn region_name(&self, id: u32) -> Option<&str> {
        self.regions
            .iter()
            .find(|(l, _)| *l == id)
            .map(|(_, n)| n.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_face_is_in_its_part_of_the_sample_surface_and_a_subset_there() {
        let tags = TagTable::new(
            &[1, 2],
            &[
                FaceTag::Interface(2),
                FaceTag::Cut(2, SampleFace::Top),
                FaceTag::Cut(2, SampleFace::Lateral),
            ],
        );
        let id = |t| tags.face_id(t).unwrap();
        let cut_top = id(FaceTag::Cut(2, SampleFace::Top));
        assert_eq!(tags.face_name(cut_top), Some("particle_2_cut_top"));
        assert_eq!(tags.group_of(cut_top), id(FaceTag::Top));
        assert!(tags.is_subset(cut_top));
        let cut_lateral = id(FaceTag::Cut(2, SampleFace::Lateral));
        assert_eq!(tags.group_of(cut_lateral), id(FaceTag::Lateral));
        for own in [FaceTag::Top, FaceTag::Lateral, FaceTag::Interface(2)] {
            assert_eq!(tags.group_of(id(own)), id(own));
            assert!(!tags.is_subset(id(own)));
        }
        // A pore's cut is named as a pore's, in the same group.
        let pores = tags.clone().with_pores(Some(2));
        assert_eq!(pores.face_name(cut_top), Some("pore_2_cut_top"));
        assert_eq!(pores.group_of(cut_top), id(FaceTag::Top));
    }

    #[test]
    fn a_table_read_back_by_name_groups_the_cut_faces_too() {
        let named = TagTable::named(
            vec![(1, "matrix".into())],
            vec![
                (1, "top".into()),
                (3, "lateral".into()),
                (7, "particle_4_cut_lateral".into()),
                (9, "interface_4".into()),
            ],
        );
        assert_eq!(named.group_of(7), 3);
        assert_eq!(named.group_of(9), 9);
        assert_eq!(named.group_of(1), 1);
        assert_eq!(named.group_of(42), 42);
    }
}
