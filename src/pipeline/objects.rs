//! The objects of a job: each spec entry (`objects`, `distractors`) resolved and loaded into a
//! [`JobObject`], and the hash over every input a render reads ([`inputs_sha256`]).

use crate::objects::bundle::{stored_mesh, stored_models_info, stored_recon_set};
use crate::objects::model_info::{read_models_info, ModelInfo};
use crate::objects::prepare::list_models;
use crate::objects::recon_keypoints::merge_meshes;
use crate::objects::recon_set::{load_recon_set, load_recon_set_checked};
use crate::objects::source::sha256_hex;
use crate::objects::{Builtin, Mesh, MeshSource, ObjectSource};
use crate::pipeline::error::{PipelineError, Result};
use crate::pipeline::recon::ReconObject;
use crate::pipeline::spec::ObjectEntry;
use crate::pipeline::valid_spec::{FileChanged, ReconFiles, ValidSpec};
use crate::render::procedural_texture::Rgba8;
use crate::util::image_file::read_rgba;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What every object of a job has.
pub struct LoadedObject {
    pub obj_id: u32,
    /// The mesh placement, shadow maps and (for a mesh object) the renderer use.
    pub mesh: Arc<Mesh>,
    pub info: ModelInfo,
    pub texture: Option<Rgba8>,
    /// Where it came from, for messages and metadata.
    pub label: String,
}

/// One object of a job, loaded.
pub enum JobObject {
    /// A CAD mesh or a built-in: drawn as it is, written to `models/` as it is.
    Mesh(LoadedObject),
    /// A CAD-free object (DESIGN section 11): `base.mesh` is all view meshes together (placement and
    /// shadow maps), `models/` gets the combined visible parts, and each image draws the mesh of the
    /// view nearest to it.
    Recon {
        base: LoadedObject,
        recon: ReconSource,
    },
}

/// The reconstruction set of a CAD-free job object.
pub struct ReconSource {
    pub object: Arc<ReconObject>,
    /// The texture of each view's mesh.
    pub textures: Vec<Option<Rgba8>>,
    /// The set's path as the spec gives it (recorded in the card).
    pub spec_path: String,
}

impl JobObject {
    pub fn base(&self) -> &LoadedObject {
        match self {
            JobObject::Mesh(b) | JobObject::Recon { base: b, .. } => b,
        }
    }

    pub fn obj_id(&self) -> u32 {
        self.base().obj_id
    }

    pub fn recon(&self) -> Option<&ReconSource> {
        match self {
            JobObject::Mesh(_) => None,
            JobObject::Recon { recon, .. } => Some(recon),
        }
    }

    /// The model written to `models/obj_{id}.ply`.
    pub fn model(&self) -> &Mesh {
        match self {
            JobObject::Mesh(b) => &b.mesh,
            JobObject::Recon { recon, .. } => &recon.object.combined,
        }
    }
}

/// All meshes of a set in one (object frame): the conservative stand-in for placement (stable poses on
/// its hull, interpenetration against it) and shadow maps, since every view's mesh lies inside it.
fn all_views_mesh(object: &ReconObject) -> Mesh {
    let parts: Vec<Mesh> = object.set.views.iter().map(|v| v.mesh.clone()).collect();
    merge_meshes(&parts)
}

/// Loads a reconstruction set for a job: visibility, combined parts and each view's texture. `label`
/// is recorded in the card; `at.field` names the spec field in errors. With the files its check
/// recorded (`checked`: the recorded files and the base they are relative to), the manifest and each
/// mesh must still be those files when they are opened.
fn load_recon_source(
    path: &Path,
    label: &str,
    at: &str,
    field: &str,
    checked: Option<(&ReconFiles, &Path)>,
) -> Result<ReconSource> {
    let bad = |error| PipelineError::Object {
        at: Some(format!("{at}.{field}")),
        error,
    };
    let set = match checked {
        None => load_recon_set(path),
        Some((files, base)) => {
            let changed = |p: &Path, m: FileChanged| crate::objects::ObjectError::unusable(p, m.0);
            files
                .manifest
                .check_unchanged(path)
                .map_err(|m| changed(path, m))
                .and_then(|()| {
                    load_recon_set_checked(
                        path,
                        &crate::util::read_limits::ReadPolicy::current(),
                        |p| files.check_mesh(base, p).map_err(|m| changed(p, m)),
                    )
                })
        }
    };
    let object = ReconObject::new(set.map_err(bad)?).map_err(bad)?;
    let textures = object
        .set
        .views
        .iter()
        .enumerate()
        .map(|(i, v)| match (&v.mesh.texture, &v.mesh.uvs) {
            (Some(t), Some(_)) => read_rgba(t).map(Some).map_err(|e| {
                PipelineError::input(format!("{at}.{field}"), format!("views[{i}]: texture: {e}"))
            }),
            _ => Ok(None),
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ReconSource {
        object: Arc::new(object),
        textures,
        spec_path: label.to_string(),
    })
}

/// One object an entry names, before it is loaded.
struct Candidate<'a> {
    obj_id: u32,
    source: ObjectSource,
    /// The spec field its errors name after the entry (`.mesh`, `.builtin`, `.object`, or nothing).
    field: &'a str,
    /// The model info given for a mesh (else a built-in's or computed; a set has its own).
    info: Option<ModelInfo>,
    label: String,
    /// The name a reconstruction set's card records.
    card_label: String,
    /// A spec set's files as its check recorded them, and the base they are relative to.
    checked: Option<(&'a ReconFiles, &'a Path)>,
}

