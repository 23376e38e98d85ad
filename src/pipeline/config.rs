//! A job's configuration: every stage's parameters in one TOML table per stage,
//! read from job files, set key by key (the C API), checked before any work, with
//! the presets that remake published workflows.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::export::ExportOptions;
use crate::imageops::ImagingOptions;
use crate::labelling::LabelOptions;
use crate::mesh::MeshOptions;
use crate::model::Grid;
use crate::surface::{RemeshMode, SurfaceOptions};

/// Every parameter of a job, one table per stage, with documented defaults. Read
/// from TOML (unknown keys are refused); `tomomesh config` prints it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobConfig {
    /// Integer downscaling of the grey scan (block mean) before imaging, when
    /// meshing a scan finer than the mesh needs; lengths in voxels then count
    /// coarse voxels (default 1).
    pub grey_downscale: usize,
    /// Integer downscaling of the labels (majority vote, no particle lost) before
    /// surface extraction, when meshing (default 1).
    pub downscale: usize,
    pub imaging: ImagingOptions,
    pub labelling: LabelOptions,
    pub surface: SurfaceOptions,
    pub mesh: MeshOptions,
    pub export: ExportOptions,
}

impl Default for JobConfig {
    fn default() -> Self {
        JobConfig {
            grey_downscale: 1,
            downscale: 1,
            imaging: ImagingOptions::default(),
            labelling: LabelOptions::default(),
            surface: SurfaceOptions::default(),
            mesh: MeshOptions::default(),
            export: ExportOptions::default(),
        }
    }
}

/// The fewest voxels a downscaling may leave across the scan's smallest side.
pub const MIN_VOXELS_ACROSS: usize = 8;

/// A job file's text, or the error that names it.
pub(super) fn read_job_text(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| {
        Error::input(
            path,
            format!("cannot read the job file: {e}"),
            "check the path",
        )
    })
}

impl JobConfig {
    /// Reads a TOML job file.
    pub fn from_file(path: &std::path::Path) -> Result<JobConfig> {
        let text = read_job_text(path)?;
        if let Some(old) = toml::from_str::<toml::Table>(&text)
            .ok()
            .and_then(|t| renamed_key(&t))
        {
            return Err(Error::input(path, old.problem(), old.fix()));
        }
        toml::from_str(&text).map_err(|e| {
            Error::input(
                path,
                format!("invalid job file: {}", e.to_string().trim()),
                "run `tomomesh config` for every key with its default",
            )
        })
    }

    /// Reads a job configuration from TOML text (the job file's layout).
    pub fn from_toml(text: &str) -> Result<JobConfig> {
        if let Some(old) = toml::from_str::<toml::Table>(text)
            .ok()
            .and_then(|t| renamed_key(&t))
        {
            return Err(Error::parameter(old.problem(), old.fix()));
        }
        toml::from_str(text).map_err(|e| {
            Error::parameter(
                format!("invalid job configuration: {}", e.to_string().trim()),
                "run `tomomesh config` for every key with its default",
            )
        })
    }

