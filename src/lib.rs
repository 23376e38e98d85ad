//! tomomesh: from a tomography scan to a conformal multi-region tetrahedral mesh.
//!
//! Stages (each a module with one entry function) pass plain `model` types; only
//! `pipeline` knows their order. See docs/ARCHITECTURE.md for the map and the conventions.
#![deny(unsafe_code)]

pub mod capi;
pub mod error;
pub mod export;
pub mod imageops;
pub mod io;
pub mod labelling;
pub mod mesh;
pub mod model;
pub mod phantom;
pub mod pipeline;
pub mod report;
pub mod shared;
pub mod surface;

pub use error::{Error, Result};
