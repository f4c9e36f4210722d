//! The error of `assets fetch`: what failed, naming the URL, the file, the JSON field or the zip entry.
//! OS and transport errors are part of the message (not a `source`), as in `commands::error`.

use std::path::PathBuf;

use crate::util::io_at::IoAt;

#[derive(Debug, thiserror::Error)]
pub enum FetchError {
    /// The request could not be sent or its response could not be read (DNS, TLS, connection, timeout).
    #[error("GET {url}: {message}")]
    Http { url: String, message: String },
    /// The server answered with a status that is not a success.
    #[error("GET {url}: HTTP status {status}")]
    Status { url: String, status: u16 },
    /// A body longer than allowed: a JSON document over the cap, or a download over its announced size.
    #[error("GET {url}: the body is over {limit} bytes ({what})")]
    TooLarge {
        url: String,
        limit: u64,
        what: &'static str,
    },
    /// A JSON document that is not what the API documents; `path` is the JSON path of the field.
    #[error("GET {url}: unexpected JSON at {path}: {message}")]
    Json {
        url: String,
        path: String,
        message: String,
    },
    /// A value the API gave that cannot be used as given (an id that is no file name, a URL that is no
    /// http(s) URL, an md5 that is no hex digest).
    #[error("{source_name} asset {id}: {field} {message}")]
    BadValue {
        source_name: &'static str,
        id: String,
        field: &'static str,
        message: String,
    },
    /// A range response that does not continue the partial file.
    #[error("GET {url}: {message}")]
    Range { url: String, message: String },
    /// The connection ended before the announced size arrived; the `.part` file is kept for a rerun.
    #[error("GET {url}: the download ended after {got} of {expected} bytes (rerun to resume {})", part.display())]
    Truncated {
        url: String,
        part: PathBuf,
        got: u64,
        expected: u64,
    },
    /// A downloaded file whose md5 is not the one the API published; nothing is left behind.
    #[error("{}: md5 {actual} differs from the published {expected} (from {url}); the download was removed", file.display())]
    Checksum {
        file: PathBuf,
        url: String,
        expected: String,
        actual: String,
    },
    /// A downloaded file whose size is not the one the API published; nothing is left behind.
    #[error("{}: {actual} bytes, the API announced {expected} (from {url}); the download was removed", file.display())]
    Size {
        file: PathBuf,
        url: String,
        expected: u64,
        actual: u64,
    },
    /// A zip that does not unpack: not a zip, a failed CRC, an unsupported method, a limit reached.
    #[error("zip {url}{}: {message}", entry.as_ref().map(|e| format!(", entry {e:?}")).unwrap_or_default())]
    Zip {
        url: String,
        entry: Option<String>,
        message: String,
    },
    /// A file operation failed.
    #[error(transparent)]
    Io(#[from] IoAt),
    /// A flag value that cannot be used.
    #[error("{flag} {message}")]
    Argument { flag: &'static str, message: String },
    /// Some assets failed (each was reported); the others are complete.
    #[error("{failed} of {total} asset(s) failed (each is reported above); rerun to retry them")]
    Incomplete { failed: usize, total: usize },
}

pub type Result<T> = std::result::Result<T, FetchError>;

/// Names the operation and the path of an I/O result's error.
pub(crate) trait IoContext<T> {
    fn at(self, action: &'static str, path: &std::path::Path) -> Result<T>;
}

impl<T> IoContext<T> for std::io::Result<T> {
    fn at(self, action: &'static str, path: &std::path::Path) -> Result<T> {
        self.map_err(|source| FetchError::Io(IoAt::new(action, path, source)))
    }
}
