//! Uploaded objects: a mesh file, or a bundle of files that belong together (OBJ + MTL + textures, glTF +
//! bin + images, plus an optional BOP `models_info.json` with the object's diameter, bounding box and
//! symmetries), stored content-addressed
//! under `ROOT/{id}/`. The id is `o` + the first 16 hex digits of the sha256 over the sorted
//! `(name, sha256(bytes))` pairs, so the same files always get the same id. A bundle is written to a
//! temporary folder, its mesh is loaded (every mesh error names the file and the element), and only then
//! is it renamed into place: a bad upload leaves nothing behind.

use crate::objects::mesh::Mesh;
use crate::objects::model_info::{parse_models_info, read_models_info, ModelInfo};
use crate::objects::source::{load_mesh_file_with, sha256_hex};
use crate::util::atomic::sync_dir;
use crate::util::image_file::probe_image;
use crate::util::read_limits::{ReadLimits, ReadPolicy};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The optional model-info member of a bundle (BOP `models_info.json` format).
pub const MODEL_INFO: &str = "models_info.json";

/// The member that makes a bundle a reconstruction set (DESIGN section 11): its manifest, naming
/// the bundle's meshes.
pub const RECON_SET: &str = "recon_set.json";

/// Most files in one bundle.
pub const MAX_FILES: usize = 64;
/// Mesh file extensions (lower case).
const MESH_EXTENSIONS: [&str; 4] = ["ply", "obj", "gltf", "glb"];

/// Why an upload was refused; `file` names the member at fault (or `(body)`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}: {message}")]
pub struct BundleError {
    pub file: String,
    pub message: String,
}

fn bad(file: &str, message: impl Into<String>) -> BundleError {
    BundleError {
        file: file.to_string(),
        message: message.into(),
    }
}

/// A plain file name: letters, digits, `._-`, not starting with a dot, at most 128 bytes.
fn check_name(name: &str) -> Result<(), BundleError> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(bad(
            name,
            "file names may only hold letters, digits, '.', '_' and '-' (no folders, no leading dot)",
        ))
    }
}

fn is_mesh(name: &str) -> bool {
    let l = name.to_ascii_lowercase();
    MESH_EXTENSIONS
        .iter()
        .any(|e| l.ends_with(&format!(".{e}")))
}

/// The content id of a set of files.
pub fn bundle_id(files: &[(String, Vec<u8>)]) -> String {
    let mut pairs: Vec<(String, String)> = files
        .iter()
        .map(|(n, b)| (n.clone(), sha256_hex(b)))
        .collect();
    pairs.sort();
    let text: String = pairs.iter().map(|(n, h)| format!("{n}\t{h}\n")).collect();
    format!("o{}", &sha256_hex(text.as_bytes())[..16])
}

/// Checks the names and finds the one mesh file of a bundle.
pub fn mesh_name(files: &[(String, Vec<u8>)]) -> Result<String, BundleError> {
    if files.is_empty() {
        return Err(bad("(body)", "the upload holds no files"));
    }
    if files.len() > MAX_FILES {
        return Err(bad(
            "(body)",
            format!("at most {MAX_FILES} files per object, got {}", files.len()),
        ));
    }
    let mut seen = std::collections::BTreeSet::new();
    for (n, _) in files {
        check_name(n)?;
        if !seen.insert(n.to_ascii_lowercase()) {
            return Err(bad(n, "listed twice"));
        }
    }
    let meshes: Vec<&String> = files
        .iter()
        .map(|(n, _)| n)
        .filter(|n| is_mesh(n))
        .collect();
    if files.iter().any(|(n, _)| n == RECON_SET) {
        if files.iter().any(|(n, _)| n == MODEL_INFO) {
            return Err(bad(
                MODEL_INFO,
                "a reconstruction set carries its diameter and symmetries in recon_set.json \
                 (`diameter`, `symmetries_discrete`, `symmetries_continuous`); remove models_info.json",
            ));
        }
        return match meshes.is_empty() {
            true => Err(bad(RECON_SET, "the set's meshes are not in the upload")),
            false => Ok(RECON_SET.to_string()),
        };
    }
    match meshes.as_slice() {
        [one] => Ok((*one).clone()),
        [] => Err(bad(
            "(body)",
            "no mesh file (.ply, .obj, .gltf or .glb) in the upload",
        )),
        _ => Err(bad(
            meshes[1],
            format!(
                "more than one mesh file in the upload ({} and {})",
                meshes[0], meshes[1]
            ),
        )),
    }
}