/// The objects of one spec list, loaded in order; an id may appear once.
struct Loader {
    out: Vec<JobObject>,
}

impl Loader {
    fn add(&mut self, at: &str, c: Candidate) -> Result<()> {
        if self.out.iter().any(|o| o.obj_id() == c.obj_id) {
            return Err(PipelineError::input(
                at,
                format!("object id {} is listed twice", c.obj_id),
            ));
        }
        let (mesh, info, recon) = match c.source {
            ObjectSource::Mesh(m) => {
                let mesh = m.mesh().map_err(|error| PipelineError::Object {
                    at: Some(format!("{at}{}", c.field)),
                    error,
                })?;
                let info = c.info.unwrap_or_else(|| m.model_info(&mesh));
                (mesh, info, None)
            }
            ObjectSource::ReconSet { manifest } => {
                let field = c.field.trim_start_matches('.');
                let source = load_recon_source(&manifest, &c.card_label, at, field, c.checked)?;
                let info = source.object.info.clone();
                (all_views_mesh(&source.object), info, Some(source))
            }
        };
        let texture = match (&mesh.texture, &mesh.uvs) {
            (Some(t), Some(_)) => {
                Some(read_rgba(t).map_err(|e| PipelineError::input(at, format!("texture: {e}")))?)
            }
            _ => None,
        };
        let base = LoadedObject {
            obj_id: c.obj_id,
            mesh: Arc::new(mesh),
            info,
            texture,
            label: c.label,
        };
        self.out.push(match recon {
            None => JobObject::Mesh(base),
            Some(recon) => JobObject::Recon { base, recon },
        });
        Ok(())
    }
}

/// Loads the objects of a spec list (`objects` or `distractors` of `job`), paths relative to `base`,
/// uploaded objects from `uploads` (the service's object store; `None` outside the service).
pub fn resolve_objects(
    job: &ValidSpec,
    list: &str,
    base: &Path,
    uploads: Option<&Path>,
) -> Result<Vec<JobObject>> {
    let entries = match list {
        "objects" => &job.spec().objects,
        _ => &job.spec().distractors,
    };
    let mut loader = Loader { out: Vec::new() };
    for (i, e) in entries.iter().enumerate() {
        let at = format!("{list}[{i}]");
        match e {
            ObjectEntry::Builtin { builtin } => {
                let b = Builtin::from_name(builtin).ok_or_else(|| {
                    PipelineError::input(
                        format!("{at}.builtin"),
                        format!("unknown built-in `{builtin}`"),
                    )
                })?;
                let c = Candidate {
                    obj_id: b.id(),
                    source: ObjectSource::Mesh(MeshSource::Builtin(b)),
                    field: ".builtin",
                    info: None,
                    label: format!("builtin:{}", b.name()),
                    card_label: String::new(),
                    checked: None,
                };
                loader.add(&at, c)?;
            }
            ObjectEntry::Models { models, ids } => {
                add_models(&mut loader, &at, &base.join(models), ids.as_deref())?
            }
            ObjectEntry::Mesh {
                mesh,
                obj_id,
                scale,
            } => {
                let path = base.join(mesh);
                let c = Candidate {
                    obj_id: *obj_id,
                    label: path.display().to_string(),
                    source: ObjectSource::Mesh(MeshSource::Cad {
                        path,
                        scale: *scale,
                    }),
                    field: ".mesh",
                    info: None,
                    card_label: String::new(),
                    checked: None,
                };
                loader.add(&at, c)?;
            }
            ObjectEntry::Recon { recon, obj_id } => {
                let manifest = base.join(recon);
                let c = Candidate {
                    obj_id: *obj_id,
                    label: manifest.display().to_string(),
                    source: ObjectSource::ReconSet { manifest },
                    field: ".recon",
                    info: None,
                    card_label: recon.display().to_string(),
                    checked: job
                        .recon_files(&format!("{at}.recon"))
                        .map(|files| (files, base)),
                };
                loader.add(&at, c)?;
            }
            ObjectEntry::Uploaded {
                object,
                obj_id,
                scale,
            } => {
                let root = uploads.ok_or_else(|| {
                    PipelineError::input(
                        format!("{at}.object"),
                        "uploaded objects are only available to jobs of `serve`",
                    )
                })?;
                let c = uploaded_candidate(&at, root, object, *obj_id, *scale)?;
                loader.add(&at, c)?;
            }
        }
    }
    Ok(loader.out)
}

