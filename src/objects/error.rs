//! Errors of the `objects` layer: each names the file and the element (line, vertex, face, JSON path).

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ObjectError {
    /// The OS error is part of the message (not a `source`), so it is printed once.
    #[error("{path}: cannot read: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Malformed content at a location inside the file (`line 12`, `vertex 40`, `face 7`, `header`, ...).
    #[error("{path}: {location}: {message}")]
    Malformed {
        path: PathBuf,
        location: String,
        message: String,
    },
    /// The file is well formed but cannot be used (empty mesh, unsupported format, ...).
    #[error("{path}: {message}")]
    Unusable { path: PathBuf, message: String },
    /// A parameter outside its allowed range (`--n`, `--k`, ...).
    #[error("{name}: {message}")]
    Parameter { name: String, message: String },
}

impl ObjectError {
    pub fn malformed(
        path: impl Into<PathBuf>,
        location: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ObjectError::Malformed {
            path: path.into(),
            location: location.into(),
            message: message.into(),
        }
    }

    pub fn unusable(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        ObjectError::Unusable {
            path: path.into(),
            message: message.into(),
        }
    }

    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        ObjectError::Io {
            path: path.into(),
            error,
        }
    }

    pub fn parameter(name: impl Into<String>, message: impl Into<String>) -> Self {
        ObjectError::Parameter {
            name: name.into(),
            message: message.into(),
        }
    }
}

pub type Result<T> = std::result::Result<T, ObjectError>;
