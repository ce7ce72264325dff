//! Error types at each boundary: scene input, model setup and stepping, output I/O.
//!
//! Every error renders as one line that names the field (or file) and the problem, because the
//! binary prints exactly that line and exits with status 2 for bad input.

use thiserror::Error;

/// A scene value that is present but wrong: which field, and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field}: {problem}")]
pub struct InvalidField {
    /// Dotted path of the offending field, e.g. `silo.orifice.width` or `model[0].b`.
    pub field: String,
    /// What is wrong, with the values involved and their units.
    pub problem: String,
}

impl InvalidField {
    /// An error for `field` with the explanation `problem`.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// Anything that stops siloflow from doing what it was asked.
#[derive(Debug, Error)]
pub enum Error {
    /// A scene file that does not parse (syntax, unknown key, wrong type).
    #[error("{file}:{line}:{column}: {message}")]
    SceneSyntax {
        /// The scene file as given on the command line.
        file: String,
        /// 1-based line of the problem.
        line: usize,
        /// 1-based column of the problem.
        column: usize,
        /// The parser's description of the problem.
        message: String,
    },
    /// A scene that parses but describes something siloflow cannot run.
    #[error("{file}: {source}")]
    SceneInvalid {
        /// The scene file as given on the command line.
        file: String,
        /// The field and problem.
        source: InvalidField,
    },
    /// A value rejected outside a scene file (a command-line option, a library call).
    #[error("{0}")]
    Invalid(#[from] InvalidField),
    /// A model that could not be set up or stepped.
    #[error("model {model}: {message}")]
    Model {
        /// The model's name in the scene.
        model: String,
        /// What went wrong.
        message: String,
    },
    /// Reading or writing files.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory involved.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl Error {
    /// Whether the error is the user's input (exit status 2) rather than a failure of the run.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Error::SceneSyntax { .. } | Error::SceneInvalid { .. } | Error::Invalid(_)
        )
    }

    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().display().to_string(),
            source,
        }
    }
}

/// Result type of the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
