//! Mesh and surface writers, one file per format. Every writer goes through a temporary file.

mod msh;
mod surface;
mod vtu;

pub use msh::write_msh22;
pub use surface::{complex_tags, write_particle_stls, write_ply};
pub use vtu::write_vtu;
