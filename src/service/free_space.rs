//! The data folder's free-space floor (`--min-free-mb`): uploads and new jobs are refused (507) below it.

use super::error::{internal, InternalIo};
use super::{Service, ServiceError};
use std::path::Path;

impl Service {
    /// Refuses new work when the data folder has less free space than its floor (507).
    pub(super) fn check_free_space(&self) -> Result<(), ServiceError> {
        let free = free_bytes(&self.config.data).map_err(|e| {
            internal(InternalIo::new(
                format!("{}: statvfs", self.config.data.display()),
                e,
            ))
        })?;
        if free < self.config.min_free_bytes {
            return Err(ServiceError::InsufficientStorage(format!(
                "the server's data folder has {} MiB free, below its floor of {} MiB \
                 (--min-free-mb); delete finished jobs (DELETE /v1/jobs/{{id}}?purge=true) or unused \
                 objects",
                free >> 20,
                self.config.min_free_bytes >> 20
            )));
        }
        Ok(())
    }
}

/// Free bytes (for unprivileged users) of the file system holding `dir`.
fn free_bytes(dir: &Path) -> std::io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a NUL-terminated path and `st` a valid out-pointer for the call.
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(st.f_bavail as u64 * st.f_frsize as u64)
}
