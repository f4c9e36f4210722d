//! The error of a render job and of the visibility report: what failed, naming the spec field, the
//! object, the file or the shard.

use crate::objects::ObjectError;
use crate::pipeline::frame_gt::FrameGtError;
use crate::pipeline::plan::PlanError;
use crate::pipeline::spec::SpecError;
use crate::render::gpu::GpuError;
use crate::util::io_at::IoAt;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The spec does not validate.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// A shard selection that does not fit the plan.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// A mesh, model info or card that cannot be used (the error names the file); `at` is the spec path
    /// of the object when one is known (`objects[2].mesh: ...`).
    #[error("{}{error}", at.as_deref().map(|a| format!("{a}: ")).unwrap_or_default())]
    Object {
        at: Option<String>,
        error: ObjectError,
    },
    /// A spec field whose input cannot be used: `objects[0].ids[1]: no obj_000007.ply in models`.
    #[error("{field}: {message}")]
    Input { field: String, message: String },
    /// A file operation failed (a shard's files among them).
    #[error(transparent)]
    Io(#[from] IoAt),
    /// The output folder holds something this job must not overwrite.
    #[error("{}: {reason}; render into a new folder (or remove it)", path.display())]
    OutputFolder { path: PathBuf, reason: &'static str },
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// A rendered frame that the label stage cannot use (sizes that do not agree).
    #[error(transparent)]
    Frame(#[from] FrameGtError),
    /// An image the job reads (the error names the file).
    #[error(transparent)]
    Image(#[from] crate::util::image_file::ImageFileError),
    /// Shard `shard` could not be cleared for rendering.
    #[error("clearing shard {shard} in {}: {error}", out.display())]
    ClearShard {
        shard: u64,
        out: PathBuf,
        error: std::io::Error,
    },
    /// An option of the visibility report out of its range: `--views must be in 1..=100000, got 0`.
    #[error("{option} {message}")]
    ReportOption {
        option: &'static str,
        message: String,
    },
    /// Encoding an image failed.
    #[error("{format} encoding failed: {message}")]
    Encode {
        format: &'static str,
        message: String,
    },
    /// A test hook's environment variable has a value it cannot use.
    #[error("{name}: '{value}' is not a non-negative integer")]
    Environment { name: &'static str, value: String },
    /// An object store that cannot be reached or used (the error names the URL or object).
    #[error(transparent)]
    Store(#[from] crate::dataset::store_output::StoreError),
    /// An object of a store's output that this job must not replace.
    #[error("{object}: {reason}; write to another prefix (or remove it)")]
    StoreDiffers {
        object: String,
        reason: &'static str,
    },
    /// The run was cancelled from outside ([`crate::pipeline::RunOptions::cancel`]).
    #[error("cancelled")]
    Cancelled,
}

impl PipelineError {
    /// An input problem of spec field `field`.
    pub fn input(field: impl Into<String>, message: impl std::fmt::Display) -> Self {
        PipelineError::Input {
            field: field.into(),
            message: message.to_string(),
        }
    }

    pub fn io(action: &'static str, path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        PipelineError::Io(IoAt::new(action, path, error))
    }
}

impl From<ObjectError> for PipelineError {
    fn from(error: ObjectError) -> Self {
        PipelineError::Object { at: None, error }
    }
}

pub type Result<T> = std::result::Result<T, PipelineError>;
