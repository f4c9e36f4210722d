//! The error of the commands: what failed and on which file or flag. OS errors are part of the message (not a
//! `source`), so a chain printer shows them once.

use crate::assets::fetch::FetchError;
use crate::commands::recon_report::ReconReportError;
use crate::dataset::bop::BopError;
use crate::objects::ObjectError;
use crate::pipeline::existing_dataset::DatasetError;
use crate::pipeline::plan::PlanError;
use crate::pipeline::spec::SpecError;
use crate::pipeline::PipelineError;
use crate::service::ServiceError;
use crate::util::io_at::IoAt;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// A file operation failed: `creating out/models: Permission denied (os error 13)`.
    #[error(transparent)]
    Io(#[from] IoAt),
    /// A flag (or a combination of flags) that cannot be used.
    #[error("{flag} {message}")]
    Argument { flag: &'static str, message: String },
    /// Unusable input; the message names the file and what is wrong in it.
    #[error("{0}")]
    Invalid(String),
    /// An operating-system resource that is not a file (a thread, a runtime, a signal handler).
    #[error("{action}: {error}")]
    System {
        action: &'static str,
        error: std::io::Error,
    },
    /// `serve` could not listen on its address.
    #[error("binding {addr}: {error}")]
    Bind {
        addr: std::net::SocketAddr,
        error: std::io::Error,
    },
    /// `check-input`: the reader refused the file (exit status 3).
    #[error("{0}")]
    Refused(crate::commands::check_input::Refusal),
    /// `label --keep-going`: this many scenes failed (each was reported).
    #[error("{0} scene(s) failed")]
    ScenesFailed(usize),
    /// A render job, its spec, its plan or one of its objects (meshes, model info, cards).
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A BOP dataset file that cannot be read.
    #[error(transparent)]
    Bop(#[from] BopError),
    /// `label` or `render-gt` over an existing dataset.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    ReconReport(#[from] ReconReportError),
    #[error(transparent)]
    Service(#[from] ServiceError),
    #[error(transparent)]
    Fetch(#[from] FetchError),
}

impl CommandError {
    pub fn invalid(message: impl std::fmt::Display) -> Self {
        CommandError::Invalid(message.to_string())
    }

    pub fn argument(flag: &'static str, message: impl std::fmt::Display) -> Self {
        CommandError::Argument {
            flag,
            message: message.to_string(),
        }
    }

    /// The process exit status: 3 when `check-input` refused a file, else 1.
    pub fn exit_code(&self) -> i32 {
        match self {
            CommandError::Refused(_) => 3,
            _ => 1,
        }
    }

    /// The line printed on stderr: `error: ...` (each source appended once), or `refused: ...`.
    pub fn report(&self) -> String {
        if let CommandError::Refused(m) = self {
            return format!("refused: {m}");
        }
        let mut text = format!("error: {self}");
        let mut source = std::error::Error::source(self);
        while let Some(s) = source {
            let m = s.to_string();
            if !text.contains(&m) {
                text.push_str(": ");
                text.push_str(&m);
            }
            source = s.source();
        }
        text
    }
}

/// The spec, plan and object errors are the pipeline's: one variant, one message.
macro_rules! via_pipeline {
    ($($t:ty),*) => {$(
        impl From<$t> for CommandError {
            fn from(e: $t) -> Self {
                CommandError::Pipeline(PipelineError::from(e))
            }
        }
    )*};
}
via_pipeline!(SpecError, PlanError, ObjectError);

pub type Result<T> = std::result::Result<T, CommandError>;

/// Names the operation and the path of an I/O result's error.
pub trait IoContext<T> {
    fn at(self, action: &'static str, path: &Path) -> Result<T>;
}

impl<T> IoContext<T> for std::io::Result<T> {
    fn at(self, action: &'static str, path: &Path) -> Result<T> {
        self.map_err(|source| CommandError::Io(IoAt::new(action, path, source)))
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
