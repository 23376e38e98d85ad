//! The one error type of the library. Each variant is a class of failure (bad
//! parameters, bad input file, a stage without a result, a C++ backend failure, an
//! output that cannot be written, a bug); the command line and the C API map the
//! classes to exit and status codes.
//!
//! Messages name parameters by their job-file key in backticks (`` `imaging.voxel_size` ``
//! style, see `tomomesh config`); the command line shows its flag for the key instead.

use std::path::PathBuf;

/// Everything that can go wrong, with enough context to fix it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An input file is unreadable, malformed or inconsistent.
    #[error("{}: {problem}\n  fix: {fix}", path.display())]
    Input {
        path: PathBuf,
        problem: String,
        fix: String,
    },
    /// Parameters that cannot work together, or a missing required value.
    #[error("{problem}\n  fix: {fix}")]
    Parameter { problem: String, fix: String },
    /// A processing stage could not produce a meaningful result from its input.
    #[error("{stage}: {problem}\n  fix: {fix}")]
    Stage {
        stage: &'static str,
        problem: String,
        fix: String,
    },
    /// TetGen or CGAL failed; `reason` is what the C++ side said (or how its child
    /// process died), `details` what it printed or a diagnosis.
    #[error("{backend} failed: {reason}{}\n  fix: {fix}", if details.is_empty() { String::new() } else { format!("\n  details: {details}") })]
    Backend {
        backend: &'static str,
        reason: String,
        details: String,
        fix: String,
    },
    /// Writing an output file failed.
    #[error("cannot write {}: {source}", path.display())]
    Output {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The caller cancelled the job (through the C API's progress callback).
    #[error("cancelled by the caller after {after}")]
    Cancelled { after: String },
    /// A broken invariant inside tomomesh: a bug, never the user's input.
    #[error("internal error: {problem}\n  this is a bug in tomomesh; please report it to the tomomesh developers with the command, its parameters and, if you can, the input")]
    Internal { problem: String },
}

impl Error {
    pub fn input(
        path: impl Into<PathBuf>,
        problem: impl Into<String>,
        fix: impl Into<String>,
    ) -> Self {
        Error::Input {
            path: path.into(),
            problem: problem.into(),
            fix: fix.into(),
        }
    }

    pub fn parameter(problem: impl Into<String>, fix: impl Into<String>) -> Self {
        Error::Parameter {
            problem: problem.into(),
            fix: fix.into(),
        }
    }

    pub fn stage(stage: &'static str, problem: impl Into<String>, fix: impl Into<String>) -> Self {
        Error::Stage {
            stage,
            problem: problem.into(),
            fix: fix.into(),
        }
    }

    pub fn output(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Output {
            path: path.into(),
            source,
        }
    }

    /// A parameter error unless `ok`: the option `key` (its job-file key) has
    /// `value`, which is not `expected`.
    pub fn check_option(
        ok: bool,
        key: &str,
        value: impl std::fmt::Debug,
        expected: &str,
        fix: &str,
    ) -> Result<()> {
        if ok {
            Ok(())
        } else {
            Err(Error::parameter(
                format!("`{key}` {value:?} is not {expected}"),
                fix.to_string(),
            ))
        }
    }

    pub fn internal(problem: impl Into<String>) -> Self {
        Error::Internal {
            problem: problem.into(),
        }
    }
}

/// The exit code of the command line and the status of the C API for each class of
/// failure, as the README documents them (0 is success; 1 is left to the shell).
pub mod code {
    pub const PARAMETER: i32 = 2;
    pub const INPUT: i32 = 3;
    pub const STAGE: i32 = 4;
    pub const BACKEND: i32 = 5;
    pub const OUTPUT: i32 = 6;
    pub const CANCELLED: i32 = 7;
    pub const INTERNAL: i32 = 70;
}

impl Error {
    /// The exit code / C API status of this class of failure (see [`code`]).
    pub fn code(&self) -> i32 {
        match self {
            Error::Parameter { .. } => code::PARAMETER,
            Error::Input { .. } => code::INPUT,
            Error::Stage { .. } => code::STAGE,
            Error::Backend { .. } => code::BACKEND,
            Error::Output { .. } => code::OUTPUT,
            Error::Cancelled { .. } => code::CANCELLED,
            Error::Internal { .. } => code::INTERNAL,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
