//! One error type for everything the compiler reads or writes. Every variant
//! names where the problem is (file, element, attribute, line, field).

use std::path::PathBuf;

/// A compiler error; its `Display` is the message shown to users.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The OS error is part of the message (not a `source`), so printing the
    /// error chain does not repeat it.
    #[error("{}: {error}", path.display())]
    Io { path: PathBuf, error: std::io::Error },

    /// Malformed XML or MJCF. `line` is 1-based, 0 when unknown.
    #[error("{file}:{line}: <{element}>{}: {message}", attribute.as_ref().map(|a| format!(" attribute '{a}'")).unwrap_or_default())]
    Mjcf { file: String, line: u32, element: String, attribute: Option<String>, message: String },

    /// A blueprint, task or catalogue data file with a bad field.
    #[error("{file}: field '{field}': {message}")]
    Data { file: String, field: String, message: String },

    /// An environment name that is not in the catalogue.
    #[error("unknown environment '{name}'{}", if suggestions.is_empty() { String::new() } else { format!("; did you mean: {}?", suggestions.join(", ")) })]
    UnknownEnv { name: String, suggestions: Vec<String> },

    /// A division name that is not in the catalogue.
    #[error("unknown division '{name}'; known divisions: {}", known.join(", "))]
    UnknownDivision { name: String, known: Vec<String> },

    /// A scene that cannot be emitted or compiled as asked.
    #[error("{context}: {message}")]
    Invalid { context: String, message: String },
}

/// Result with the compiler's error.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An `Invalid` error.
    pub fn invalid(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid { context: context.into(), message: message.into() }
    }

    /// A `Data` error.
    pub fn data(file: impl Into<String>, field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Data { file: file.into(), field: field.into(), message: message.into() }
    }

    /// An `Io` error for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), error: source }
    }
}
