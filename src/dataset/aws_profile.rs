//! The AWS shared configuration files for `s3://` outputs: `~/.aws/credentials` and `~/.aws/config`
//! (or `AWS_SHARED_CREDENTIALS_FILE` / `AWS_CONFIG_FILE`), profile `AWS_PROFILE` or `default`, as the
//! AWS CLI and boto3 read them. `object_store` reads the environment but not these files, so this
//! fills in what the environment leaves out: keys (`aws_access_key_id`, `aws_secret_access_key`,
//! `aws_session_token`) when `AWS_ACCESS_KEY_ID` is unset, `region` when `AWS_REGION` and
//! `AWS_DEFAULT_REGION` are unset, `endpoint_url` when `AWS_ENDPOINT` and `AWS_ENDPOINT_URL` are unset.
//! Values never appear in an error: a bad line is named by file and line number only.

use object_store::aws::AmazonS3ConfigKey;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The most bytes a shared config file may have.
const LIMIT: u64 = 1 << 20;

/// The settings the profile adds, from the process environment and the files it names.
pub fn profile_settings() -> Result<Vec<(AmazonS3ConfigKey, String)>, String> {
    settings_from(|k| std::env::var(k).ok().filter(|v| !v.is_empty()))
}

fn home_file(env: &dyn Fn(&str) -> Option<String>, var: &str, name: &str) -> Option<PathBuf> {
    env(var)
        .map(PathBuf::from)
        .or_else(|| env("HOME").map(|h| Path::new(&h).join(".aws").join(name)))
}

/// [`profile_settings`] with the environment given (tests).
fn settings_from(
    env: impl Fn(&str) -> Option<String>,
) -> Result<Vec<(AmazonS3ConfigKey, String)>, String> {
    let named = env("AWS_PROFILE");
    let profile = named.clone().unwrap_or_else(|| "default".to_string());
    let mut found = false;
    let mut out = Vec::new();
    if let Some(p) = home_file(&env, "AWS_SHARED_CREDENTIALS_FILE", "credentials") {
        if let Some(sections) = read_ini(&p)? {
            if let Some(s) = sections.get(&profile) {
                found = true;
                if env("AWS_ACCESS_KEY_ID").is_none() {
                    for (key, k) in [
                        ("aws_access_key_id", AmazonS3ConfigKey::AccessKeyId),
                        ("aws_secret_access_key", AmazonS3ConfigKey::SecretAccessKey),
                        ("aws_session_token", AmazonS3ConfigKey::Token),
                    ] {
                        if let Some(v) = s.get(key) {
                            out.push((k, v.clone()));
                        }
                    }
                }
            }
        }
    }
    if let Some(p) = home_file(&env, "AWS_CONFIG_FILE", "config") {
        if let Some(sections) = read_ini(&p)? {
            let section = if profile == "default" {
                "default".to_string()
            } else {
                format!("profile {profile}")
            };
            if let Some(s) = sections.get(&section) {
                found = true;
                if env("AWS_REGION").is_none() && env("AWS_DEFAULT_REGION").is_none() {
                    if let Some(v) = s.get("region") {
                        out.push((AmazonS3ConfigKey::Region, v.clone()));
                    }
                }
                if env("AWS_ENDPOINT").is_none() && env("AWS_ENDPOINT_URL").is_none() {
                    if let Some(v) = s.get("endpoint_url") {
                        out.push((AmazonS3ConfigKey::Endpoint, v.clone()));
                    }
                }
            }
        }
    }
    if let (Some(name), false) = (named, found) {
        return Err(format!(
            "AWS_PROFILE={name}: no such profile in the shared credentials or config file"
        ));
    }
    Ok(out)
}

type Sections = BTreeMap<String, BTreeMap<String, String>>;

/// An INI file's sections (`[name]`, `key = value`, `#`/`;` comments); `None` when there is no file.
fn read_ini(path: &Path) -> Result<Option<Sections>, String> {
    use crate::util::bounded_file::{open_regular, read_regular};
    let read = open_regular(path).and_then(|(_, len)| {
        if len > LIMIT {
            Err(std::io::Error::other(format!(
                "{len} bytes, more than {LIMIT}"
            )))
        } else {
            read_regular(path)
        }
    });
    let bytes = match read {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let text =
        String::from_utf8(bytes).map_err(|_| format!("{}: not UTF-8 text", path.display()))?;
    let mut sections = Sections::new();
    let mut current: Option<String> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            let name = name.trim().to_string();
            sections.entry(name.clone()).or_default();
            current = Some(name);
            continue;
        }
        let (Some(section), Some((k, v))) = (&current, line.split_once('=')) else {
            return Err(format!(
                "{} line {}: expected [section] or key = value",
                path.display(),
                i + 1
            ));
        };
        sections
            .get_mut(section)
            .expect("section inserted")
            .insert(k.trim().to_string(), v.trim().to_string());
    }
    Ok(Some(sections))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_profile_fills_in_what_the_environment_lacks() {
        let dir = tempfile::tempdir().unwrap();
        let aws = dir.path().join(".aws");
        std::fs::create_dir(&aws).unwrap();
        std::fs::write(
            aws.join("credentials"),
            "[default]\naws_access_key_id = AKD\naws_secret_access_key = SD\n\n[ci]\n# a comment\naws_access_key_id=AKC\naws_secret_access_key = SC\naws_session_token = TC\n",
        )
        .unwrap();
        std::fs::write(
            aws.join("config"),
            "[default]\nregion = eu-west-1\n[profile ci]\nregion = us-east-2\nendpoint_url = http://127.0.0.1:9000\n",
        )
        .unwrap();
        let home = dir.path().to_string_lossy().into_owned();
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            let home = home.clone();
            move |k: &str| {
                if k == "HOME" {
                    return Some(home.clone());
                }
                pairs
                    .iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        let get = |s: &[(AmazonS3ConfigKey, String)], key: AmazonS3ConfigKey| {
            s.iter().find(|(k, _)| *k == key).map(|(_, v)| v.clone())
        };
        let d = settings_from(env(&[])).unwrap();
        assert_eq!(
            get(&d, AmazonS3ConfigKey::AccessKeyId).as_deref(),
            Some("AKD")
        );
        assert_eq!(
            get(&d, AmazonS3ConfigKey::Region).as_deref(),
            Some("eu-west-1")
        );
        let ci = settings_from(env(&[("AWS_PROFILE", "ci")])).unwrap();
        assert_eq!(get(&ci, AmazonS3ConfigKey::Token).as_deref(), Some("TC"));
        assert_eq!(
            get(&ci, AmazonS3ConfigKey::Endpoint).as_deref(),
            Some("http://127.0.0.1:9000")
        );
        // The environment wins: keys and region set there are not taken from the files.
        let e = settings_from(env(&[("AWS_ACCESS_KEY_ID", "X"), ("AWS_REGION", "r")])).unwrap();
        assert!(e.is_empty(), "{e:?}");
        let missing = settings_from(env(&[("AWS_PROFILE", "nope")])).unwrap_err();
        assert!(missing.contains("AWS_PROFILE=nope"), "{missing}");
        std::fs::write(aws.join("config"), "[default]\nregion eu\n").unwrap();
        let bad = settings_from(env(&[])).unwrap_err();
        assert!(
            bad.ends_with("config line 2: expected [section] or key = value"),
            "{bad}"
        );
    }
}
