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

    pub fn internal(problem: impl Into<String>) -> Self {
        Error::Internal {
            problem: problem.into(),
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
