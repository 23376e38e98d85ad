//! The remeshing's one option (`[surface.remesh]`): off, uniform with its edge
//! length, or graded with its sizes, and how the junction curves and iterations go.

use serde::{Deserialize, Serialize};

use crate::surface::sizing::SizingOptions;

/// How the smoothed surfaces are remeshed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RemeshTable", into = "RemeshTable")]
pub struct RemeshOptions {
    pub mode: RemeshMode,
    /// Iterations of the remeshing (default 3).
    pub iterations: u32,
    /// Resample the junction curves to the sizes (or the edge length) before
    /// remeshing (default true; false keeps one curve vertex per voxel, with 25-52 %
    /// more tets on the sweep phantoms). Where the resampled curves leave a
    /// particle's volume off or triangles intersecting, the curves around the
    /// patches concerned keep their vertices (see `RemeshReport`).
    pub resample_junctions: bool,
}

/// Off, uniform or graded.
#[derive(Debug, Clone, PartialEq)]
pub enum RemeshMode {
    /// One vertex per voxel corner, which makes meshes several times larger.
    Off,
    /// CGAL isotropic remeshing of every patch to one edge length in mm.
    Uniform { edge_length_mm: f64 },
    /// Our graded remesher, to sizes that follow the thin layers between sheets,
    /// the junction curves and the curvature, between a minimum and a maximum.
    Graded(SizingOptions),
}

impl Default for RemeshOptions {
    fn default() -> Self {
        RemeshOptions {
            mode: RemeshMode::Graded(SizingOptions::default()),
            iterations: 3,
            resample_junctions: true,
        }
    }
}

impl RemeshOptions {
    /// The remeshing off, the rest as by default.
    pub fn off() -> Self {
        RemeshOptions {
            mode: RemeshMode::Off,
            ..RemeshOptions::default()
        }
    }

    /// Uniform remeshing to `edge_length_mm`, the rest as by default.
    pub fn uniform(edge_length_mm: f64) -> Self {
        RemeshOptions {
            mode: RemeshMode::Uniform { edge_length_mm },
            ..RemeshOptions::default()
        }
    }

    /// Graded remeshing to `sizing`, the rest as by default.
    pub fn graded(sizing: SizingOptions) -> Self {
        RemeshOptions {
            mode: RemeshMode::Graded(sizing),
            ..RemeshOptions::default()
        }
    }
}

impl RemeshMode {
    /// The target edge length in mm on voxels of `voxel` mm (graded: two voxels,
    /// what patches without sizes fall back to) and the graded sizes; None when off.
    pub(crate) fn target(&self, voxel: f64) -> Option<(f64, Option<&SizingOptions>)> {
        match self {
            RemeshMode::Off => None,
            RemeshMode::Uniform { edge_length_mm } => Some((*edge_length_mm, None)),
            RemeshMode::Graded(sizing) => Some((2.0 * voxel, Some(sizing))),
        }
    }
}

/// The `[surface.remesh]` table as written in a job file.
#[derive(Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct RemeshTable {
    mode: ModeName,
    #[serde(skip_serializing_if = "Option::is_none")]
    edge_length_mm: Option<f64>,
    iterations: u32,
    resample_junctions: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    sizing: Option<SizingOptions>,
}

#[derive(Serialize, Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "lowercase")]
enum ModeName {
    Off,
    Uniform,
    Graded,
}

/// The defaults of keys left out: the mode's own keys are absent, not defaulted,
/// so that a table giving another mode does not inherit the graded sizes.
impl Default for RemeshTable {
    fn default() -> Self {
        let defaults = RemeshOptions::default();
        RemeshTable {
            mode: ModeName::Graded,
            edge_length_mm: None,
            iterations: defaults.iterations,
            resample_junctions: defaults.resample_junctions,
            sizing: None,
        }
    }
}

impl TryFrom<RemeshTable> for RemeshOptions {
    type Error = String;

    fn try_from(t: RemeshTable) -> Result<Self, String> {
        let mode = match (t.mode, t.edge_length_mm, t.sizing) {
            (ModeName::Off, None, None) => RemeshMode::Off,
            (ModeName::Uniform, Some(edge_length_mm), None) => {
                RemeshMode::Uniform { edge_length_mm }
            }
            (ModeName::Graded, None, sizing) => RemeshMode::Graded(sizing.unwrap_or_default()),
            (ModeName::Uniform, None, _) => {
                return Err(
                    "mode = \"uniform\" needs `edge_length_mm` (the target edge \
                     length in mm): set `surface.remesh = { mode = \"uniform\", \
                     edge_length_mm = 0.75 }`"
                        .into(),
                )
            }
            (mode, _, _) => {
                let name = match mode {
                    ModeName::Off => "off",
                    ModeName::Uniform => "uniform",
                    ModeName::Graded => "graded",
                };
                return Err(format!(
                    "mode = \"{name}\" takes no {}: `edge_length_mm` goes with mode = \
                     \"uniform\", `[surface.remesh.sizing]` with mode = \"graded\"",
                    if t.edge_length_mm.is_some() {
                        "`edge_length_mm`"
                    } else {
                        "`[surface.remesh.sizing]`"
                    }
                ));
            }
        };
        Ok(RemeshOptions {
            mode,
            iterations: t.iterations,
            resample_junctions: t.resample_junctions,
        })
    }
}

impl From<RemeshOptions> for RemeshTable {
    fn from(o: RemeshOptions) -> Self {
        let (mode, edge_length_mm, sizing) = match o.mode {
            RemeshMode::Off => (ModeName::Off, None, None),
            RemeshMode::Uniform { edge_length_mm } => {
                (ModeName::Uniform, Some(edge_length_mm), None)
            }
            RemeshMode::Graded(sizing) => (ModeName::Graded, None, Some(sizing)),
        };
        RemeshTable {
            mode,
            edge_length_mm,
            iterations: o.iterations,
            resample_junctions: o.resample_junctions,
            sizing,
        }
    }
}
