//! Job files for `tomomesh run`: the stage tables of [`JobConfig`] plus `[input]`
//! (one scan, or several by path or glob) and `[output]` (a folder and the mesh
//! formats). Paths are relative to the job file's folder. Everything is checked
//! when the file is read: keys, values, that every scan exists and that no two
//! scans of a batch would write the same folder.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::config::{read_job_text, JobConfig};
use crate::error::{Error, Result};
use crate::export::MeshFormat;
use crate::io::{check_voxel_size, Endian, RawSpec, ReadOptions};

/// `[input]`: the scan or scans, and what their files do not say.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InputSpec {
    /// One scan.
    pub scan: Option<PathBuf>,
    /// Several scans, a batch: paths or glob patterns (`scans/*.tif`).
    pub scans: Vec<String>,
    /// Voxel edge in mm; wins over the files' metadata, needed without it.
    pub voxel_size: Option<f64>,
    /// For raw files: their layout.
    pub raw: Option<RawInput>,
}

/// `[input.raw]`: dimensions `[z, y, x]`, sample type, byte order, header.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawInput {
    pub dims: [usize; 3],
    pub dtype: String,
    #[serde(default = "little")]
    pub endian: String,
    #[serde(default)]
    pub header_bytes: u64,
}

fn little() -> String {
    "little".into()
}

/// `[output]`: where the meshes go and in which formats.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSpec {
    /// The folder: the mesh files of one scan, or a folder per scan of a batch
    /// (named after the scan's file) and the batch summary.
    pub dir: PathBuf,
    /// The mesh formats (as `export.formats`, which a job file leaves to this key).
    pub formats: Vec<MeshFormat>,
    /// The files' stem in each folder.
    pub name: String,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            dir: PathBuf::from("out"),
            formats: crate::export::ExportOptions::default().formats,
            name: "mesh".into(),
        }
    }
}

/// One scan of a job and where its mesh goes.
#[derive(Debug, Clone, PartialEq)]
pub struct JobScan {
    pub scan: PathBuf,
    /// The Gmsh file's path; the other formats and the JSON summary beside it.
    pub output: PathBuf,
}

/// A job file, read and checked: its stages' configuration, its scans resolved
/// against the file's folder, and their outputs.
#[derive(Debug, Clone)]
pub struct JobFile {
    pub path: PathBuf,
    pub config: JobConfig,
    pub read: ReadOptions,
    pub voxel_size: Option<f64>,
    /// The output folder, resolved.
    pub dir: PathBuf,
    pub scans: Vec<JobScan>,
    /// Several scans (`scans`): a folder per scan and a batch summary.
    pub batch: bool,
}

impl JobFile {
    /// Reads and checks a job file: unknown keys, bad values and missing scans
    /// are refused with the file and the key named.
    pub fn read(path: &Path) -> Result<JobFile> {
        Self::read_for_scan(path, None, None)
    }

    /// [`JobFile::read`], with `scan` meshed instead of `[input]`'s scans and
    /// written into `dir` instead of `output.dir` where given (a workflow engine's
    /// job per scan). Both are taken as given, not relative to the job file.
    pub fn read_for_scan(
        path: &Path,
        scan: Option<PathBuf>,
        dir: Option<PathBuf>,
    ) -> Result<JobFile> {
        let text = read_job_text(path)?;
        let absolute = |p: PathBuf| std::path::absolute(&p).unwrap_or(p);
        Self::parse_for_scan(&text, path, scan.map(absolute), dir.map(absolute))
            .map_err(|e| in_file(path, e))
    }

    /// A job from TOML text, read from `path`: its paths are relative to the
    /// folder of `path`.
    pub fn parse(text: &str, path: &Path) -> Result<JobFile> {
        Self::parse_for_scan(text, path, None, None)
    }

