//! The error of the tool commands (`demo`, `fixture`, `preview`, `report visibility`, `bench`): one
//! message that says what failed and on which file or flag. OS errors are part of the message (not a
//! `source`), so a chain printer shows them once.

use crate::dataset::bop::BopError;
use crate::objects::ObjectError;
use crate::pipeline::RenderJobError;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    /// A file operation failed: `creating out/models: Permission denied (os error 13)`.
    #[error("{action} {}: {error}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        error: std::io::Error,
    },
    /// Bad arguments or unusable input; the message names the flag or the file.
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Objects(#[from] ObjectError),
    #[error(transparent)]
    Render(#[from] RenderJobError),
    #[error(transparent)]
    Dataset(#[from] BopError),
}

impl ToolError {
    pub fn invalid(message: impl std::fmt::Display) -> Self {
        ToolError::Invalid(message.to_string())
    }
}

pub type Result<T> = std::result::Result<T, ToolError>;

/// Names the operation and the path of an I/O result's error.
pub trait IoContext<T> {
    fn at(self, action: &'static str, path: &Path) -> Result<T>;
}

impl<T> IoContext<T> for std::io::Result<T> {
    fn at(self, action: &'static str, path: &Path) -> Result<T> {
        self.map_err(|error| ToolError::Io {
            action,
            path: path.to_path_buf(),
            error,
        })
    }
}

/// Writes `bytes` to `path` atomically ([`crate::util::atomic::write_atomic`]), naming the file in an
/// error.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::util::atomic::write_atomic(path, bytes).at("writing", path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn io_errors_name_the_action_and_the_path_once() {
        let e = std::fs::read("/nonexistent/vapo/file.json")
            .at("reading", Path::new("/nonexistent/vapo/file.json"))
            .unwrap_err();
        let text = e.to_string();
        assert!(
            text.starts_with("reading /nonexistent/vapo/file.json: "),
            "{text}"
        );
        assert!(std::error::Error::source(&e).is_none());
    }
}
