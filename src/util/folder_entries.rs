//! The entries of an asset folder (environment maps, material sets): regular files and subfolders,
//! sorted by name, hidden entries left out. Symbolic links are followed, but under `serve`'s confinement
//! ([`crate::util::read_limits::ReadPolicy::confine_references`]) an entry that resolves outside the
//! folder is left out, so a link inside a served folder cannot make the server read elsewhere.

use std::path::{Path, PathBuf};

/// The regular files and the subfolders of `folder`, each sorted; `confine`: only entries whose real
/// path lies inside the folder's real path.
pub fn folder_entries(
    folder: &Path,
    confine: bool,
) -> std::io::Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let real_folder = if confine {
        Some(folder.canonicalize()?)
    } else {
        None
    };
    let (mut files, mut dirs) = (Vec::new(), Vec::new());
    for entry in std::fs::read_dir(folder)? {
        let entry = entry?;
        if entry.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let path = entry.path();
        if let Some(root) = &real_folder {
            match path.canonicalize() {
                Ok(real) if real.starts_with(root) => {}
                _ => continue,
            }
        }
        // An entry that vanished or is unreadable is skipped.
        match std::fs::metadata(&path) {
            Ok(m) if m.is_dir() => dirs.push(path),
            Ok(m) if m.is_file() => files.push(path),
            _ => {}
        }
    }
    files.sort();
    dirs.sort();
    Ok((files, dirs))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_out_of_the_folder_are_left_out_only_when_confined() {
        let tmp = tempfile::tempdir().unwrap();
        let (inside, outside) = (tmp.path().join("maps"), tmp.path().join("secret"));
        std::fs::create_dir_all(inside.join("set")).unwrap();
        std::fs::create_dir_all(&outside).unwrap();
        std::fs::write(inside.join("b.exr"), b"x").unwrap();
        std::fs::write(inside.join(".hidden.exr"), b"x").unwrap();
        std::fs::write(outside.join("s.exr"), b"x").unwrap();
        std::os::unix::fs::symlink(outside.join("s.exr"), inside.join("a.exr")).unwrap();
        std::os::unix::fs::symlink(inside.join("b.exr"), inside.join("c.exr")).unwrap();
        std::os::unix::fs::symlink(&outside, inside.join("linked_set")).unwrap();
        let names = |v: &[PathBuf]| -> Vec<String> {
            v.iter()
                .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
                .collect()
        };
        let (files, dirs) = folder_entries(&inside, false).unwrap();
        assert_eq!(names(&files), ["a.exr", "b.exr", "c.exr"]);
        assert_eq!(names(&dirs), ["linked_set", "set"]);
        let (files, dirs) = folder_entries(&inside, true).unwrap();
        assert_eq!(names(&files), ["b.exr", "c.exr"]);
        assert_eq!(names(&dirs), ["set"]);
    }
}