    fn parse_for_scan(
        text: &str,
        path: &Path,
        scan: Option<PathBuf>,
        dir: Option<PathBuf>,
    ) -> Result<JobFile> {
        let base = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new(""));
        let mut table: toml::Table = toml::from_str(text).map_err(|e| {
            Error::parameter(
                format!("invalid job file: {}", e.to_string().trim()),
                "run `tomomesh config --job` for a job file with every key",
            )
        })?;
        let mut input: InputSpec = take_table(&mut table, "input")?;
        let mut output: OutputSpec = take_table(&mut table, "output")?;
        if let Some(scan) = scan {
            input.scan = Some(scan);
            input.scans.clear();
        }
        if let Some(dir) = dir {
            output.dir = dir;
        }
        if table
            .get("export")
            .and_then(|e| e.as_table())
            .is_some_and(|e| e.contains_key("formats"))
        {
            return Err(Error::parameter(
                "`export.formats` in a job file: the formats are `output.formats` there",
                "move the list to `[output] formats = [...]`",
            ));
        }
        let rest = toml::to_string(&table)
            .map_err(|e| Error::internal(format!("a parsed job file does not serialise: {e}")))?;
        let mut config = JobConfig::from_toml(&rest)?;
        config.export.formats = output.formats.clone();
        config.validate()?;
        if let Some(size) = input.voxel_size {
            check_voxel_size(size).map_err(|_| {
                Error::parameter(
                    format!("`input.voxel_size` = {size}: not a voxel edge from 1e-6 to 1000 mm"),
                    "give the scans' voxel edge in millimetres, e.g. 0.1",
                )
            })?;
        }
        let read = ReadOptions {
            raw: input.raw.as_ref().map(raw_spec).transpose()?,
        };
        let dir = base.join(&output.dir);
        let (scans, batch) = resolve_scans(&input, base, &dir, &output.name)?;
        Ok(JobFile {
            path: path.to_path_buf(),
            config,
            read,
            voxel_size: input.voxel_size,
            dir,
            scans,
            batch,
        })
    }

    /// A job file with every key at its default: the whole job's keys, `[input]`
    /// and `[output]`, then the stage tables.
    pub fn template() -> String {
        let mut config = toml::Table::try_from(JobConfig::default())
            .expect("the default configuration serialises");
        if let Some(export) = config.get_mut("export").and_then(|e| e.as_table_mut()) {
            export.remove("formats");
        }
        // Keys outside any table come first: after `[output]` they would be its.
        let (tables, keys): (toml::Table, toml::Table) =
            config.into_iter().partition(|(_, v)| v.is_table());
        let render = |t: &toml::Table| toml::to_string_pretty(t).expect("serialises");
        let output = toml::to_string_pretty(&OutputSpec::default()).expect("serialises");
        format!(
            "# tomomesh job file, for `tomomesh run JOB.toml`: paths relative to this file,\n\
             # lengths in mm. `tomomesh config` explains the stage tables' keys.\n\
             {}\n\
             [input]\n\
             # One scan; or a batch: scans = [\"scans/*.tif\", \"other/scan.npy\"] (a folder\n\
             # per scan under output.dir, and batch.csv / batch.html there).\n\
             scan = \"scan.tif\"\n\
             # voxel_size = 0.05   # mm; needed where the files do not say\n\
             # [input.raw]         # raw files: dims = [z, y, x], dtype = \"u16\", endian = \"little\", header_bytes = 0\n\n\
             [output]\n{output}\n{}",
            render(&keys),
            render(&tables)
        )
    }
}

/// The error `e` of the job file `path`, naming the file.
fn in_file(path: &Path, e: Error) -> Error {
    match e {
        Error::Parameter { problem, fix } => Error::input(path, problem, fix),
        other => other,
    }
}

/// Removes table `key` from `table` and reads it (its defaults where absent).
fn take_table<T: serde::de::DeserializeOwned + Default>(
    table: &mut toml::Table,
    key: &str,
) -> Result<T> {
    match table.remove(key) {
        None => Ok(T::default()),
        Some(value) => value.try_into().map_err(|e: toml::de::Error| {
            Error::parameter(
                format!("`[{key}]`: {}", e.to_string().trim()),
                "run `tomomesh config --job` for a job file with every key",
            )
        }),
    }
}