    /// Sets one key, dotted as in `tomomesh config` (`labelling.sieve_radius_mm`),
    /// to a TOML value (`1.5`, `true`, `"otsu"`, `["msh22"]`, `{ cylinder = ... }`).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        let value: toml::Value = toml::from_str::<toml::Table>(&format!("value = {value}"))
            .ok()
            .and_then(|mut t| t.remove("value"))
            .ok_or_else(|| {
                Error::parameter(
                    format!("`{key}`: '{value}' is not a TOML value"),
                    "give a number (1.5), a boolean (true), a quoted string (\"msh22\") or an array",
                )
            })?;
        // The key alone, as a table, to tell an earlier version's key.
        let probe = key.rsplit('.').fold(value.clone(), |inner, part| {
            toml::Value::Table(toml::Table::from_iter([(part.to_string(), inner)]))
        });
        if let Some(old) = probe.as_table().and_then(renamed_key) {
            return Err(Error::parameter(old.problem(), old.fix()));
        }
        let mut root = toml::Table::try_from(&*self).map_err(|e| {
            Error::internal(format!("the job configuration does not serialise: {e}"))
        })?;
        let mut table = &mut root;
        let mut parts = key.split('.').peekable();
        while let Some(part) = parts.next() {
            if part.is_empty() {
                break;
            }
            if parts.peek().is_none() {
                table.insert(part.to_string(), value);
                let config: JobConfig = root.try_into().map_err(|e: toml::de::Error| {
                    Error::parameter(
                        format!("cannot set `{key}`: {}", e.to_string().trim()),
                        "run `tomomesh config` for every key with its default and type",
                    )
                })?;
                config.validate()?;
                *self = config;
                return Ok(());
            }
            table = match table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            {
                toml::Value::Table(t) => t,
                _ => break,
            };
        }
        Err(Error::parameter(
            format!("`{key}` is not a key of the job configuration"),
            "name a key as `tomomesh config` prints it, with its table: `labelling.sieve_radius_mm`",
        ))
    }

    /// The checks that need the scan's grid, made before any work on it: no
    /// downscaling (of the grey scan, then of the labels) that leaves fewer than
    /// [`MIN_VOXELS_ACROSS`] voxels across, and no length larger than the scan.
    /// `grey_downscaled`: whether the job downscales the grey scan (meshing does,
    /// labelling alone does not).
    pub fn check_for_scan(&self, grid: &Grid, grey_downscaled: bool) -> Result<()> {
        let smallest = grid.shape.iter().copied().min().unwrap_or(0);
        // The labels are downscaled after the grey scan.
        let grey = if grey_downscaled {
            self.grey_downscale.max(1)
        } else {
            1
        };
        for (key, factor, overall) in [
            ("grey_downscale", grey, grey),
            ("downscale", self.downscale, grey * self.downscale.max(1)),
        ] {
            Error::check_option(
                smallest / overall >= MIN_VOXELS_ACROSS,
                key,
                factor,
                &format!(
                    "a factor that leaves {MIN_VOXELS_ACROSS} voxels across the scan's smallest side ({smallest} voxels)"
                ),
                "give a smaller factor, or 1 (none)",
            )?;
        }
        let extent = (0..3)
            .map(|k| grid.shape[2 - k] as f64 * grid.spacing[k])
            .fold(0.0, f64::max);
        let labelling = &self.labelling;
        let mut lengths = vec![
            ("labelling.sieve_radius_mm", labelling.sieve_radius_mm),
            (
                "labelling.opening_radius_mm",
                Some(labelling.opening_radius_mm),
            ),
            (
                "labelling.closing_radius_mm",
                Some(labelling.closing_radius_mm),
            ),
            ("labelling.pore_min_radius_mm", labelling.pore_min_radius_mm),
            (
                "imaging.sample_margin_mm",
                Some(self.imaging.sample_margin_mm),
            ),
            ("surface.itz_thickness_mm", self.surface.itz_thickness_mm),
        ];
        match &self.surface.remesh.mode {
            RemeshMode::Uniform { edge_length_mm } => {
                lengths.push(("surface.remesh.edge_length_mm", Some(*edge_length_mm)))
            }
            RemeshMode::Graded(sizing) => {
                lengths.push(("surface.remesh.sizing.min_size_mm", sizing.min_size_mm));
                lengths.push(("surface.remesh.sizing.max_size_mm", sizing.max_size_mm));
            }
            RemeshMode::Off => {}
        }
        for (key, value) in lengths {
            if let Some(v) = value {
                Error::check_option(
                    v <= extent,
                    key,
                    v,
                    &format!("a length within the scan ({extent:.3} mm across)"),
                    "give the length in mm (not in voxels or micrometres), below the scan's size",
                )?;
            }
        }
        Ok(())
    }

    /// The configuration as TOML, every key with its value.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("the job configuration serialises")
    }

    pub(super) fn validate(&self) -> Result<()> {
        let imaging = &self.imaging;
        if let (Some(m), Some(p)) = (imaging.modality, imaging.polarity) {
            if m.polarity() != p {
                return Err(Error::parameter(
                    format!(
                        "modality {m:?} means {:?} aggregates, but the polarity is given as {p:?}",
                        m.polarity()
                    ),
                    "give one of `imaging.modality` (--modality) and `imaging.polarity` \
                     (--polarity), or two that agree",
                ));
            }
        }
        if self.downscale == 0 || self.grey_downscale == 0 {
            return Err(Error::parameter(
                "a downscaling factor of 0 is not a factor",
                "give `downscale` / `grey_downscale` 1 (none), 2, 3...",
            ));
        }
        self.imaging.validate()?;
        self.labelling.validate()?;
        crate::surface::validate(&self.surface)?;
        self.mesh.validate()?;
        if self.surface.itz_thickness_mm.is_some() && !self.mesh.preserve_surface {
            return Err(Error::parameter(
                "an ITZ needs the surfaces kept as they are: its prisms are built on their triangles",
                "leave `mesh.preserve_surface` at true, or leave `surface.itz_thickness_mm` unset",
            ));
        }
        self.export.validate()
    }
}

