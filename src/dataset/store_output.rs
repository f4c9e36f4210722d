//! An object store as a job's output (DESIGN section 10): the connection and the few operations the
//! shard publisher needs, over the `object_store` crate (S3 and S3-compatible servers tested here;
//! Google Cloud Storage and Azure built from the same crate, not tested here).
//!
//! - **Credentials** come from each store's own environment (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`,
//!   `AWS_SESSION_TOKEN`, `AWS_REGION`, `AWS_ENDPOINT`, `AWS_ALLOW_HTTP`, web identity and instance
//!   metadata; `GOOGLE_*`; `AZURE_*`), and for S3 also from the shared `~/.aws/credentials` and
//!   `~/.aws/config` files of `AWS_PROFILE` when the environment has no key ((`dataset::aws_profile`)). They
//!   are never read from the spec, and no message here contains them: errors show the object's URL and
//!   the store's reason.
//! - **Retries**: throttling (429) and server errors (5xx) are retried with exponential backoff
//!   (100 ms doubling to 15 s), at most `VAPO_STORE_MAX_RETRIES` times (10) within
//!   `VAPO_STORE_RETRY_TIMEOUT_S` seconds (180).
//! - **Uploads** stream a local file: one PUT up to the part size, else a multipart upload in parts of
//!   [`PART_SIZE`] (`VAPO_STORE_PART_MIB`, 5 to 16) with at most two parts in flight, so memory stays bounded whatever the file's size.
//!   A failed multipart upload is aborted. Every object carries its sha256 as user metadata
//!   (`x-amz-meta-sha256`), which [`StoreOutput::head`] reads back for verification.
//! - **Create-only** writes use the store's conditional put (`If-None-Match: *`).
//! - Objects read back (manifests, `job.json`) are refused above a size limit before their bytes are
//!   fetched, and read with the limit enforced.

use crate::dataset::output_url::{StoreScheme, StoreUrl};
use futures::StreamExt;
use object_store::path::Path as StorePath;
use object_store::{
    Attribute, Attributes, GetOptions, ObjectStore, ObjectStoreExt, PutMode, PutMultipartOptions,
    PutOptions, PutPayload, WriteMultipart,
};
use std::io::Read;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The multipart part size: 8 MiB, or `VAPO_STORE_PART_MIB` in 5..=16 (S3's minimum part is 5 MiB).
pub const PART_SIZE: usize = 8 << 20;

/// `VAPO_STORE_PART_MIB`, checked.
fn part_size() -> Result<usize, StoreError> {
    const NAME: &str = "VAPO_STORE_PART_MIB";
    match env_u64(NAME)? {
        None => Ok(PART_SIZE),
        Some(m @ 5..=16) => Ok((m as usize) << 20),
        Some(m) => Err(StoreError::Environment {
            name: NAME,
            value: format!("{m} (expected 5 to 16)"),
        }),
    }
}

/// The user-metadata key of an object's sha256.
const SHA256_KEY: &str = "sha256";

/// What went wrong with an object store; every message names the URL or object.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{url}: the store cannot be configured: {message}; check {hint}")]
    Config {
        url: String,
        message: String,
        hint: &'static str,
    },
    #[error("{url}: the store refused access ({message}); check the bucket's name and {hint}")]
    Access {
        url: String,
        message: String,
        hint: &'static str,
    },
    #[error("{url}: no such bucket ({message})")]
    NoBucket { url: String, message: String },
    #[error(
        "{url}: the store did not answer ({message}); check AWS_ENDPOINT (or the store's address) and \
         the network"
    )]
    Unreachable { url: String, message: String },
    #[error("{action} {object}: {message}")]
    Request {
        action: &'static str,
        object: String,
        message: String,
    },
    #[error("{object}: {size} bytes, more than the {limit} this reader accepts")]
    TooLarge {
        object: String,
        size: u64,
        limit: u64,
    },
    #[error("{}: {error}", path.display())]
    Local {
        path: std::path::PathBuf,
        error: std::io::Error,
    },
    #[error("{name}: '{value}' is not a usable value")]
    Environment { name: &'static str, value: String },
}

/// Whether a create-only write created the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Created {
    Yes,
    /// The object was there already; it was not touched.
    AlreadyExists,
}

