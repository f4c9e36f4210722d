//! The one checked entry point from a spec to a [`ValidSpec`]: validation, the caller's limits, path
//! confinement (with the reconstruction sets' files recorded), the upload lookup, and the camera
//! resolved once. The CLI checks under [`SpecRules::cli`] (paths resolve against the spec's folder and
//! are followed wherever they point); the service under its roots and limits, and again, without
//! re-validating, before each run ([`ValidSpec::confine_again`]).

use super::files::{confine, recon_files, ReconFiles};
use super::ValidSpec;
use crate::pipeline::spec::render::{Appearance, Denoise};
use crate::pipeline::spec::{CameraSpec, JobSpec, ObjectEntry, SpecError};
use std::path::{Path, PathBuf};

/// Whether an uploaded object exists (the service's store answers).
pub type HasUpload<'a> = &'a dyn Fn(&str) -> Result<bool, Box<dyn std::error::Error + Send + Sync>>;

/// What a spec is checked against.
#[derive(Clone, Copy)]
pub struct SpecRules<'a> {
    /// Relative paths resolve against it.
    pub base: &'a Path,
    /// The only folders (canonical) a path may resolve into; `None`: no confinement (the CLI), and
    /// `Some(&[])` refuses every path (a server without `--models-root`).
    pub roots: Option<&'a [PathBuf]>,
    /// Most images a job may ask for.
    pub max_images: u64,
    /// Largest image (width x height) a job may ask for.
    pub max_pixels: u64,
    /// Most path-traced work per image (`render.samples` x width x height) a job may ask for.
    pub max_path_work: u64,
    /// Looks up uploaded objects; `None` outside the service (the run refuses them).
    pub has_upload: Option<HasUpload<'a>>,
}

impl<'a> SpecRules<'a> {
    /// The CLI's rules: paths relative to `base`, no confinement, no limits beyond the spec's own.
    pub fn cli(base: &'a Path) -> SpecRules<'a> {
        SpecRules {
            base,
            roots: None,
            max_images: u64::MAX,
            max_pixels: u64::MAX,
            max_path_work: u64::MAX,
            has_upload: None,
        }
    }

    /// Confines one path (`field` names it in errors) as a spec's are; returns where it resolves, or
    /// `None` when these rules do not confine.
    pub fn confine(&self, field: &str, p: &Path) -> Result<Option<PathBuf>, CheckError> {
        confine(field, p, self)
    }
}

/// Why a spec did not pass the check; the service answers each kind with its own status.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// Out of the spec's own bounds, or a path that does not exist.
    #[error(transparent)]
    Invalid(#[from] SpecError),
    /// Over one of the caller's limits ([`SpecRules::max_images`], [`SpecRules::max_pixels`],
    /// [`SpecRules::max_path_work`]).
    #[error(transparent)]
    OverLimit(SpecError),
    /// A path outside the roots.
    #[error(transparent)]
    Forbidden(SpecError),
    /// An uploaded object the spec names does not exist.
    #[error(transparent)]
    NotFound(SpecError),
    /// The upload lookup itself failed.
    #[error(transparent)]
    Uploads(Box<dyn std::error::Error + Send + Sync>),
}

impl CheckError {
    /// The spec error (the CLI has one kind of error); a failed upload lookup names the spec.
    pub fn into_spec_error(self) -> SpecError {
        match self {
            CheckError::Invalid(e)
            | CheckError::OverLimit(e)
            | CheckError::Forbidden(e)
            | CheckError::NotFound(e) => e,
            CheckError::Uploads(e) => SpecError {
                path: "(spec)".into(),
                message: e.to_string(),
            },
        }
    }
}

fn over_limit(path: &str, message: String) -> CheckError {
    CheckError::OverLimit(SpecError {
        path: path.into(),
        message,
    })
}

impl ValidSpec {
    /// The checked entry point: validates `spec`, applies the limits of `rules`, confines its paths
    /// (recording each reconstruction set's files) and checks its uploads before any other file is
    /// read, then resolves the camera once.
    pub fn check(spec: JobSpec, rules: &SpecRules) -> Result<ValidSpec, CheckError> {
        spec.validate()?;
        ValidSpec::check_validated(spec, rules)
    }

    /// [`ValidSpec::check`] under the CLI's rules (paths relative to `base`).
    pub fn new(spec: JobSpec, base: &Path) -> Result<ValidSpec, SpecError> {
        ValidSpec::check(spec, &SpecRules::cli(base)).map_err(CheckError::into_spec_error)
    }

