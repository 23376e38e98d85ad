//! The one error type of the library, and the CLI exit code of each kind.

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
    /// TetGen or CGAL failed; `reason` is what the C++ side said.
    #[error("{backend} failed: {reason}{}", if details.is_empty() { String::new() } else { format!("\n  details: {details}") })]
    Backend {
        backend: &'static str,
        reason: String,
        details: String,
    },
    /// Writing an output file failed.
    #[error("cannot write {}: {source}", path.display())]
    Output {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// The CLI exit code for this error (documented in the README).
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Parameter { .. } => 2,
            Error::Input { .. } => 3,
            Error::Stage { .. } => 4,
            Error::Backend { .. } => 5,
            Error::Output { .. } => 6,
        }
    }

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
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
