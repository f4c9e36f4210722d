//! Reading an uploaded tar bundle with the `tar` crate (ustar, GNU long names and pax headers, as
//! `tar cf` on Linux or macOS writes them). Only regular files are taken; folders are skipped; any other
//! member (symbolic or hard link, device, FIFO) is refused by name, never stored as an empty file. Every
//! member's size is checked against the bytes present before it is read.

use std::io::Read;

/// Why a bundle tar was refused: the member at fault (or `(body)`) and what was wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{member}: {message}")]
pub struct UploadTarError {
    pub member: String,
    pub message: String,
}

/// The regular files of `bytes` (name without a leading `./`, content), in archive order; at most
/// `max_members` of them.
pub fn read_bundle_tar(
    bytes: &[u8],
    max_members: usize,
) -> Result<Vec<(String, Vec<u8>)>, UploadTarError> {
    let fail = |member: &str, message: String| UploadTarError {
        member: member.to_string(),
        message,
    };
    let mut archive = tar::Archive::new(bytes);
    let entries = archive
        .entries()
        .map_err(|e| fail("(body)", format!("not a tar archive: {e}")))?;
    let mut out = Vec::new();
    for entry in entries {
        let mut entry = entry.map_err(|e| fail("(body)", format!("not a tar archive: {e}")))?;
        let name = entry
            .path()
            .map(|p| p.to_string_lossy().into_owned())
            .map_err(|e| fail("(body)", format!("a member's name is unreadable: {e}")))?;
        let name = name.strip_prefix("./").unwrap_or(&name).to_string();
        let kind = entry.header().entry_type();
        if kind.is_dir() {
            continue;
        }
        if !(kind.is_file() || kind.is_contiguous()) {
            let what = if kind.is_symlink() {
                "a symbolic link"
            } else if kind.is_hard_link() {
                "a hard link"
            } else if kind.is_character_special() || kind.is_block_special() {
                "a device"
            } else if kind.is_fifo() {
                "a FIFO"
            } else {
                "not a regular file"
            };
            return Err(fail(
                &name,
                format!("is {what}; a bundle may hold only regular files"),
            ));
        }
        if out.len() >= max_members {
            return Err(fail(
                "(body)",
                format!("more than {max_members} files in the bundle"),
            ));
        }
        let size = entry.size();
        if size > bytes.len() as u64 {
            return Err(fail(
                &name,
                format!(
                    "declares {size} bytes, more than the {} of the upload",
                    bytes.len()
                ),
            ));
        }
        let mut data = Vec::with_capacity(size as usize);
        entry
            .read_to_end(&mut data)
            .map_err(|e| fail(&name, format!("truncated: {e}")))?;
        if data.len() as u64 != size {
            return Err(fail(&name, "truncated".to_string()));
        }
        out.push((name, data));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tar_of(members: &[(&str, tar::EntryType, &[u8])]) -> Vec<u8> {
        let mut b = tar::Builder::new(Vec::new());
        for (name, kind, data) in members {
            let mut h = tar::Header::new_gnu();
            h.set_entry_type(*kind);
            h.set_size(data.len() as u64);
            h.set_mode(0o644);
            if kind.is_symlink() {
                h.set_link_name("/etc/passwd").unwrap();
            }
            b.append_data(&mut h, name, *data).unwrap();
        }
        b.into_inner().unwrap()
    }

    #[test]
    fn regular_files_are_read_folders_skipped_and_links_refused_by_name() {
        let ok = tar_of(&[
            ("./dir/", tar::EntryType::Directory, b""),
            ("./m.obj", tar::EntryType::Regular, b"v 0 0 0\n"),
            ("t.png", tar::EntryType::Regular, b"png"),
        ]);
        let files = read_bundle_tar(&ok, 64).unwrap();
        assert_eq!(
            files,
            vec![
                ("m.obj".to_string(), b"v 0 0 0\n".to_vec()),
                ("t.png".to_string(), b"png".to_vec())
            ]
        );
        let link = tar_of(&[
            ("m.obj", tar::EntryType::Regular, b"v"),
            ("t.png", tar::EntryType::Symlink, b""),
        ]);
        let e = read_bundle_tar(&link, 64).unwrap_err();
        assert_eq!(e.member, "t.png");
        assert!(e.message.contains("symbolic link"), "{e}");
        let fifo = tar_of(&[("p", tar::EntryType::Fifo, b"")]);
        assert!(read_bundle_tar(&fifo, 64)
            .unwrap_err()
            .message
            .contains("FIFO"));
        assert!(read_bundle_tar(&ok, 1).is_err());
        // Truncated and bit-flipped archives: errors, never panics.
        for i in 0..ok.len() {
            let _ = read_bundle_tar(&ok[..i], 64);
            let mut m = ok.clone();
            m[i] ^= 0x40;
            let _ = read_bundle_tar(&m, 64);
        }
    }
}
