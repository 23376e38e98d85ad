//! Plain data passed between stages, and the interfaces stages reach each other
//! through. No algorithms live here.
//!
//! Array order is `[z, y, x]`; world coordinates are `(x, y, z)` in millimetres with
//! `world = origin + index * spacing`.

mod masks;
mod mesh;
pub mod mesh_math {
    //! Small vector helpers for tets and triangles.
    pub use crate::model::mesh::{
        bounding_box, closest_on_triangle, cross, dot, norm, signed_volume, sub,
    };
}
mod sample;
mod surface;
mod tags;
mod volume;

pub use masks::{zone, PhaseMasks};
pub use mesh::TetMesh;
pub use sample::{Cylinder, SampleBox, SampleShape};
pub use surface::{ItzShell, SurfaceComplex, SurfaceTriangle};
pub use tags::{FaceTag, SampleFace, TagTable, MATRIX_LABEL, OUTSIDE_LABEL};
pub use volume::{AnyVolume, Grid, LabelVolume, Volume};
