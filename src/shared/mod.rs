//! Helpers that several stages use and that are not stages themselves: atomic file
//! output, connected components, Gaussian convolution, histograms, per-particle
//! measures, the memory left, bucket grids and the closest-triangle search, a boundary's topology, and the child-process isolation every TetGen and CGAL call runs in.
//! Stages may import these (and `model`, `error`); a helper imports no stage.

pub mod atomic;
pub mod buckets;
pub mod components;
pub mod edt;
pub mod gaussian;
pub mod histogram;
pub(crate) mod isolate;
pub mod measures;
pub mod memory;
pub mod raster;
pub mod tet_shape;
pub mod topology;
pub mod triangle_search;

pub use atomic::write_atomic;
pub use isolate::{remove_on_stop, stop_cleanly_on_signals, watch_child, Watched};
