//! Bounds on what a reader of untrusted bytes may build, and whether references inside a file (an OBJ's
//! `mtllib`, a PLY's `TextureFile`, a glTF's buffers and images) are confined to the file's own folder.
//!
//! The policy is a property of the process: `serve` confines references and may lower the limits by
//! flags; the CLI follows references wherever the user points it, under the same limits. `main` sets it
//! once at start ([`set_process_policy`]); the readers take a [`ReadPolicy`] argument, and the plain entry
//! points ([`crate::objects::source::load_mesh_file`], [`crate::util::image_file::read_rgba`]) use
//! [`ReadPolicy::current`]. Tests pass their own policy and never touch the process one.

use std::sync::OnceLock;

/// Size limits of the readers (each has a `serve`/CLI flag; the defaults are in [`ReadLimits::DEFAULT`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Largest width or height of a decoded image (texture, background, environment map).
    pub max_image_side: u32,
    /// Largest width x height of a decoded image.
    pub max_image_pixels: u64,
    /// Most vertices one mesh file may declare.
    pub max_vertices: u64,
    /// Most faces one mesh file may declare.
    pub max_faces: u64,
}

impl ReadLimits {
    /// 16384 per side, 2^28 pixels, 50 million vertices, 100 million faces.
    pub const DEFAULT: ReadLimits = ReadLimits {
        max_image_side: 16384,
        max_image_pixels: 1 << 28,
        max_vertices: 50_000_000,
        max_faces: 100_000_000,
    };

    /// Checks image dimensions read from a header; the message names both limits' flags.
    pub fn check_image(&self, width: u64, height: u64) -> Result<(), LimitError> {
        if width == 0 || height == 0 {
            return Err(LimitError::EmptyImage { width, height });
        }
        if width > self.max_image_side as u64 || height > self.max_image_side as u64 {
            return Err(LimitError::ImageSide {
                width,
                height,
                limit: self.max_image_side,
            });
        }
        if width * height > self.max_image_pixels {
            return Err(LimitError::ImagePixels {
                width,
                height,
                limit: self.max_image_pixels,
            });
        }
        Ok(())
    }
}

impl ReadLimits {
    /// Checks a mesh's vertex and face counts (declared or read so far); the message names the flag.
    pub fn check_mesh(&self, vertices: u64, faces: u64) -> Result<(), LimitError> {
        if vertices > self.max_vertices {
            return Err(LimitError::Vertices {
                count: vertices,
                limit: self.max_vertices,
            });
        }
        if faces > self.max_faces {
            return Err(LimitError::Faces {
                count: faces,
                limit: self.max_faces,
            });
        }
        Ok(())
    }
}

/// A size that a header declares (or a reader has counted) beyond [`ReadLimits`]; the message names
/// the flag that raises the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    /// An image with no pixels.
    #[error("the image is {width}x{height} pixels (empty)")]
    EmptyImage { width: u64, height: u64 },
    /// A side longer than `max_image_side`.
    #[error("the image is {width}x{height} pixels, more than {limit} per side (--max-image-side)")]
    ImageSide { width: u64, height: u64, limit: u32 },
    /// More than `max_image_pixels` pixels (each side within its limit, so the product fits).
    #[error(
        "the image is {width}x{height} = {} pixels, more than {limit} (--max-image-pixels)",
        width * height
    )]
    ImagePixels { width: u64, height: u64, limit: u64 },
    /// More vertices than `max_vertices`.
    #[error("{count} vertices, more than this reader's limit of {limit} (--max-vertices)")]
    Vertices { count: u64, limit: u64 },
    /// More faces than `max_faces`.
    #[error("{count} faces, more than this reader's limit of {limit} (--max-faces)")]
    Faces { count: u64, limit: u64 },
}

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits::DEFAULT
    }
}

/// How untrusted files are read: the limits, and whether a file's references must stay in its folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReadPolicy {
    pub limits: ReadLimits,
    /// True in `serve`: every file a mesh refers to must resolve, after symlinks, to a regular file inside
    /// the mesh's own folder; absolute paths and `..` are refused before anything is opened.
    pub confine_references: bool,
}

static PROCESS_POLICY: OnceLock<ReadPolicy> = OnceLock::new();

impl ReadPolicy {
    /// The CLI's policy: default limits, references followed anywhere.
    pub const CLI: ReadPolicy = ReadPolicy {
        limits: ReadLimits::DEFAULT,
        confine_references: false,
    };

    /// The policy of this process ([`ReadPolicy::CLI`] until [`set_process_policy`] is called).
    pub fn current() -> ReadPolicy {
        PROCESS_POLICY.get().copied().unwrap_or(ReadPolicy::CLI)
    }
}

/// Sets the process's policy once, at start; returns false (and changes nothing) when it was already set.
pub fn set_process_policy(policy: ReadPolicy) -> bool {
    PROCESS_POLICY.set(policy).is_ok()
}
