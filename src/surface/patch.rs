//! A triangle of the working complex during remeshing, with its patch (a tag on
//! one part of the sample boundary).

use super::net::Parts;
use crate::model::FaceTag;

/// A triangle of the working complex with its quad's patch.
#[derive(Clone, Copy)]
pub(crate) struct PatchTriangle {
    pub vertices: [u32; 3],
    pub inside: u32,
    pub outside: u32,
    pub tag: FaceTag,
    pub parts: Parts,
    /// Index of the patch in the remeshing's list.
    pub patch: u32,
}

impl PatchTriangle {
    /// The patch: its tag and the part of the sample boundary it is on.
    pub(crate) fn patch_key(&self) -> (FaceTag, Parts) {
        (self.tag, self.parts)
    }
}
