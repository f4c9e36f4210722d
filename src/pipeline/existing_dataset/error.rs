//! The one error of the workflows over an existing BOP dataset (`label`, `render-gt`, `eval`): the file, folder or
//! scene it concerns and what is wrong with it.

use std::path::{Path, PathBuf};

/// A failure of `label`, `render-gt` or `eval`, naming the file or scene it concerns.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file or folder of the dataset that cannot be used: `path: what is wrong with it`.
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
    #[error(transparent)]
    Dataset(#[from] crate::dataset::bop::BopError),
    #[error(transparent)]
    Object(#[from] crate::objects::ObjectError),
    #[error(transparent)]
    Gpu(#[from] crate::render::gpu::GpuError),
    /// A results file of `eval`, naming the line.
    #[error(transparent)]
    Results(#[from] crate::eval::results_csv::ResultsError),
}

/// `path: msg`.
pub(crate) fn err(path: &Path, msg: impl std::fmt::Display) -> DatasetError {
    DatasetError::File {
        path: path.to_path_buf(),
        message: msg.to_string(),
    }
}
