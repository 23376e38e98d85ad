//! Mesh writers, one file per format. Every writer goes through a temporary file.

mod msh;
mod vtu;

pub use msh::write_msh22;
pub use vtu::write_vtu;
