//! The value sets of the command line's flags (clap), each mapped onto the library's
//! option where it has one.

use clap::ValueEnum;

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CohesiveArg {
    None,
    Interfaces,
    Contacts,
    All,
}

impl CohesiveArg {
    pub fn faces(self) -> tomomesh::export::CohesiveFaces {
        use tomomesh::export::CohesiveFaces;
        match self {
            CohesiveArg::None => CohesiveFaces::None,
            CohesiveArg::Interfaces => CohesiveFaces::Interfaces,
            CohesiveArg::Contacts => CohesiveFaces::Contacts,
            CohesiveArg::All => CohesiveFaces::All,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ShapeArg {
    Auto,
    Cylinder,
    Box,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum SmoothArg {
    Taubin,
    Hc,
    Laplace,
    None,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub enum SampleArg {
    Cylinder,
    Box,
    None,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum DenoiseArg {
    Diffusion,
    Gaussian,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum PoresArg {
    Matrix,
    Void,
    Region,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum PhasesArg {
    Mixture,
    Otsu,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum PolarityArg {
    Dark,
    Bright,
    Auto,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ModalityArg {
    Neutron,
    Xray,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ParticlesArg {
    Auto,
    Regions,
    Components,
}

// The arguments of `tomomesh sweep` (its help is the variant's).