/// The objects of a BOP models folder entry: all of them, or `ids`.
fn add_models(loader: &mut Loader, at: &str, dir: &Path, ids: Option<&[u32]>) -> Result<()> {
    let bad = |error| PipelineError::Object {
        at: Some(format!("{at}.models")),
        error,
    };
    let files = list_models(dir).map_err(bad)?;
    let info_path = dir.join("models_info.json");
    let infos = if info_path.exists() {
        read_models_info(&info_path).map_err(bad)?
    } else {
        BTreeMap::new()
    };
    let wanted: Vec<u32> = match ids {
        Some(ids) => ids.to_vec(),
        None => files.keys().copied().collect(),
    };
    for (k, id) in wanted.iter().enumerate() {
        let path = files.get(id).ok_or_else(|| {
            PipelineError::input(
                format!("{at}.ids[{k}]"),
                format!("no obj_{id:06}.ply in {}", dir.display()),
            )
        })?;
        let c = Candidate {
            obj_id: *id,
            label: path.display().to_string(),
            source: ObjectSource::Mesh(MeshSource::Cad {
                path: path.clone(),
                scale: 1.0,
            }),
            field: "",
            info: infos.get(id).cloned(),
            card_label: String::new(),
            checked: None,
        };
        loader.add(at, c)?;
    }
    Ok(())
}

/// An object uploaded to the service: a reconstruction set, or a mesh with the uploaded model info
/// (symmetries, diameter) for this id, or its only entry. The info is in the mesh's units, so with a
/// scale it is computed instead.
fn uploaded_candidate<'a>(
    at: &str,
    root: &Path,
    object: &str,
    obj_id: u32,
    scale: f64,
) -> Result<Candidate<'a>> {
    let label = format!("upload:{object}");
    if let Some(manifest) = stored_recon_set(root, object) {
        if scale != 1.0 {
            return Err(PipelineError::input(
                format!("{at}.scale"),
                "a reconstruction set carries its own scale; remove `scale`",
            ));
        }
        return Ok(Candidate {
            obj_id,
            source: ObjectSource::ReconSet { manifest },
            field: ".object",
            info: None,
            card_label: label.clone(),
            label,
            checked: None,
        });
    }
    let field = format!("{at}.object");
    let path =
        stored_mesh(root, object).map_err(|e| PipelineError::input(field.clone(), e.message))?;
    let given = stored_models_info(root, object)
        .map_err(|e| PipelineError::input(field.clone(), e))?
        .and_then(|map| match map.get(&obj_id) {
            Some(i) => Some(i.clone()),
            None if map.len() == 1 => map.into_values().next(),
            None => None,
        })
        .filter(|_| scale == 1.0);
    Ok(Candidate {
        obj_id,
        source: ObjectSource::Mesh(MeshSource::Cad { path, scale }),
        field: ".object",
        info: given,
        label,
        card_label: String::new(),
        checked: None,
    })
}

/// The user's background images (sorted by name), if the spec names a folder.
pub fn background_files(folder: Option<&Path>, base: &Path) -> Result<Vec<PathBuf>> {
    let Some(dir) = folder else {
        return Ok(Vec::new());
    };
    let dir = base.join(dir);
    let field = "background.images";
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| PipelineError::input(field, format!("{}: {e}", dir.display())))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let l = p.to_string_lossy().to_lowercase();
            l.ends_with(".png") || l.ends_with(".jpg") || l.ends_with(".jpeg")
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(PipelineError::input(
            field,
            format!("{} has no .png or .jpg images", dir.display()),
        ));
    }
    Ok(files)
}

/// sha256 over the job's inputs as loaded: each object's mesh (canonical PLY bytes; for a set, all its
/// view meshes), its reconstruction set's identity and its texture's pixels, each asset file
/// (environment maps, material sets: kind, name, sha256) and the background images' bytes. Manifests record it, so a resume after an input file changed
/// renders again instead of mixing old and new shards.
pub fn inputs_sha256(
    targets: &[JobObject],
    distractors: &[JobObject],
    assets: &[crate::dataset::manifest::InputFile],
    backgrounds: &[PathBuf],
) -> Result<String> {
    let mut text = String::new();
    for (list, objects) in [("objects", targets), ("distractors", distractors)] {
        for o in objects {
            let b = o.base();
            let mut ply = Vec::new();
            crate::objects::ply::write_ply_binary(&b.mesh, &mut ply);
            let set = o.recon().map_or("-", |r| r.object.set.sha256.as_str());
            let texture = b
                .texture
                .as_ref()
                .map_or("-".into(), |t| sha256_hex(&t.data));
            text.push_str(&format!(
                "{list} {} {} {set} {texture}\n",
                b.obj_id,
                sha256_hex(&ply)
            ));
        }
    }
    for f in assets {
        text.push_str(&format!("{} {} {}\n", f.kind, f.name, f.sha256));
    }
    for b in backgrounds {
        let (_, sha) = crate::dataset::manifest::hash_file(b).map_err(|e| {
            PipelineError::input("background.images", format!("{}: {e}", b.display()))
        })?;
        text.push_str(&format!("background {sha}\n"));
    }
    Ok(sha256_hex(text.as_bytes()))
}
