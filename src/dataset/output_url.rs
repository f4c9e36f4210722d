//! Where a job's output goes: the `--out` of `render`, `batch` and `demo` (DESIGN section 10).
//!
//! - a plain path, or `file:///absolute/path`: a local folder (the same code path, the same bytes);
//! - `s3://bucket/prefix`, `gs://bucket/prefix`, `az://container/prefix`: an object store through the
//!   `object_store` crate ([`crate::dataset::store_output`]); the prefix may be empty.
//!
//! A URL is checked here, before anything is read or rendered: the scheme, a bucket name, and a prefix
//! of plain segments (no `.`/`..`, no empty segment, no query, fragment or user info, so credentials
//! can never ride in a URL).

use std::path::PathBuf;

/// The object stores an output URL may name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoreScheme {
    /// `s3://`: Amazon S3 and S3-compatible servers (`AWS_ENDPOINT`).
    S3,
    /// `gs://`: Google Cloud Storage (built, not tested here).
    Gcs,
    /// `az://`: Azure Blob Storage (built, not tested here).
    Azure,
}

impl StoreScheme {
    pub fn name(self) -> &'static str {
        match self {
            StoreScheme::S3 => "s3",
            StoreScheme::Gcs => "gs",
            StoreScheme::Azure => "az",
        }
    }
}

/// An object-store location: a bucket (container) and a prefix of `/`-separated segments.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoreUrl {
    pub scheme: StoreScheme,
    pub bucket: String,
    /// Without leading or trailing `/`; empty for the bucket's root.
    pub prefix: String,
}

impl StoreUrl {
    /// The key of `rel` (a path relative to the output root) in the bucket.
    pub fn key(&self, rel: &str) -> String {
        if self.prefix.is_empty() {
            rel.to_string()
        } else {
            format!("{}/{rel}", self.prefix)
        }
    }

    /// `scheme://bucket/prefix/rel`, as messages show an object.
    pub fn object_url(&self, rel: &str) -> String {
        format!("{}://{}/{}", self.scheme.name(), self.bucket, self.key(rel))
    }
}

impl std::fmt::Display for StoreUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}://{}", self.scheme.name(), self.bucket)?;
        if !self.prefix.is_empty() {
            write!(f, "/{}", self.prefix)?;
        }
        Ok(())
    }
}

/// An output: a local folder or an object-store location.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OutputUrl {
    Local(PathBuf),
    Store(StoreUrl),
}

/// Why an `--out` value is not an output.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OutputUrlError {
    #[error(
        "--out {url}: unknown scheme '{scheme}://'; use a folder, file://, s3://, gs:// or az://"
    )]
    UnknownScheme { url: String, scheme: String },
    #[error("--out {url}: {reason}")]
    Malformed { url: String, reason: String },
}

impl OutputUrl {
    /// Parses an `--out` value (see the module documentation).
    pub fn parse(s: &str) -> Result<OutputUrl, OutputUrlError> {
        let Some((scheme, rest)) = s.split_once("://") else {
            return Ok(OutputUrl::Local(PathBuf::from(s)));
        };
        let bad = |reason: &str| OutputUrlError::Malformed {
            url: s.to_string(),
            reason: reason.to_string(),
        };
        let scheme_lc = scheme.to_ascii_lowercase();
        let store = match scheme_lc.as_str() {
            "file" => {
                if !rest.starts_with('/') {
                    return Err(bad(
                        "a file:// URL needs an absolute path (file:///data/out)",
                    ));
                }
                if rest.contains(['?', '#']) {
                    return Err(bad("a file:// URL takes no query or fragment"));
                }
                return Ok(OutputUrl::Local(PathBuf::from(rest)));
            }
            "s3" => StoreScheme::S3,
            "gs" => StoreScheme::Gcs,
            "az" => StoreScheme::Azure,
            _ => {
                return Err(OutputUrlError::UnknownScheme {
                    url: s.to_string(),
                    scheme: scheme.to_string(),
                })
            }
        };
        if rest.contains(['?', '#']) {
            return Err(bad("an output URL takes no query or fragment"));
        }
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        if bucket.contains('@') {
            return Err(bad(
                "credentials never go in the URL; they come from the store's environment (AWS_*)",
            ));
        }
        if bucket.is_empty() {
            return Err(bad("no bucket: expected scheme://bucket/prefix"));
        }
        if !bucket
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b"-._".contains(&b))
            || bucket.len() > 255
        {
            return Err(bad(&format!(
                "bucket '{bucket}': expected lowercase letters, digits, '-', '.' or '_'"
            )));
        }
        let prefix = prefix.trim_end_matches('/');
        if !prefix.is_empty() {
            for seg in prefix.split('/') {
                if seg.is_empty() || seg == "." || seg == ".." {
                    return Err(bad(&format!(
                        "prefix '{prefix}': empty, '.' and '..' segments are not allowed"
                    )));
                }
                if seg.chars().any(|c| c.is_control() || c == '\\') {
                    return Err(bad(&format!(
                        "prefix '{prefix}': control characters and '\\' are not allowed"
                    )));
                }
            }
        }
        Ok(OutputUrl::Store(StoreUrl {
            scheme: store,
            bucket: bucket.to_string(),
            prefix: prefix.to_string(),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_parse_into_folders_and_stores() {
        assert_eq!(
            OutputUrl::parse("out/a").unwrap(),
            OutputUrl::Local("out/a".into())
        );
        assert_eq!(
            OutputUrl::parse("file:///data/x").unwrap(),
            OutputUrl::Local("/data/x".into())
        );
        let OutputUrl::Store(u) = OutputUrl::parse("s3://my-bucket/runs/a/").unwrap() else {
            panic!("a store")
        };
        assert_eq!(u.bucket, "my-bucket");
        assert_eq!(u.prefix, "runs/a");
        assert_eq!(u.key("job.json"), "runs/a/job.json");
        assert_eq!(
            u.object_url("manifests/shard-000000.json"),
            "s3://my-bucket/runs/a/manifests/shard-000000.json"
        );
        assert_eq!(u.to_string(), "s3://my-bucket/runs/a");
        let OutputUrl::Store(root) = OutputUrl::parse("gs://b").unwrap() else {
            panic!("a store")
        };
        assert_eq!((root.scheme, root.key("x")), (StoreScheme::Gcs, "x".into()));
    }

    #[test]
    fn bad_urls_say_what_is_wrong() {
        let e = |s: &str| OutputUrl::parse(s).unwrap_err().to_string();
        assert!(e("ftp://x/y").contains("unknown scheme 'ftp://'"));
        assert!(e("s3:///prefix").contains("no bucket"));
        assert!(e("s3://key:secret@bucket/p").contains("credentials never go in the URL"));
        assert!(e("s3://Bucket/p").contains("lowercase"));
        assert!(e("s3://b/a/../c").contains("'..'"));
        assert!(e("s3://b/a//c").contains("empty"));
        assert!(e("s3://b/a?x=1").contains("no query"));
        assert!(e("file://relative").contains("absolute path"));
    }
}
