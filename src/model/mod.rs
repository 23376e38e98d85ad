//! Plain data passed between stages. No algorithms live here.
//!
//! Array order is `[z, y, x]`; world coordinates are `(x, y, z)` in millimetres with
//! `world = origin + index * spacing`.

mod mesh;
pub mod mesh_math {
    //! Small vector helpers for tets and triangles.
    pub use super::mesh::{cross, dot, signed_volume, sub};
}
mod sample;
mod surface;
mod tags;
mod volume;

pub use mesh::TetMesh;
pub use sample::{Cylinder, SampleBox, SampleShape};
pub use surface::{SurfaceComplex, SurfaceTriangle};
pub use tags::{FaceTag, TagTable, MATRIX_LABEL, OUTSIDE_LABEL};
pub use volume::{AnyVolume, Grid, LabelVolume, Volume};