/// A key of an earlier version's job files, and the key that replaced it.
struct RenamedKey {
    old: &'static str,
    new: &'static str,
}

impl RenamedKey {
    fn problem(&self) -> String {
        format!(
            "`{}` is no longer a key: {} replaced it",
            self.old, self.new
        )
    }

    fn fix(&self) -> String {
        format!(
            "write {} instead (see docs/CHANGELOG.md; `tomomesh config` prints every key)",
            self.new
        )
    }
}

/// The first key of an earlier version in a job's table. `surface.remesh` was a
/// boolean; it is now the remeshing's table.
fn renamed_key(job: &toml::Table) -> Option<RenamedKey> {
    let surface = job.get("surface")?.as_table()?;
    let renamed = [
        (
            "remesh",
            "`surface.remesh.mode` (\"off\", \"uniform\" or \"graded\")",
        ),
        (
            "edge_length_mm",
            "`surface.remesh = { mode = \"uniform\", edge_length_mm = ... }`",
        ),
        (
            "sizing",
            "`[surface.remesh.sizing]` (with `surface.remesh.mode = \"graded\"`)",
        ),
        ("remesh_iterations", "`surface.remesh.iterations`"),
        ("resample_junctions", "`surface.remesh.resample_junctions`"),
    ];
    renamed.into_iter().find_map(|(key, new)| {
        let value = surface.get(key)?;
        let old = match key {
            "remesh" if value.is_bool() => "surface.remesh = true/false",
            "remesh" => return None,
            "edge_length_mm" => "surface.edge_length_mm",
            "sizing" => "surface.sizing",
            "remesh_iterations" => "surface.remesh_iterations",
            _ => "surface.resample_junctions",
        };
        Some(RenamedKey { old, new })
    })
}

/// The published workflows' parameters as job files (`--preset`), so that a mesh
/// can be remade the old way and `compare`d with the default.
pub const PRESETS: [(&str, &str); 2] = [
    (
        "seed-workflow1",
        include_str!("presets/seed-workflow1.toml"),
    ),
    (
        "seed-workflow2",
        include_str!("presets/seed-workflow2.toml"),
    ),
];

impl JobConfig {
    /// The job of a preset of [`PRESETS`] (keys it does not set keep their defaults).
    pub fn preset(name: &str) -> Result<JobConfig> {
        let (_, text) = PRESETS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
            Error::parameter(
                format!("no preset named '{name}'"),
                format!("use one of {}", names.join(", ")),
            )
        })?;
        JobConfig::from_toml(text)
    }
}