/// An object's size and, when it carries one, its sha256.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectInfo {
    pub size: u64,
    pub sha256: Option<String>,
}

/// A job's output location in an object store.
pub struct StoreOutput {
    url: StoreUrl,
    store: Arc<dyn ObjectStore>,
    runtime: tokio::runtime::Runtime,
    /// `VAPO_FAULT_KILL_AFTER_PARTS=k` (tests of resume): SIGKILL after k multipart parts are stored.
    kill_after_parts: Option<u64>,
    parts: AtomicU64,
    part_size: usize,
}

fn env_u64(name: &'static str) -> Result<Option<u64>, StoreError> {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse::<u64>()
            .map(Some)
            .map_err(|_| StoreError::Environment { name, value: v }),
        Err(_) => Ok(None),
    }
}

/// The retry policy (module documentation).
fn retry_config() -> Result<object_store::RetryConfig, StoreError> {
    Ok(object_store::RetryConfig {
        backoff: object_store::BackoffConfig {
            init_backoff: Duration::from_millis(100),
            max_backoff: Duration::from_secs(15),
            base: 2.0,
        },
        max_retries: env_u64("VAPO_STORE_MAX_RETRIES")?.unwrap_or(10) as usize,
        retry_timeout: Duration::from_secs(env_u64("VAPO_STORE_RETRY_TIMEOUT_S")?.unwrap_or(180)),
    })
}

/// The store of `url`, configured from the environment.
fn build_store(url: &StoreUrl) -> Result<Arc<dyn ObjectStore>, StoreError> {
    // reqwest's rustls has no provider of its own here: ring, as for `assets fetch` (aws-lc-rs needs a
    // large C build). rustls deprecates ring's provider only for lacking post-quantum key exchange.
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
    let retry = retry_config()?;
    let base = format!("{}://{}", url.scheme.name(), url.bucket);
    let config = |e: object_store::Error| StoreError::Config {
        url: url.to_string(),
        message: e.to_string(),
        hint: credentials_hint(url.scheme),
    };
    let store: Arc<dyn ObjectStore> = match url.scheme {
        StoreScheme::S3 => {
            let mut b = object_store::aws::AmazonS3Builder::from_env()
                .with_url(base)
                .with_retry(retry);
            for (key, value) in
                crate::dataset::aws_profile::profile_settings().map_err(|message| {
                    StoreError::Config {
                        url: url.to_string(),
                        message,
                        hint: credentials_hint(url.scheme),
                    }
                })?
            {
                b = b.with_config(key, value);
            }
            Arc::new(b.build().map_err(config)?)
        }
        StoreScheme::Gcs => Arc::new(
            object_store::gcp::GoogleCloudStorageBuilder::from_env()
                .with_url(base)
                .with_retry(retry)
                .build()
                .map_err(config)?,
        ),
        StoreScheme::Azure => Arc::new(
            object_store::azure::MicrosoftAzureBuilder::from_env()
                .with_url(base)
                .with_retry(retry)
                .build()
                .map_err(config)?,
        ),
    };
    Ok(store)
}

/// Where a store's credentials come from, for messages.
fn credentials_hint(scheme: StoreScheme) -> &'static str {
    match scheme {
        StoreScheme::S3 => {
            "the credentials in the environment (AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, or \
             AWS_PROFILE; AWS_REGION; AWS_ENDPOINT for an S3-compatible store)"
        }
        StoreScheme::Gcs => {
            "the credentials in the environment (GOOGLE_APPLICATION_CREDENTIALS or \
             GOOGLE_SERVICE_ACCOUNT)"
        }
        StoreScheme::Azure => {
            "the credentials in the environment (AZURE_STORAGE_ACCOUNT_NAME with \
             AZURE_STORAGE_ACCOUNT_KEY or AZURE_STORAGE_SAS_KEY)"
        }
    }
}

impl StoreOutput {
    /// Connects to `url` and checks, with one listing of `manifests/`, that the bucket exists and the
    /// credentials are accepted; nothing is written.
    pub fn connect(url: &StoreUrl) -> Result<StoreOutput, StoreError> {
        let store = build_store(url)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("vapo-store")
            .enable_all()
            .build()
            .map_err(|error| StoreError::Local {
                path: "tokio runtime".into(),
                error,
            })?;
        let out = StoreOutput {
            url: url.clone(),
            store,
            runtime,
            kill_after_parts: env_u64("VAPO_FAULT_KILL_AFTER_PARTS")?,
            parts: AtomicU64::new(0),
            part_size: part_size()?,
        };
        out.check_access()?;
        Ok(out)
    }

