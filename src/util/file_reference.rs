//! Resolving a file named inside another file (an OBJ's `mtllib`, an MTL's `map_Kd`, a PLY's
//! `comment TextureFile`, a glTF's buffer and image URIs).
//!
//! Confined (in `serve`), a reference must be a relative path without `..` that resolves, after symlinks,
//! to a regular file inside the referring file's folder. Absolute paths and `..` are refused before the
//! file system is touched, and a symlink that leads anywhere else gets one message whatever is (or is
//! not) at its target, so no answer tells anything about files outside the folder. Unconfined (the CLI),
//! the reference is joined to the folder as written; readers still open only regular files.

use std::path::{Component, Path, PathBuf};

/// Why a reference was refused (the caller adds the referring file and the element).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{reference}` {reason}")]
pub struct ReferenceError {
    pub reference: String,
    pub reason: String,
    /// True when the reference is well formed and simply absent from the folder.
    pub missing: bool,
}

/// Resolves `reference` against the folder of `referrer`.
pub fn resolve_reference(
    referrer: &Path,
    reference: &str,
    confine: bool,
) -> Result<PathBuf, ReferenceError> {
    let refuse = |reason: &str, missing: bool| ReferenceError {
        reference: reference.chars().take(200).collect(),
        reason: reason.to_string(),
        missing,
    };
    let dir = referrer.parent().unwrap_or(Path::new("."));
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    if reference.is_empty() || reference.contains('\0') {
        return Err(refuse("is not a file name", false));
    }
    if !confine {
        return Ok(dir.join(reference));
    }
    let rel = Path::new(reference);
    if rel.is_absolute() || reference.starts_with('\\') || reference.contains(':') {
        return Err(refuse(
            "is an absolute path or a URI; only paths relative to the mesh's folder are allowed",
            false,
        ));
    }
    if rel.components().any(|c| matches!(c, Component::ParentDir)) {
        return Err(refuse(
            "goes up with `..`; only files inside the mesh's folder are allowed",
            false,
        ));
    }
    let joined = dir.join(rel);
    let base = dir.canonicalize().map_err(|_| {
        refuse(
            "cannot be resolved: the mesh's folder is not readable",
            false,
        )
    })?;
    let through_link = || {
        refuse(
            "is a symbolic link that does not lead to a regular file inside the mesh's folder",
            false,
        )
    };
    // Any link on the way makes the outcome depend on its target: one message for all such cases.
    let mut partial = dir.to_path_buf();
    for c in rel.components() {
        partial.push(c);
        match std::fs::symlink_metadata(&partial) {
            Ok(m) if m.file_type().is_symlink() => {
                let real = partial.canonicalize().map_err(|_| through_link())?;
                if !real.starts_with(&base) {
                    return Err(through_link());
                }
            }
            Ok(_) => {}
            Err(_) => return Err(refuse("does not exist in the mesh's folder", true)),
        }
    }
    let real = joined.canonicalize().map_err(|_| through_link())?;
    if !real.starts_with(&base) {
        return Err(through_link());
    }
    match std::fs::metadata(&real) {
        Ok(m) if m.is_file() => Ok(real),
        Ok(_) => Err(refuse(
            "is not a regular file (a folder, device, FIFO or socket)",
            false,
        )),
        Err(_) => Err(refuse("does not exist in the mesh's folder", true)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confined_references_stay_in_the_folder_and_outside_targets_all_read_alike() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("mesh");
        std::fs::create_dir(&dir).unwrap();
        let mesh = dir.join("m.obj");
        std::fs::write(dir.join("ok.mtl"), b"").unwrap();
        std::fs::create_dir(dir.join("sub")).unwrap();
        std::fs::write(dir.join("sub/t.png"), b"").unwrap();
        std::fs::write(root.path().join("secret"), b"x").unwrap();
        std::os::unix::fs::symlink(root.path().join("secret"), dir.join("out_exists")).unwrap();
        std::os::unix::fs::symlink(root.path().join("nothing"), dir.join("out_missing")).unwrap();
        std::os::unix::fs::symlink(dir.join("ok.mtl"), dir.join("in_link")).unwrap();
        std::os::unix::fs::symlink("/dev/zero", dir.join("zero")).unwrap();

        assert_eq!(
            resolve_reference(&mesh, "ok.mtl", true).unwrap(),
            dir.join("ok.mtl").canonicalize().unwrap()
        );
        assert!(resolve_reference(&mesh, "sub/t.png", true).is_ok());
        assert!(resolve_reference(&mesh, "in_link", true).is_ok());
        for bad in [
            "/etc/passwd",
            "../secret",
            "sub/../../secret",
            "file:///etc/passwd",
            "C:x",
        ] {
            let e = resolve_reference(&mesh, bad, true).unwrap_err();
            assert!(!e.missing, "{bad}: {e}");
        }
        let a = resolve_reference(&mesh, "out_exists", true).unwrap_err();
        let b = resolve_reference(&mesh, "out_missing", true).unwrap_err();
        let z = resolve_reference(&mesh, "zero", true).unwrap_err();
        assert_eq!(a.reason, b.reason, "existence outside must not show");
        assert_eq!(a.reason, z.reason);
        assert!(resolve_reference(&mesh, "sub", true)
            .unwrap_err()
            .reason
            .contains("not a regular file"));
        assert!(
            resolve_reference(&mesh, "absent.png", true)
                .unwrap_err()
                .missing
        );
        // Unconfined: joined as written.
        assert_eq!(
            resolve_reference(&mesh, "../secret", false).unwrap(),
            dir.join("../secret")
        );
        assert_eq!(
            resolve_reference(&mesh, "/etc/passwd", false).unwrap(),
            PathBuf::from("/etc/passwd")
        );
    }
}
