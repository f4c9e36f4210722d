//! A file writer that starts the kernel's writeback of what it has written every few megabytes, so that
//! the `fsync` that ends a large file (a shard's tar) waits for the last stretch only, not for all of it:
//! the disk writes while the writer goes on producing bytes. On Linux this is
//! `sync_file_range(SYNC_FILE_RANGE_WRITE)`, which queues the writeback and returns; it promises nothing
//! about durability (the closing `sync_all` still does). Elsewhere it is a plain file.

use std::fs::File;
use std::io::{self, Write};

/// Bytes written between two writeback requests.
pub const WRITE_BEHIND_BYTES: u64 = 8 << 20;

/// A [`File`] whose written bytes are handed to writeback every [`WRITE_BEHIND_BYTES`].
pub struct WriteBehind {
    file: File,
    written: u64,
    /// Where the range not yet handed to writeback starts.
    started: u64,
}

impl WriteBehind {
    /// Wraps a file opened for writing at offset 0 (a new file).
    pub fn new(file: File) -> WriteBehind {
        WriteBehind {
            file,
            written: 0,
            started: 0,
        }
    }

    /// The file, for its closing `sync_all`.
    pub fn into_inner(self) -> File {
        self.file
    }

    fn start_writeback(&mut self) {
        if self.written - self.started < WRITE_BEHIND_BYTES {
            return;
        }
        #[cfg(target_os = "linux")]
        {
            use std::os::fd::AsRawFd;
            // SAFETY: a valid descriptor owned by `self.file`, a range inside what was written; the call
            // reads no memory of ours. Its result is advisory: a failure (an old kernel, a file system
            // without it) leaves the work to the final fsync, so it is ignored.
            unsafe {
                libc::sync_file_range(
                    self.file.as_raw_fd(),
                    self.started as libc::off64_t,
                    (self.written - self.started) as libc::off64_t,
                    libc::SYNC_FILE_RANGE_WRITE,
                );
            }
        }
        self.started = self.written;
    }
}

impl Write for WriteBehind {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        self.start_writeback();
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_is_written_through_it_is_the_file_and_writeback_is_requested_per_stretch() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.bin");
        let mut w = WriteBehind::new(File::create(&path).unwrap());
        let mut expected = Vec::new();
        // 20 MiB in odd-sized pieces: two writeback requests, a remainder left to the fsync.
        let mut k = 0u32;
        while expected.len() < 20 << 20 {
            let piece: Vec<u8> = (0..(70_001 + k % 13)).map(|i| (i ^ k) as u8).collect();
            w.write_all(&piece).unwrap();
            expected.extend_from_slice(&piece);
            k += 1;
        }
        assert_eq!(w.written, expected.len() as u64);
        assert!(w.started >= 2 * WRITE_BEHIND_BYTES && w.started < 3 * WRITE_BEHIND_BYTES);
        assert!(w.written - w.started < WRITE_BEHIND_BYTES);
        w.into_inner().sync_all().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), expected);
    }
}