    pub fn url(&self) -> &StoreUrl {
        &self.url
    }

    fn path(&self, rel: &str) -> StorePath {
        StorePath::from(self.url.key(rel))
    }

    /// `s3://bucket/prefix/rel`.
    pub fn shown(&self, rel: &str) -> String {
        self.url.object_url(rel)
    }

    fn request(&self, action: &'static str, rel: &str, e: object_store::Error) -> StoreError {
        StoreError::Request {
            action,
            object: self.shown(rel),
            message: reason(&e),
        }
    }

    fn check_access(&self) -> Result<(), StoreError> {
        let prefix = self.path("manifests");
        let r = self
            .runtime
            .block_on(self.store.list_with_delimiter(Some(&prefix)));
        let Err(e) = r else { return Ok(()) };
        let url = self.url.to_string();
        let message = reason(&e);
        let raw = e.to_string();
        // S3 answers a listing of a missing bucket with 404 `NoSuchBucket` (a generic error).
        if matches!(e, object_store::Error::NotFound { .. })
            || raw.contains("NoSuchBucket")
            || raw.contains("ContainerNotFound")
        {
            Err(StoreError::NoBucket { url, message })
        } else if matches!(
            e,
            object_store::Error::PermissionDenied { .. }
                | object_store::Error::Unauthenticated { .. }
        ) || raw.contains("status code: 401")
            || raw.contains("status code: 403")
            || raw.contains("credential")
        {
            Err(StoreError::Access {
                url,
                message,
                hint: credentials_hint(self.url.scheme),
            })
        } else {
            Err(StoreError::Unreachable { url, message })
        }
    }