    /// A spec file under the CLI's rules: relative paths resolve against its folder, and errors of its
    /// text name the file (as [`JobSpec::read`]).
    pub fn read(path: &Path) -> Result<ValidSpec, SpecError> {
        let spec = JobSpec::read(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        ValidSpec::check_validated(spec, &SpecRules::cli(base)).map_err(CheckError::into_spec_error)
    }

    /// The checks after [`JobSpec::validate`].
    fn check_validated(spec: JobSpec, rules: &SpecRules) -> Result<ValidSpec, CheckError> {
        if spec.counts.images > rules.max_images {
            return Err(over_limit(
                "counts.images",
                format!(
                    "this server takes at most {} images per job, got {}",
                    rules.max_images, spec.counts.images
                ),
            ));
        }
        let recon = confine_paths(&spec, rules, false)?;
        let camera = spec.resolve_camera(rules.base)?;
        let pixels = camera.width as u64 * camera.height as u64;
        if pixels > rules.max_pixels {
            return Err(over_limit(
                "camera",
                format!(
                    "images of {}x{} exceed this server's {} pixels",
                    camera.width, camera.height, rules.max_pixels
                ),
            ));
        }
        if let Some(r) = spec
            .render
            .as_ref()
            .filter(|r| r.appearance == Appearance::Path)
        {
            if r.denoise == Denoise::Oidn {
                if let Err(e) = crate::render::oidn::library() {
                    return Err(CheckError::Invalid(SpecError {
                        path: "render.denoise".into(),
                        message: format!(
                            "\"oidn\": Open Image Denoise cannot be loaded: {e}; or use \"atrous\""
                        ),
                    }));
                }
            }
            let work = r.samples as u64 * pixels;
            if work > rules.max_path_work {
                return Err(over_limit(
                    "render.samples",
                    format!(
                        "{} samples x {}x{} pixels is {work} paths per image; this server takes at most {}",
                        r.samples, camera.width, camera.height, rules.max_path_work
                    ),
                ));
            }
        }
        Ok(ValidSpec::checked(spec, camera, recon))
    }

    /// Before a run: every path the run reads is confined again under `rules` (links may have changed
    /// since the check), and each reconstruction set's files must be those recorded. Nothing is
    /// validated again; the camera file is not read again (its camera is stored).
    pub fn confine_again(&self, rules: &SpecRules) -> Result<(), CheckError> {
        let now = confine_paths(&self.spec, rules, true)?;
        for recorded in &self.recon {
            if let Some(fresh) = now.iter().find(|f| f.field == recorded.field) {
                recorded.compare(fresh).map_err(|changed| {
                    CheckError::Invalid(SpecError {
                        path: recorded.field.clone(),
                        message: changed.0,
                    })
                })?;
            }
        }
        Ok(())
    }
}

/// Confines every path of `spec` under `rules` and checks its uploads, in the spec's order; returns
/// the reconstruction sets' files. `at_run`: only what a run reads (no camera file, no upload lookup).
fn confine_paths(
    spec: &JobSpec,
    rules: &SpecRules,
    at_run: bool,
) -> Result<Vec<ReconFiles>, CheckError> {
    let mut recon = Vec::new();
    for (list, name) in [
        (&spec.objects, "objects"),
        (&spec.distractors, "distractors"),
    ] {
        for (i, o) in list.iter().enumerate() {
            match o {
                ObjectEntry::Builtin { .. } => {}
                ObjectEntry::Models { models, .. } => {
                    confine(&format!("{name}[{i}].models"), models, rules)?;
                }
                ObjectEntry::Mesh { mesh, .. } => {
                    confine(&format!("{name}[{i}].mesh"), mesh, rules)?;
                }
                ObjectEntry::Recon { recon: set, .. } => {
                    recon.extend(recon_files(&format!("{name}[{i}].recon"), set, rules)?);
                }
                ObjectEntry::Uploaded { object, .. } => match rules.has_upload {
                    Some(has) if !at_run => {
                        check_upload(has, &format!("{name}[{i}].object"), object)?
                    }
                    _ => {}
                },
            }
        }
    }
    if let CameraSpec::File { file } = &spec.camera {
        if !at_run {
            confine("camera.file", file, rules)?;
        }
    }
    if let Some(p) = &spec.lights.environment_map {
        if !crate::pipeline::environment_maps::is_bundled(p) {
            confine("lights.environment_map", p, rules)?;
        }
    }
    if let Some(p) = &spec.background.images {
        confine("background.images", p, rules)?;
    }
    if let Some(p) = &spec.materials.textures {
        confine("materials.textures", p, rules)?;
    }
    Ok(recon)
}

/// An uploaded object the spec names must exist (404 naming `field` otherwise).
fn check_upload(has: HasUpload, field: &str, object: &str) -> Result<(), CheckError> {
    if has(object).map_err(CheckError::Uploads)? {
        return Ok(());
    }
    Err(CheckError::NotFound(SpecError {
        path: field.to_string(),
        message: format!("no uploaded object {object} (POST /v1/objects)"),
    }))
}
