//! From flags to the library's parameters: a flag wins over the same key of the
//! job file (`--config`), keys in neither keep their defaults.

use tomomesh::error::{Error, Result};
use tomomesh::export::MeshFormat;
use tomomesh::imageops::{
    Denoise, ImagingOptions, Modality, PhaseModel, Polarity, SampleSpec, Threshold,
};
use tomomesh::io::{Endian, RawSpec, ReadOptions};
use tomomesh::labelling::{LabelOptions, PoreMode, Separation};
use tomomesh::model::{Cylinder, SampleBox};
use tomomesh::pipeline::JobConfig;
use tomomesh::surface::{RemeshMode, RemeshOptions, SizingOptions};

use super::args::{
    DenoiseArg, ImagingArgs, ModalityArg, PhasesArg, PolarityArg, PoresArg, RawArgs, RemeshArgs,
    ShapeArg,
};

impl ImagingArgs {
    /// The job file (or the defaults) with every flag given here applied on top.
    pub fn config(&self) -> Result<JobConfig> {
        let mut config = match (&self.config, &self.preset) {
            (Some(path), _) => JobConfig::from_file(path)?,
            (None, Some(name)) => JobConfig::preset(name)?,
            (None, None) => JobConfig::default(),
        };
        self.apply_imaging(&mut config.imaging)?;
        self.apply_labelling(&mut config.labelling)?;
        Ok(config)
    }

    /// The imaging flags given, on top of `imaging`.
    fn apply_imaging(&self, imaging: &mut ImagingOptions) -> Result<()> {
        if let Some(t) = &self.threshold {
            imaging.threshold = parse_threshold(t)?;
        }
        if let Some(m) = self.modality {
            imaging.modality = Some(match m {
                ModalityArg::Neutron => Modality::Neutron,
                ModalityArg::Xray => Modality::Xray,
            });
        }
        if let Some(p) = self.polarity {
            imaging.polarity = match p {
                PolarityArg::Dark => Some(Polarity::Dark),
                PolarityArg::Bright => Some(Polarity::Bright),
                PolarityArg::Auto => None,
            };
        }
        if let Some(d) = self.denoise {
            imaging.denoise = match d {
                DenoiseArg::Diffusion => Denoise::Diffusion,
                DenoiseArg::Gaussian => Denoise::Gaussian,
            };
        }
        if let Some(v) = self.denoise_sigma {
            imaging.denoise_sigma_vox = v;
        }
        if let Some(v) = self.diffusion_sigma {
            imaging.diffusion_sigma_vox = v;
        }
        if let Some(p) = self.phases {
            imaging.phases = match p {
                PhasesArg::Mixture => PhaseModel::Mixture,
                PhasesArg::Otsu => PhaseModel::Otsu,
            };
        }
        if let Some(v) = self.median_radius {
            imaging.median_radius_vox = v;
        }
        if let Some(text) = &self.refine_sigma {
            imaging.refine_sigma_vox =
                match text.as_str() {
                    "none" => None,
                    text => Some(text.parse::<f64>().ok().filter(|v| *v >= 0.0).ok_or_else(
                        || {
                            Error::parameter(
                        format!("--refine-sigma '{text}' is neither 'none' nor a sigma in voxels"),
                        "use e.g. --refine-sigma 0.5",
                    )
                        },
                    )?),
                };
        }
        if let Some(shape) = self.sample_shape {
            imaging.sample = match shape {
                ShapeArg::Auto => SampleSpec::Fit,
                ShapeArg::Cylinder => SampleSpec::FitCylinder,
                ShapeArg::Box => SampleSpec::FitBox,
            };
        }
        if let Some(c) = &self.cylinder {
            imaging.sample = SampleSpec::Cylinder(parse_cylinder(c)?);
        }
        if let Some(b) = &self.sample_box {
            imaging.sample = SampleSpec::Box(parse_box(b)?);
        }
        if self.keep_container {
            imaging.find_container_wall = false;
        }
        if let Some(m) = self.sample_margin {
            imaging.sample_margin_mm = m;
        }
        if self.no_flatten {
            imaging.flatten = false;
        }
        Ok(())
    }

    /// The labelling flags given, on top of `labelling`.
    fn apply_labelling(&self, labelling: &mut LabelOptions) -> Result<()> {
        if self.sieve_radius.is_some() {
            labelling.sieve_radius_mm = self.sieve_radius;
        }
        if let Some(v) = self.sieve_volume {
            labelling.sieve_volume_mm3 = v;
        }
        if let Some(v) = self.open_radius {
            labelling.opening_radius_mm = v;
        }
        if let Some(v) = self.close_radius {
            labelling.closing_radius_mm = v;
        }
        if let Some(v) = self.despeckle {
            labelling.despeckle_passes = v;
        }
        if let Some(v) = self.min_gap {
            labelling.min_gap_vox = v;
        }
        if let Some(p) = self.pores {
            labelling.pores = match p {
                PoresArg::Matrix => PoreMode::Matrix,
                PoresArg::Void => PoreMode::Void,
                PoresArg::Region => PoreMode::Region,
            };
        }
        if self.pore_min_radius.is_some() {
            labelling.pore_min_radius_mm = self.pore_min_radius;
        }
        if self.no_watershed {
            labelling.separation = Separation::Components;
        } else if self.watershed_h.is_some() || self.neck_ratio.is_some() {
            let (h, neck) = match labelling.separation {
                Separation::Watershed { h_mm, neck_ratio } => (h_mm, neck_ratio),
                Separation::Components => (None, 0.0),
            };
            let neck_ratio = self.neck_ratio.unwrap_or(neck);
            labelling.separation = Separation::Watershed {
                h_mm: self.watershed_h.or(h),
                neck_ratio,
            };
        }
        Ok(())
    }
}

