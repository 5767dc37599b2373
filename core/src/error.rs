//! Typed errors of the core library.
//!
//! Every error that concerns a file names the file. Callers (the CLI, the
//! Python bindings, the MeshLab plugin) turn them into their own error types;
//! nothing in the core panics on user input.

use std::path::PathBuf;

/// Result alias used throughout `plantscan-core`.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What is wrong with a file's contents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FormatProblem {
    /// The file does not start like a file of the expected format.
    NotThisFormat,
    /// The header could not be parsed.
    BadHeader,
    /// The body ended before the header said it would.
    Truncated,
    /// The body does not agree with the header (extra data, wrong counts).
    HeaderBodyMismatch,
    /// A required property (e.g. `x`, `y`, `z`) is missing.
    MissingProperty,
    /// An element or list count is larger than the file could possibly hold,
    /// or larger than the configured limit.
    TooLarge,
    /// A value could not be parsed or is out of range.
    BadValue,
    /// Coordinates that are NaN or infinite, with the policy set to refuse.
    NonFinite,
    /// Something the reader does not support (documented per format).
    Unsupported,
}

impl std::fmt::Display for FormatProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            FormatProblem::NotThisFormat => "not a file of this format",
            FormatProblem::BadHeader => "malformed header",
            FormatProblem::Truncated => "truncated",
            FormatProblem::HeaderBodyMismatch => "body does not match header",
            FormatProblem::MissingProperty => "missing property",
            FormatProblem::TooLarge => "size out of bounds",
            FormatProblem::BadValue => "bad value",
            FormatProblem::NonFinite => "non-finite coordinates",
            FormatProblem::Unsupported => "unsupported",
        };
        f.write_str(s)
    }
}

/// Errors of `plantscan-core`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system I/O error on a file.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },

    /// A file whose contents are malformed or unsupported.
    #[error("{path}: {problem}: {detail}")]
    Format {
        /// The file concerned.
        path: PathBuf,
        /// The kind of problem.
        problem: FormatProblem,
        /// Human-readable detail (what was expected, what was found, where).
        detail: String,
    },

    /// A file format that cannot be told from the file name or contents.
    #[error("{path}: unknown point-cloud format (expected .ply, .pcd, .xyz, .txt, .csv, .pts)")]
    UnknownFormat {
        /// The file concerned.
        path: PathBuf,
    },

    /// A write that would replace one of the inputs; plantscan never
    /// overwrites its inputs.
    #[error("{path}: refusing to overwrite an input file; choose another output path")]
    WouldOverwriteInput {
        /// The output path that names an input.
        path: PathBuf,
    },

    /// An options struct with an invalid value.
    #[error("invalid option `{name}`: {message}")]
    InvalidOption {
        /// Option name as the user spells it.
        name: &'static str,
        /// What is wrong and what is accepted.
        message: String,
    },

    /// Input data that an algorithm cannot work on (empty cloud, too few
    /// points, degenerate geometry, mismatched array lengths).
    #[error("{0}")]
    InvalidInput(String),
}

impl Error {
    /// Shorthand for [`Error::Format`].
    pub fn format(
        path: impl Into<PathBuf>,
        problem: FormatProblem,
        detail: impl Into<String>,
    ) -> Self {
        Error::Format {
            path: path.into(),
            problem,
            detail: detail.into(),
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Shorthand for [`Error::InvalidOption`].
    pub fn option(name: &'static str, message: impl Into<String>) -> Self {
        Error::InvalidOption {
            name,
            message: message.into(),
        }
    }
}
