//! Unpacking a material set's zip: every entry's name must stay inside the folder (the zip crate's
//! `enclosed_name`, and no `.`/`..` parts at all), links and encrypted entries are refused, the entry
//! count and the unpacked bytes are capped, and each entry's CRC-32 is checked as it is read. Names are
//! checked before anything is written.

use crate::assets::fetch::error::{FetchError, IoContext, Result};
use std::io::{BufReader, Read, Write};
use std::path::{Component, Path, PathBuf};

/// Bounds of one zip.
#[derive(Debug, Clone, Copy)]
pub struct UnpackLimits {
    pub max_entries: usize,
    pub max_bytes: u64,
}

/// One unpacked file: its path relative to the folder (with `/`) and its size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnpackedFile {
    pub name: String,
    pub size: u64,
}

/// Unpacks the zip at `zip_path` into the new folder `dest` (which must not exist); `url` names the
/// zip in errors. On an error, `dest` may hold part of the files: the caller removes it.
pub fn unpack(
    zip_path: &Path,
    dest: &Path,
    url: &str,
    limits: UnpackLimits,
) -> Result<Vec<UnpackedFile>> {
    let zip_error = |entry: Option<&str>, message: String| FetchError::Zip {
        url: url.to_string(),
        entry: entry.map(str::to_string),
        message,
    };
    let file = std::fs::File::open(zip_path).at("reading", zip_path)?;
    let mut archive =
        zip::ZipArchive::new(BufReader::new(file)).map_err(|e| zip_error(None, e.to_string()))?;
    if archive.len() > limits.max_entries {
        return Err(zip_error(
            None,
            format!(
                "{} entries, more than the {} allowed",
                archive.len(),
                limits.max_entries
            ),
        ));
    }
    // Pass 1: names, kinds and declared sizes, before anything is written.
    let mut plan: Vec<(usize, String, u64)> = Vec::new();
    let mut declared = 0u64;
    for i in 0..archive.len() {
        // Raw: the metadata only, so that an unsupported method is reported by name in pass 2.
        let entry = archive
            .by_index_raw(i)
            .map_err(|e| zip_error(None, format!("entry {i}: {e}")))?;
        let raw = String::from_utf8_lossy(entry.name_raw()).into_owned();
        let name = safe_name(entry.enclosed_name().as_deref())
            .ok_or_else(|| zip_error(Some(&raw), "a path outside the folder: refused".into()))?;
        if entry.is_symlink() {
            return Err(zip_error(Some(&raw), "a symbolic link: refused".into()));
        }
        if entry.encrypted() {
            return Err(zip_error(Some(&raw), "encrypted: refused".into()));
        }
        if entry.is_dir() {
            continue;
        }
        if plan.iter().any(|(_, n, _)| *n == name) {
            return Err(zip_error(Some(&raw), "a second entry of that name".into()));
        }
        declared = declared.saturating_add(entry.size());
        if declared > limits.max_bytes {
            return Err(zip_error(
                Some(&raw),
                format!("unpacks to more than {} bytes", limits.max_bytes),
            ));
        }
        plan.push((i, name, entry.size()));
    }
    // Pass 2: the files, each read to its end (which checks its CRC-32) under its declared size.
    std::fs::create_dir(dest).at("creating", dest)?;
    let mut files = Vec::with_capacity(plan.len());
    for (i, name, size) in plan {
        let mut entry = archive
            .by_index(i)
            .map_err(|e| zip_error(Some(&name), e.to_string()))?;
        let target = dest.join(&name);
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).at("creating", parent)?;
        }
        write_entry(&mut entry, size, &target, |m| zip_error(Some(&name), m))?;
        files.push(UnpackedFile { name, size });
    }
    files.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(files)
}

/// Writes one entry (at most `size` bytes, exactly `size` expected) into the new file `target`. A read
/// error (a bad CRC-32, a broken stream, a wrong size) is `zip_error(message)`; a file error is
/// [`FetchError::Io`].
fn write_entry(
    entry: &mut impl Read,
    size: u64,
    target: &Path,
    zip_error: impl Fn(String) -> FetchError,
) -> Result<()> {
    let mut out = std::fs::File::create_new(target).at("creating", target)?;
    let mut limited = entry.take(size + 1);
    let mut buf = vec![0u8; 64 * 1024];
    let mut copied = 0u64;
    loop {
        let n = match limited.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(zip_error(e.to_string())),
        };
        out.write_all(&buf[..n]).at("writing", target)?;
        copied += n as u64;
    }
    if copied != size {
        return Err(zip_error(format!(
            "{copied} bytes, the zip declares {size}"
        )));
    }
    out.sync_data().at("writing", target)
}

/// The entry's enclosed name as a relative `/` path of normal parts only; `None` for anything else.
fn safe_name(enclosed: Option<&Path>) -> Option<String> {
    let path: PathBuf = enclosed?.to_path_buf();
    let mut parts = Vec::new();
    for c in path.components() {
        match c {
            Component::Normal(p) => parts.push(p.to_str()?.to_string()),
            _ => return None,
        }
    }
    if parts.is_empty() {
        return None;
    }
    Some(parts.join("/"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use zip::write::SimpleFileOptions;

    fn zip_of(entries: &[(&str, &[u8])]) -> Vec<u8> {
        let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        for (name, bytes) in entries {
            w.start_file(*name, SimpleFileOptions::default()).unwrap();
            w.write_all(bytes).unwrap();
        }
        w.finish().unwrap().into_inner()
    }

    const LIMITS: UnpackLimits = UnpackLimits {
        max_entries: 16,
        max_bytes: 1 << 20,
    };

    #[test]
    fn unpacks_a_flat_set_and_refuses_escapes_before_writing() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("good.zip");
        std::fs::write(&good, zip_of(&[("a_Color.jpg", b"c"), ("b/c.txt", b"xy")])).unwrap();
        let files = unpack(&good, &dir.path().join("good"), "u", LIMITS).unwrap();
        assert_eq!(
            files,
            vec![
                UnpackedFile {
                    name: "a_Color.jpg".into(),
                    size: 1
                },
                UnpackedFile {
                    name: "b/c.txt".into(),
                    size: 2
                },
            ]
        );
        let bad = dir.path().join("bad.zip");
        std::fs::write(&bad, zip_of(&[("ok.jpg", b"c"), ("../evil.txt", b"x")])).unwrap();
        let e = unpack(&bad, &dir.path().join("bad"), "u", LIMITS).unwrap_err();
        assert!(e.to_string().contains("../evil.txt"), "{e}");
        assert!(!dir.path().join("bad").exists());
        assert!(!dir.path().join("evil.txt").exists());
        let big = dir.path().join("big.zip");
        std::fs::write(&big, zip_of(&[("x", &[0u8; 4096])])).unwrap();
        let small = UnpackLimits {
            max_entries: 16,
            max_bytes: 1000,
        };
        let e = unpack(&big, &dir.path().join("big"), "u", small).unwrap_err();
        assert!(e.to_string().contains("more than 1000 bytes"), "{e}");
        std::fs::write(&big, b"not a zip").unwrap();
        assert!(unpack(&big, &dir.path().join("nz"), "u", LIMITS).is_err());
    }
}
