//! The exclusive lock on a data folder (`DATA/serve.lock`), held for a service's life.

use std::path::{Path, PathBuf};

/// Why `serve` cannot take its data folder.
#[derive(Debug, thiserror::Error)]
pub enum DataLockError {
    #[error("{}: {error}", path.display())]
    Open {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("the data folder {} is in use by another server ({holder}); stop it or give another --data", data.display())]
    InUse { data: PathBuf, holder: String },
    #[error("{}: cannot lock: {error}", path.display())]
    Lock {
        path: PathBuf,
        error: std::io::Error,
    },
}

/// The exclusive lock on a data folder (`DATA/serve.lock`): a second server on the same folder refuses to
/// start and names the holder written in the file.
pub struct DataLock {
    _file: std::fs::File,
}

impl DataLock {
    pub fn acquire(data: &Path) -> Result<DataLock, DataLockError> {
        use std::io::{Read, Seek, Write};
        let path = data.join("serve.lock");
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|error| DataLockError::Open {
                path: path.clone(),
                error,
            })?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = (&file).take(4096).read_to_string(&mut holder);
                return Err(DataLockError::InUse {
                    data: data.to_path_buf(),
                    holder: holder.trim().to_string(),
                });
            }
            Err(std::fs::TryLockError::Error(error)) => {
                return Err(DataLockError::Lock { path, error })
            }
        }
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
        let text = format!("pid {} on {}", std::process::id(), host.trim());
        let _ = file.set_len(0);
        let _ = file.seek(std::io::SeekFrom::Start(0));
        let _ = file.write_all(text.as_bytes());
        let _ = file.sync_data();
        Ok(DataLock { _file: file })
    }
}
