//! The one error of a file operation: what was being done, to which path, and the OS error
//! (`creating out/models: Permission denied (os error 13)`). Every layer's error enum wraps it instead of
//! repeating the `{action, path, io::Error}` triple.

use std::path::{Path, PathBuf};

/// A file operation that failed: `action` is a present participle (`reading`, `renaming`), `path` the file
/// or folder it was done to.
///
/// The OS error is part of the message, not a [`std::error::Error::source`], so a chain printer (the CLI's
/// `error: ...` line, the service's log) shows it once.
#[derive(Debug)]
pub struct IoAt {
    pub action: &'static str,
    pub path: PathBuf,
    pub source: std::io::Error,
}

impl IoAt {
    pub fn new(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> IoAt {
        IoAt {
            action,
            path: path.into(),
            source,
        }
    }
}

impl std::fmt::Display for IoAt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}: {}",
            self.action,
            self.path.display(),
            self.source
        )
    }
}

impl std::error::Error for IoAt {}

/// Names the action and the path of an I/O result's error: `fs::read(p).io_at("reading", p)?`, converted
/// into the caller's error by its `From<IoAt>`.
pub trait IoResultAt<T> {
    fn io_at(self, action: &'static str, path: &Path) -> Result<T, IoAt>;
}

impl<T> IoResultAt<T> for std::io::Result<T> {
    fn io_at(self, action: &'static str, path: &Path) -> Result<T, IoAt> {
        self.map_err(|source| IoAt::new(action, path, source))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_the_action_and_the_path_with_the_os_error_once() {
        let p = Path::new("/nonexistent/vapo/file.json");
        let e = std::fs::read(p).io_at("reading", p).unwrap_err();
        let text = e.to_string();
        assert!(
            text.starts_with("reading /nonexistent/vapo/file.json: "),
            "{text}"
        );
        assert!(text.contains("No such file"), "{text}");
        assert_eq!(e.source.kind(), std::io::ErrorKind::NotFound);
        assert!(std::error::Error::source(&e).is_none());
    }
}