/// Distinguishes the temporary folders of concurrent uploads in one process.
static UPLOAD_SEQ: AtomicU64 = AtomicU64::new(0);

/// Checks every texture the loaded meshes refer to: present in the bundle, and its header within the
/// limits, so that a stored object cannot fail later in a way the upload did not see.
fn check_textures(tmp: &Path, meshes: &[&Mesh], limits: &ReadLimits) -> Result<(), BundleError> {
    let real = tmp.canonicalize().unwrap_or_else(|_| tmp.to_path_buf());
    for m in meshes {
        if let Some(t) = &m.texture {
            let name = t.strip_prefix(&real).unwrap_or(t).display().to_string();
            probe_image(t, limits).map_err(|e| bad(&name, as_uploaded(&e.to_string(), tmp)))?;
        }
    }
    Ok(())
}

/// A loader's message with the temporary folder's path (as given and as resolved) taken out, so that it
/// names files as they were uploaded.
fn as_uploaded(message: &str, tmp: &Path) -> String {
    let mut text = message.replace(&tmp.display().to_string(), "");
    if let Ok(real) = tmp.canonicalize() {
        text = text.replace(&real.display().to_string(), "");
    }
    text.trim_start_matches('/').to_string()
}

/// Stores a bundle under `root`: returns its id, its mesh file name, and whether it was new. The mesh
/// is loaded under `limits` with its references confined to the bundle, and every texture is checked.
/// Concurrent uploads, of the same files or not, each write their own temporary folder; the first rename
/// wins and the others find the same content in place.
pub fn store_bundle(
    root: &Path,
    files: &[(String, Vec<u8>)],
    limits: &ReadLimits,
) -> Result<(String, String, bool), BundleError> {
    let policy = ReadPolicy {
        limits: *limits,
        confine_references: true,
    };
    let mesh = mesh_name(files)?;
    if let Some((_, b)) = files.iter().find(|(n, _)| n == MODEL_INFO) {
        let text = std::str::from_utf8(b).map_err(|_| bad(MODEL_INFO, "not UTF-8 text"))?;
        parse_models_info(Path::new(MODEL_INFO), text)
            .map_err(|e| bad(MODEL_INFO, e.to_string()))?;
    }
    let id = bundle_id(files);
    let dest = root.join(&id);
    if dest.is_dir() {
        return Ok((id, mesh, false));
    }
    let io = |e: std::io::Error| bad("(store)", e.to_string());
    std::fs::create_dir_all(root).map_err(io)?;
    let tmp = root.join(format!(
        ".{id}.tmp-{}-{}",
        std::process::id(),
        UPLOAD_SEQ.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(io)?;
    let result = (|| {
        for (n, b) in files {
            std::fs::write(tmp.join(n), b).map_err(io)?;
        }
        // The loader names the file by its temporary path; name it as uploaded.
        let named = |e: crate::objects::ObjectError| bad(&mesh, as_uploaded(&e.to_string(), &tmp));
        if mesh == RECON_SET {
            let set = crate::objects::recon_set::load_recon_set_with(&tmp.join(RECON_SET), &policy)
                .map_err(named)?;
            let meshes: Vec<&Mesh> = set.views.iter().map(|v| &v.mesh).collect();
            check_textures(&tmp, &meshes, limits)?;
        } else {
            let m = load_mesh_file_with(&tmp.join(&mesh), &policy).map_err(named)?;
            check_textures(&tmp, &[&m], limits)?;
        }
        sync_dir(&tmp).map_err(io)?;
        match std::fs::rename(&tmp, &dest) {
            Ok(()) => sync_dir(root).map_err(io),
            // Uploaded at the same moment by someone else: the same content is already in place, and
            // this upload's copy goes.
            Err(_) if dest.is_dir() => {
                let _ = std::fs::remove_dir_all(&tmp);
                Ok(())
            }
            Err(e) => Err(io(e)),
        }
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result.map(|()| (id, mesh, true))
}

/// The mesh file of stored object `id` under `root`.
pub fn stored_mesh(root: &Path, id: &str) -> Result<PathBuf, BundleError> {
    let valid = stored_mesh_dir_valid(id);
    let dir = root.join(id);
    if !valid || !dir.is_dir() {
        return Err(bad(id, "no uploaded object with this id"));
    }
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .map_err(|e| bad(id, e.to_string()))?
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| is_mesh(n))
        .collect();
    names.sort();
    match names.as_slice() {
        [one] => Ok(dir.join(one)),
        _ => Err(bad(id, "the stored object has no single mesh file")),
    }
}

/// The reconstruction set manifest of stored object `id`, when it is one.
pub fn stored_recon_set(root: &Path, id: &str) -> Option<PathBuf> {
    let p = root.join(id).join(RECON_SET);
    (stored_mesh_dir_valid(id) && p.is_file()).then_some(p)
}

/// The folder of stored object `id`, when `id` is a valid object id and the folder exists.
pub fn stored_mesh_dir(root: &Path, id: &str) -> Option<PathBuf> {
    let dir = root.join(id);
    (stored_mesh_dir_valid(id) && dir.is_dir()).then_some(dir)
}

fn stored_mesh_dir_valid(id: &str) -> bool {
    id.len() == 17 && id.starts_with('o') && id[1..].chars().all(|c| c.is_ascii_hexdigit())
}

/// The model info a stored object came with (`None` without a `models_info.json`).
pub fn stored_models_info(
    root: &Path,
    id: &str,
) -> Result<Option<BTreeMap<u32, ModelInfo>>, BundleError> {
    let p = root.join(id).join(MODEL_INFO);
    if !p.is_file() {
        return Ok(None);
    }
    read_models_info(&p)
        .map(Some)
        .map_err(|e| bad(MODEL_INFO, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri_obj() -> Vec<u8> {
        b"v 0 0 0\nv 10 0 0\nv 0 10 0\nf 1 2 3\n".to_vec()
    }

    #[test]
    fn the_same_files_get_the_same_id_and_a_bad_mesh_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let files = vec![("tri.obj".to_string(), tri_obj())];
        let (id, mesh, new) = store_bundle(dir.path(), &files, &ReadLimits::DEFAULT).unwrap();
        assert!(new && mesh == "tri.obj" && id.len() == 17);
        assert_eq!(
            store_bundle(dir.path(), &files, &ReadLimits::DEFAULT).unwrap(),
            (id.clone(), mesh, false)
        );
        assert_eq!(
            stored_mesh(dir.path(), &id).unwrap(),
            dir.path().join(&id).join("tri.obj")
        );
        // Order of members does not matter; content does.
        let two = vec![
            ("b.obj".to_string(), tri_obj()),
            ("a.txt".to_string(), b"x".to_vec()),
        ];
        let mut rev = two.clone();
        rev.reverse();
        assert_eq!(bundle_id(&two), bundle_id(&rev));
        assert_ne!(bundle_id(&two), bundle_id(&files));
        // A corrupt mesh: refused, naming the file, and nothing stays.
        let bad_files = vec![("tri.obj".to_string(), b"v 0 0 0\nf 1 2 9\n".to_vec())];
        let e = store_bundle(dir.path(), &bad_files, &ReadLimits::DEFAULT).unwrap_err();
        assert_eq!(e.file, "tri.obj");
        let entries: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert_eq!(entries.len(), 1, "only the good object is stored");
    }

    #[test]
    fn names_and_mesh_counts_are_checked() {
        let f = |n: &str| (n.to_string(), tri_obj());
        assert_eq!(mesh_name(&[f("../x.obj")]).unwrap_err().file, "../x.obj");
        assert_eq!(mesh_name(&[f("a/x.obj")]).unwrap_err().file, "a/x.obj");
        assert_eq!(
            mesh_name(&[f(".hidden.obj")]).unwrap_err().file,
            ".hidden.obj"
        );
        assert!(mesh_name(&[f("x.png")])
            .unwrap_err()
            .message
            .contains("no mesh file"));
        assert!(mesh_name(&[f("a.obj"), f("b.ply")]).is_err());
        assert!(mesh_name(&[f("a.obj"), f("A.OBJ")]).is_err());
        assert!(stored_mesh(Path::new("/nonexistent"), "../etc").is_err());
    }
}
