//! Label and tag numbering (DESIGN.md): what a face separates, and the table of
//! region and face tag ids with their names.

use serde::Serialize;

/// Label of voxels outside the sample.
pub const OUTSIDE_LABEL: u32 = 0;
/// Label of the matrix (mortar).
pub const MATRIX_LABEL: u32 = 1;

/// What a boundary or interface face separates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FaceTag {
    Top,
    Bottom,
    Lateral,
    /// Matrix / particle `label`.
    Interface(u32),
    /// Particle `label` / outside: where the sample surface cuts a particle.
    Cut(u32),
    /// Particle / particle, with `a < b`.
    Contact(u32, u32),
    /// The surface of pore `label` left as a hole (see `mesh::remove_pores`).
    Pore(u32),
}

impl FaceTag {
    pub fn name(&self) -> String {
        match *self {
            FaceTag::Top => "top".into(),
            FaceTag::Bottom => "bottom".into(),
            FaceTag::Lateral => "lateral".into(),
            FaceTag::Interface(l) => format!("interface_{l}"),
            FaceTag::Cut(l) => format!("particle_{l}_cut"),
            FaceTag::Contact(a, b) => format!("contact_{a}_{b}"),
            FaceTag::Pore(l) => format!("pore_{l}"),
        }
    }
}

/// Region and face tag ids with their names, shared by every output format.
///
/// Region ids equal labels (`1` matrix, `l` particle or pore). Face ids: `top` 1,
/// `bottom` 2, `lateral` 3, then the other tags present, numbered from 4 in the
/// order of [`FaceTag`] (interfaces by label, cut faces by label, contacts by label
/// pair, the surfaces of holes by label). With pores ([`TagTable::with_pores`]), a
/// pore `p` is the region `pore_<p>`, its faces with the matrix `interface_<p>`,
/// with a particle `a` `contact_<a>_<p>`, and with the outside `pore_<p>_cut`; a
/// pore left as a hole is bounded by `pore_<p>` faces alone.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TagTable {
    pub regions: Vec<(u32, String)>,
    pub faces: Vec<(u32, String)>,
    #[serde(skip)]
    face_tags: Vec<FaceTag>,
    /// Labels from this one on are pores.
    #[serde(skip)]
    first_pore: Option<u32>,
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
            first_pore: None,
        }
        .with_pores(None)
    }

    /// The same table with the labels from `first_pore` on named as pores.
    pub fn with_pores(mut self, first_pore: Option<u32>) -> Self {
        self.first_pore = first_pore;
        let is_pore = |l: u32| first_pore.is_some_and(|f| l >= f);
        for (l, name) in &mut self.regions {
            *name = if *l == MATRIX_LABEL {
                "matrix".to_string()
            } else if is_pore(*l) {
                format!("pore_{l}")
            } else {
                format!("particle_{l}")
            };
        }
        for ((_, name), tag) in self.faces.iter_mut().zip(&self.face_tags) {
            *name = match *tag {
                FaceTag::Cut(p) if is_pore(p) => format!("pore_{p}_cut"),
                t => t.name(),
            };
        }
        self
    }

    /// Whether label `l` is a pore.
    pub fn is_pore(&self, l: u32) -> bool {
        self.first_pore.is_some_and(|f| l >= f)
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
            first_pore: None,
        }
    }

    /// The id of a face tag, if it is in the table.
    pub fn face_id(&self, tag: FaceTag) -> Option<u32> {
        // `face_tags` is sorted: top, bottom, lateral lead, as in `FaceTag`'s order.
        self.face_tags
            .binary_search(&tag)
            .ok()
            .map(|i| i as u32 + 1)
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
