//! Surface checks and repair. CGAL is reached through its bridge in `cgal`.

pub mod cgal;
mod check;

pub use check::{check_complex, check_topology, ComplexCheck};