fn parse_box(b: &[f64]) -> Result<SampleBox> {
    if b.len() != 6 {
        return Err(Error::parameter(
            format!("--box takes six numbers, got {}", b.len()),
            "pass --box XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX in mm",
        ));
    }
    let (min, max) = ([b[0], b[2], b[4]], [b[1], b[3], b[5]]);
    if (0..3).any(|k| !min[k].is_finite() || !max[k].is_finite() || min[k] >= max[k]) {
        return Err(Error::parameter(
            format!(
                "--box x {}..{}, y {}..{}, z {}..{} mm is not a box",
                b[0], b[1], b[2], b[3], b[4], b[5]
            ),
            "give each minimum below its maximum",
        ));
    }
    Ok(SampleBox { min, max })
}

pub fn parse_cylinder(c: &[f64]) -> Result<Cylinder> {
    let [x, y, radius, z_min, z_max] = c[..] else {
        return Err(Error::parameter(
            format!("--cylinder takes five numbers, got {}", c.len()),
            "pass --cylinder X,Y,RADIUS,ZMIN,ZMAX in mm",
        ));
    };
    if !(radius > 0.0 && z_max > z_min) {
        return Err(Error::parameter(
            format!(
                "--cylinder radius {radius} mm and z {z_min}..{z_max} mm do not make a cylinder"
            ),
            "give a positive radius and ZMIN < ZMAX",
        ));
    }
    Ok(Cylinder {
        centre: [x, y],
        radius,
        z_min,
        z_max,
    })
}

fn parse_threshold(text: &str) -> Result<Threshold> {
    if text == "auto" {
        return Ok(Threshold::Auto);
    }
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .map(Threshold::Value)
        .ok_or_else(|| {
            Error::parameter(
                format!("threshold '{text}' is neither 'auto' nor a number"),
                "use --threshold auto or --threshold 21500",
            )
        })
}

impl RemeshArgs {
    fn any(&self) -> bool {
        self.size.is_some()
            || self.min_size.is_some()
            || self.max_size.is_some()
            || self.grading.is_some()
    }

    /// The remeshing the flags ask for, from `options` as the job gives it:
    /// `--no-remesh`, `--edge-length` or the size flags, one at most.
    pub fn remesh(&self, options: &RemeshOptions) -> Result<RemeshOptions> {
        let (no_remesh, edge_length) = (self.no_remesh, self.edge_length);
        let asked = [no_remesh, edge_length.is_some(), self.any()];
        if asked.iter().filter(|&&a| a).count() > 1 {
            return Err(Error::parameter(
                "more than one of --no-remesh, --edge-length and the size flags \
                 (--size, --min-size, --max-size, --grading) is given",
                "give one: --no-remesh for voxel-scale surfaces, --edge-length for uniform \
                 remeshing, the size flags for graded",
            ));
        }
        let mode = if no_remesh {
            RemeshMode::Off
        } else if let Some(edge_length_mm) = edge_length {
            RemeshMode::Uniform { edge_length_mm }
        } else if self.any() {
            let mut sizing = match (self.size, &options.mode) {
                (Some(s), _) => SizingOptions::from_size(s),
                (None, RemeshMode::Graded(current)) => current.clone(),
                (None, _) => SizingOptions::default(),
            };
            if self.min_size.is_some() {
                sizing.min_size_mm = self.min_size;
            }
            if self.max_size.is_some() {
                sizing.max_size_mm = self.max_size;
            }
            if let Some(g) = self.grading {
                sizing.grading = g;
            }
            RemeshMode::Graded(sizing)
        } else {
            options.mode.clone()
        };
        Ok(RemeshOptions {
            mode,
            ..options.clone()
        })
    }
}

impl RawArgs {
    pub fn read_options(&self) -> Result<ReadOptions> {
        let raw = match (&self.dims, &self.dtype) {
            (None, None) => None,
            (Some(d), _) if d.len() != 3 => {
                return Err(Error::parameter(
                    format!("--dims takes three sizes, got {}", d.len()),
                    "pass --dims Z,Y,X, e.g. --dims 512,512,512",
                ))
            }
            (Some(_), Some(t)) if !["u8", "u16", "f32"].contains(&t.as_str()) => {
                return Err(Error::parameter(
                    format!("unsupported raw sample type --dtype {t}"),
                    "give --dtype u8, u16 or f32 (convert other types first)",
                ))
            }
            (Some(d), Some(t)) => Some(RawSpec {
                dims: [d[0], d[1], d[2]],
                dtype: t.clone(),
                endian: match self.endian.as_str() {
                    "little" => Endian::Little,
                    "big" => Endian::Big,
                    other => {
                        return Err(Error::parameter(
                            format!("unknown byte order '{other}'"),
                            "use --endian little or --endian big",
                        ))
                    }
                },
                header_bytes: self.header_bytes,
            }),
            _ => {
                return Err(Error::parameter(
                    "raw input needs both --dims and --dtype",
                    "pass --dims Z,Y,X --dtype u8|u16|f32",
                ))
            }
        };
        Ok(ReadOptions { raw })
    }
}

/// The formats of `--format`, by name.
pub fn mesh_formats(names: &[String]) -> Result<Vec<MeshFormat>> {
    names
        .iter()
        .map(|name| {
            MeshFormat::from_name(name.trim()).ok_or_else(|| {
                let known: Vec<&str> = MeshFormat::ALL.iter().map(|f| f.name()).collect();
                Error::parameter(
                    format!("--format: '{name}' is not a mesh format"),
                    format!("list some of {}, comma separated", known.join(", ")),
                )
            })
        })
        .collect()
}
