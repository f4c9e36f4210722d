//! Canonical tar archives (DESIGN section 3): POSIX ustar, members in the order given (callers sort them),
//! regular files only, mode 0644, uid/gid 0, empty user/group names, mtime 0, and the two zero blocks at
//! the end. The same members always give the same bytes, which is what makes shards comparable by sha256.

use std::io::{self, Read, Write};
use std::path::Path;

const BLOCK: usize = 512;

/// A member name that ustar cannot hold (over 100 bytes with no `/` split into prefix + name that fits).
fn name_error(name: &str) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidInput,
        format!("tar member name too long for ustar: {name}"),
    )
}

fn octal(field: &mut [u8], value: u64) {
    // Zero-padded octal digits followed by one NUL, filling the field.
    let digits = field.len() - 1;
    let s = format!("{value:0digits$o}");
    field[..digits].copy_from_slice(&s.as_bytes()[s.len() - digits..]);
    field[digits] = 0;
}

/// The 512-byte ustar header of a regular file `name` of `size` bytes.
pub fn header(name: &str, size: u64) -> io::Result<[u8; BLOCK]> {
    let bytes = name.as_bytes();
    let (prefix, base) = if bytes.len() <= 100 {
        (&[][..], bytes)
    } else {
        // Split at a '/' so that prefix <= 155 and name <= 100.
        let split = (0..bytes.len())
            .rev()
            .find(|&i| bytes[i] == b'/' && i <= 155 && bytes.len() - i - 1 <= 100)
            .ok_or_else(|| name_error(name))?;
        (&bytes[..split], &bytes[split + 1..])
    };
    if size >= 1 << 33 {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("tar member {name}: {size} bytes exceeds ustar's 8 GiB"),
        ));
    }
    let mut h = [0u8; BLOCK];
    h[..base.len()].copy_from_slice(base);
    octal(&mut h[100..108], 0o644);
    octal(&mut h[108..116], 0);
    octal(&mut h[116..124], 0);
    octal(&mut h[124..136], size);
    octal(&mut h[136..148], 0);
    h[156] = b'0';
    h[257..263].copy_from_slice(b"ustar\0");
    h[263..265].copy_from_slice(b"00");
    h[345..345 + prefix.len()].copy_from_slice(prefix);
    // Checksum: the header's byte sum with the checksum field read as spaces.
    h[148..156].copy_from_slice(b"        ");
    let sum: u64 = h.iter().map(|&b| b as u64).sum();
    let s = format!("{sum:06o}\0 ");
    h[148..156].copy_from_slice(s.as_bytes());
    Ok(h)
}

/// Streams a canonical tar of `members` (archive name, file on disk) into `out`, in the given order.
/// Returns the archive's size in bytes. The members may be produced lazily, so a shard of many files
/// never holds all their paths at once.
pub fn write_tar<W, I, N, P>(out: &mut W, members: I) -> io::Result<u64>
where
    W: Write,
    I: IntoIterator<Item = (N, P)>,
    N: AsRef<str>,
    P: AsRef<Path>,
{
    let mut total = 0u64;
    let mut buf = vec![0u8; 1 << 16];
    for (name, path) in members {
        let (name, path) = (name.as_ref(), path.as_ref());
        let mut f = std::fs::File::open(path)?;
        let size = f.metadata()?.len();
        out.write_all(&header(name, size)?)?;
        let mut left = size;
        while left > 0 {
            let want = left.min(buf.len() as u64) as usize;
            let n = f.read(&mut buf[..want])?;
            if n == 0 {
                return Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    format!("{}: shrank while being archived", path.display()),
                ));
            }
            out.write_all(&buf[..n])?;
            left -= n as u64;
        }
        let pad = (BLOCK as u64 - size % BLOCK as u64) % BLOCK as u64;
        out.write_all(&vec![0u8; pad as usize])?;
        total += BLOCK as u64 + size + pad;
    }
    out.write_all(&[0u8; 2 * BLOCK])?;
    Ok(total + 2 * BLOCK as u64)
}

/// The members of a tar produced by [`write_tar`] (name, data), for tests and verification.
pub fn read_tar(bytes: &[u8]) -> io::Result<Vec<(String, Vec<u8>)>> {
    let bad = |m: &str| io::Error::new(io::ErrorKind::InvalidData, m.to_string());
    let mut out = Vec::new();
    let mut at = 0usize;
    while at + BLOCK <= bytes.len() {
        let h = &bytes[at..at + BLOCK];
        if h.iter().all(|&b| b == 0) {
            return Ok(out);
        }
        let field = |r: std::ops::Range<usize>| {
            let f = &h[r];
            let end = f.iter().position(|&b| b == 0).unwrap_or(f.len());
            String::from_utf8_lossy(&f[..end]).trim().to_string()
        };
        let size = u64::from_str_radix(&field(124..136), 8).map_err(|_| bad("tar: bad size"))?;
        let prefix = field(345..500);
        let name = field(0..100);
        let name = if prefix.is_empty() {
            name
        } else {
            format!("{prefix}/{name}")
        };
        let start = at + BLOCK;
        let end = start + size as usize;
        if end > bytes.len() {
            return Err(bad("tar: truncated member"));
        }
        out.push((name, bytes[start..end].to_vec()));
        at = start + (size as usize).div_ceil(BLOCK) * BLOCK;
    }
    Err(bad("tar: missing end-of-archive blocks"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_checksum_and_fields_follow_ustar() {
        let h = header("000000/rgb/000001.jpg", 1234).unwrap();
        assert_eq!(&h[257..263], b"ustar\0");
        assert_eq!(&h[124..136], b"00000002322\0"); // 1234 in octal
        let stored = u64::from_str_radix(std::str::from_utf8(&h[148..154]).unwrap(), 8).unwrap();
        let mut copy = h;
        copy[148..156].copy_from_slice(b"        ");
        assert_eq!(stored, copy.iter().map(|&b| b as u64).sum::<u64>());
    }

    #[test]
    fn long_names_use_the_prefix_field_and_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let long = format!("{}/{}", "d".repeat(120), "f".repeat(90));
        let p = dir.path().join("x");
        std::fs::write(&p, b"hello").unwrap();
        let mut out = Vec::new();
        let n = write_tar(&mut out, [(long.as_str(), p.as_path())]).unwrap();
        assert_eq!(n as usize, out.len());
        assert_eq!(out.len() % 512, 0);
        let m = read_tar(&out).unwrap();
        assert_eq!(m, vec![(long, b"hello".to_vec())]);
        assert!(header(&"x".repeat(101), 1).is_err());
    }
}