    /// The object `rel` (at most `limit` bytes), or `None` when it does not exist.
    pub fn get(&self, rel: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError> {
        let path = self.path(rel);
        self.runtime.block_on(async {
            let r = match self.store.get(&path).await {
                Ok(r) => r,
                Err(object_store::Error::NotFound { .. }) => return Ok(None),
                Err(e) => return Err(self.request("reading", rel, e)),
            };
            if r.meta.size > limit {
                return Err(StoreError::TooLarge {
                    object: self.shown(rel),
                    size: r.meta.size,
                    limit,
                });
            }
            let mut bytes = Vec::with_capacity(r.meta.size as usize);
            let mut stream = r.into_stream();
            while let Some(chunk) = stream.next().await {
                let chunk = chunk.map_err(|e| self.request("reading", rel, e))?;
                if bytes.len() as u64 + chunk.len() as u64 > limit {
                    return Err(StoreError::TooLarge {
                        object: self.shown(rel),
                        size: bytes.len() as u64 + chunk.len() as u64,
                        limit,
                    });
                }
                bytes.extend_from_slice(&chunk);
            }
            Ok(Some(bytes))
        })
    }

    /// The size and sha256 metadata of `rel`, or `None` when it does not exist.
    pub fn head(&self, rel: &str) -> Result<Option<ObjectInfo>, StoreError> {
        self.runtime.block_on(self.head_async(rel))
    }

    async fn head_async(&self, rel: &str) -> Result<Option<ObjectInfo>, StoreError> {
        let opts = GetOptions {
            head: true,
            ..GetOptions::default()
        };
        match self.store.get_opts(&self.path(rel), opts).await {
            Ok(r) => Ok(Some(ObjectInfo {
                size: r.meta.size,
                sha256: r
                    .attributes
                    .get(&Attribute::Metadata(SHA256_KEY.into()))
                    .map(|v| v.to_string()),
            })),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(self.request("checking", rel, e)),
        }
    }

    /// [`StoreOutput::head`] of many objects, at most 64 requests at once, in the order given.
    pub fn head_many(&self, rels: &[String]) -> Result<Vec<Option<ObjectInfo>>, StoreError> {
        self.runtime
            .block_on(
                futures::stream::iter(rels.iter().map(|r| self.head_async(r)))
                    .buffered(64)
                    .collect::<Vec<_>>(),
            )
            .into_iter()
            .collect()
    }

    fn attributes(sha256: &str) -> Attributes {
        Attributes::from_iter([(Attribute::Metadata(SHA256_KEY.into()), sha256.to_string())])
    }

    /// Writes `bytes` to `rel` only where no object is (conditional create).
    pub fn put_create(
        &self,
        rel: &str,
        bytes: Vec<u8>,
        sha256: &str,
    ) -> Result<Created, StoreError> {
        let opts = PutOptions {
            mode: PutMode::Create,
            attributes: Self::attributes(sha256),
            ..PutOptions::default()
        };
        let r = self.runtime.block_on(self.store.put_opts(
            &self.path(rel),
            PutPayload::from(bytes),
            opts,
        ));
        match r {
            Ok(_) => Ok(Created::Yes),
            Err(object_store::Error::AlreadyExists { .. })
            | Err(object_store::Error::Precondition { .. }) => Ok(Created::AlreadyExists),
            Err(e) => Err(self.request("creating", rel, e)),
        }
    }

    /// Writes `bytes` to `rel`, replacing what is there.
    pub fn put(&self, rel: &str, bytes: Vec<u8>, sha256: &str) -> Result<(), StoreError> {
        let opts = PutOptions {
            attributes: Self::attributes(sha256),
            ..PutOptions::default()
        };
        self.runtime
            .block_on(
                self.store
                    .put_opts(&self.path(rel), PutPayload::from(bytes), opts),
            )
            .map(|_| ())
            .map_err(|e| self.request("writing", rel, e))
    }

    /// Uploads the local file `local` (its sha256 known) to `rel`, replacing what is there.
    pub fn upload_file(&self, rel: &str, local: &Path, sha256: &str) -> Result<(), StoreError> {
        self.runtime.block_on(self.upload_async(rel, local, sha256))
    }

    /// Uploads many `(rel, local file, sha256)`, at most 8 at once; stops at the first failure.
    pub fn upload_files(
        &self,
        files: &[(String, std::path::PathBuf, String)],
    ) -> Result<(), StoreError> {
        self.runtime.block_on(async {
            let mut s = futures::stream::iter(
                files
                    .iter()
                    .map(|(rel, local, sha)| self.upload_async(rel, local, sha)),
            )
            .buffer_unordered(8);
            while let Some(r) = s.next().await {
                r?;
            }
            Ok(())
        })
    }

    async fn upload_async(&self, rel: &str, local: &Path, sha256: &str) -> Result<(), StoreError> {
        let local_err = |error| StoreError::Local {
            path: local.to_path_buf(),
            error,
        };
        let mut file = std::fs::File::open(local).map_err(local_err)?;
        let size = file.metadata().map_err(local_err)?.len();
        if size <= self.part_size as u64 {
            let mut bytes = Vec::with_capacity(size as usize);
            file.read_to_end(&mut bytes).map_err(local_err)?;
            let opts = PutOptions {
                attributes: Self::attributes(sha256),
                ..PutOptions::default()
            };
            return self
                .store
                .put_opts(&self.path(rel), PutPayload::from(bytes), opts)
                .await
                .map(|_| ())
                .map_err(|e| self.request("uploading", rel, e));
        }
        let opts = PutMultipartOptions {
            attributes: Self::attributes(sha256),
            ..PutMultipartOptions::default()
        };
        let upload = self
            .store
            .put_multipart_opts(&self.path(rel), opts)
            .await
            .map_err(|e| self.request("starting the upload of", rel, e))?;
        let mut w = WriteMultipart::new_with_chunk_size(upload, self.part_size);
        let r = self.stream_parts(&mut w, &mut file, size).await;
        match r {
            Ok(()) => w
                .finish()
                .await
                .map(|_| ())
                .map_err(|e| self.request("completing the upload of", rel, e)),
            Err(e) => {
                // Not left for a lifecycle rule: the parts stored so far are deleted now.
                let _ = w.abort().await;
                Err(match e {
                    PartError::Local(error) => local_err(error),
                    PartError::Store(e) => self.request("uploading", rel, e),
                })
            }
        }
    }

    /// Feeds `file` into `w` in 1 MiB reads, with at most two parts in flight.
    async fn stream_parts(
        &self,
        w: &mut WriteMultipart,
        file: &mut std::fs::File,
        size: u64,
    ) -> Result<(), PartError> {
        let mut buf = vec![0u8; 1 << 20];
        let mut sent = 0u64;
        loop {
            let n = file.read(&mut buf).map_err(PartError::Local)?;
            if n == 0 {
                return Ok(());
            }
            w.wait_for_capacity(2).await.map_err(PartError::Store)?;
            w.write(&buf[..n]);
            let part = self.part_size as u64;
            let before = sent / part;
            sent += n as u64;
            if sent / part > before && sent < size {
                self.part_stored(w).await?;
            }
        }
    }

    /// Counts a full part; the resume tests' hook kills the process after `k` of them are stored.
    async fn part_stored(&self, w: &mut WriteMultipart) -> Result<(), PartError> {
        let k = self.parts.fetch_add(1, Ordering::SeqCst) + 1;
        if self.kill_after_parts.is_some_and(|limit| k >= limit) {
            w.wait_for_capacity(0).await.map_err(PartError::Store)?;
            eprintln!("VAPO_FAULT_KILL_AFTER_PARTS={k}: SIGKILL with a multipart upload open");
            // SAFETY: sends a signal to this process; no memory is touched.
            unsafe {
                libc::kill(libc::getpid(), libc::SIGKILL);
            }
        }
        Ok(())
    }

    /// Deletes `rel` (absent is fine).
    pub fn delete(&self, rel: &str) -> Result<(), StoreError> {
        match self.runtime.block_on(self.store.delete(&self.path(rel))) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(self.request("deleting", rel, e)),
        }
    }