fn raw_spec(raw: &RawInput) -> Result<RawSpec> {
    if !["u8", "u16", "f32"].contains(&raw.dtype.as_str()) {
        return Err(Error::parameter(
            format!(
                "`input.raw.dtype`: unsupported raw sample type '{}'",
                raw.dtype
            ),
            "give u8, u16 or f32 (convert other types first)",
        ));
    }
    let endian = match raw.endian.as_str() {
        "little" => Endian::Little,
        "big" => Endian::Big,
        other => {
            return Err(Error::parameter(
                format!("`input.raw.endian`: unknown byte order '{other}'"),
                "give \"little\" or \"big\"",
            ))
        }
    };
    Ok(RawSpec {
        dims: raw.dims,
        dtype: raw.dtype.clone(),
        endian,
        header_bytes: raw.header_bytes,
    })
}

/// The scans (one, or a batch of paths and globs, sorted within each pattern) and
/// their outputs under `dir`; refuses none, both keys, a pattern matching nothing
/// and two scans of a batch that would share a folder.
fn resolve_scans(
    input: &InputSpec,
    base: &Path,
    dir: &Path,
    name: &str,
) -> Result<(Vec<JobScan>, bool)> {
    let file_name = format!("{name}.msh");
    match (&input.scan, input.scans.is_empty()) {
        (Some(_), false) => Err(Error::parameter(
            "both `input.scan` and `input.scans` are given",
            "give `scan` for one scan or `scans` for a batch",
        )),
        (None, true) => Err(Error::parameter(
            "no scan: `input.scan` and `input.scans` are both missing",
            "give `[input] scan = \"PATH\"`, or `scans = [\"PATTERN\", ...]` for a batch",
        )),
        (Some(scan), true) => {
            let scan = base.join(scan);
            exists(&scan, "`input.scan`")?;
            Ok((
                vec![JobScan {
                    scan,
                    output: dir.join(file_name),
                }],
                false,
            ))
        }
        (None, false) => {
            let mut scans = Vec::new();
            for pattern in &input.scans {
                scans.extend(matches(base, pattern)?);
            }
            let mut folders: HashMap<String, &PathBuf> = HashMap::new();
            for scan in &scans {
                let stem = folder_name(scan);
                if let Some(other) = folders.insert(stem.clone(), scan) {
                    return Err(Error::parameter(
                        format!(
                            "`input.scans`: {} and {} would both write {}",
                            other.display(),
                            scan.display(),
                            dir.join(&stem).display()
                        ),
                        "give each scan of a batch its own file name, or list each scan once",
                    ));
                }
            }
            let jobs = scans
                .iter()
                .map(|scan| JobScan {
                    scan: scan.clone(),
                    output: dir.join(folder_name(scan)).join(&file_name),
                })
                .collect();
            Ok((jobs, true))
        }
    }
}

/// The scans a pattern names: itself when it has no wildcard (it must exist),
/// else its matches, sorted; at least one.
fn matches(base: &Path, pattern: &str) -> Result<Vec<PathBuf>> {
    let path = base.join(pattern);
    if !pattern.contains(['*', '?', '[']) {
        exists(&path, "`input.scans`")?;
        return Ok(vec![path]);
    }
    let text = path.to_string_lossy();
    let found = glob::glob(&text).map_err(|e| {
        Error::parameter(
            format!("`input.scans`: '{pattern}' is not a glob pattern: {e}"),
            "use `*`, `?` and `[...]` as in a shell",
        )
    })?;
    let mut paths: Vec<PathBuf> = found.filter_map(|p| p.ok()).collect();
    paths.sort();
    if paths.is_empty() {
        return Err(Error::parameter(
            format!("`input.scans`: '{pattern}' matches no file ({text})"),
            "check the pattern; it is relative to the job file's folder",
        ));
    }
    Ok(paths)
}

fn exists(path: &Path, key: &str) -> Result<()> {
    if path.exists() {
        Ok(())
    } else {
        Err(Error::parameter(
            format!("{key}: {} does not exist", path.display()),
            "check the path; it is relative to the job file's folder",
        ))
    }
}

/// A batch scan's folder: its file name without the extension (a folder of
/// slices: its name).
fn folder_name(scan: &Path) -> String {
    let name = scan
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    match name.split_once('.') {
        Some((stem, _)) if !stem.is_empty() && !scan.is_dir() => stem.to_string(),
        _ => name,
    }
}