    /// The objects under `rel_prefix/` (paths relative to the output root) with their sizes.
    pub fn list(&self, rel_prefix: &str) -> Result<Vec<(String, u64)>, StoreError> {
        let prefix = self.path(rel_prefix);
        let root = if self.url.prefix.is_empty() {
            String::new()
        } else {
            format!("{}/", self.url.prefix)
        };
        self.runtime.block_on(async {
            let mut out = Vec::new();
            let mut s = self.store.list(Some(&prefix));
            while let Some(m) = s.next().await {
                let m = m.map_err(|e| self.request("listing", rel_prefix, e))?;
                let key = m.location.to_string();
                if let Some(rel) = key.strip_prefix(&root) {
                    out.push((rel.to_string(), m.size));
                }
            }
            out.sort();
            Ok(out)
        })
    }
}

/// An object-store error for a message: the request and status as `object_store` gives them, with an
/// XML error body cut to its `Code` and `Message`.
fn reason(e: &object_store::Error) -> String {
    let s = e.to_string();
    let Some(start) = s.find("<?xml").or_else(|| s.find("<Error>")) else {
        return s;
    };
    let between = |open: &str, close: &str| {
        let i = s.find(open)? + open.len();
        let j = s[i..].find(close)? + i;
        Some(s[i..j].to_string())
    };
    let head = s[..start].trim_end_matches([' ', ':', '\n']);
    let code = between("<Code>", "</Code>").unwrap_or_default();
    let message = between("<Message>", "</Message>").unwrap_or_default();
    let tail = s
        .rfind("</Error>")
        .map_or("", |i| &s[i + "</Error>".len()..]);
    format!("{head}: {code}: {message}{tail}")
}

enum PartError {
    Local(std::io::Error),
    Store(object_store::Error),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_xml_error_body_is_cut_to_its_code_and_message() {
        let e = object_store::Error::Generic {
            store: "S3",
            source:
                "Error performing GET http://h/b in 6ms - Server returned non-2xx status code: \
                     404 Not Found: <?xml version=\"1.0\"?>\n<Error><Code>NoSuchBucket</Code>\
                     <Message>The specified bucket does not exist</Message><RequestId>x</RequestId>\
                     </Error>"
                    .into(),
        };
        assert_eq!(
            reason(&e),
            "Generic S3 error: Error performing GET http://h/b in 6ms - Server returned non-2xx \
             status code: 404 Not Found: NoSuchBucket: The specified bucket does not exist"
        );
        let plain = object_store::Error::Generic {
            store: "S3",
            source: "HTTP error: error sending request".into(),
        };
        assert_eq!(
            reason(&plain),
            "Generic S3 error: HTTP error: error sending request"
        );
    }
}
