//! Poly Haven's public API (<https://api.polyhaven.com>, documented by its OpenAPI file `swagger.yml`
//! in github.com/Poly-Haven/Public-API): `GET /assets?t=hdris` is an object keyed by asset id (with
//! `type` 0 for HDRIs), and `GET /files/{id}` a tree `hdri.<resolution>.<format>` of
//! `{url, md5, size}`. An HDRI is fetched as `DIR/hdri/<id>.exr` where the resolution has an EXR, else
//! as `.hdr`, and is verified against the published md5 and size.

use crate::assets::fetch::download::{download_checked, Download};
use crate::assets::fetch::error::{FetchError, IoContext, Result};
use crate::assets::fetch::http::{is_http_url, Client};
use crate::assets::fetch::manifest::{FileEntry, LICENSE};
use crate::assets::fetch::verify::{digests, is_hex};
use crate::assets::fetch::{Fetcher, Outcome, Resolution};
use serde::Deserialize;
use std::collections::BTreeMap;

pub const SOURCE: &str = "polyhaven";
pub const DEFAULT_API: &str = "https://api.polyhaven.com";
/// The formats taken, in order of preference.
const FORMATS: [&str; 2] = ["exr", "hdr"];

/// An entry of `/assets`: only its type is read.
#[derive(Deserialize)]
struct Listed {
    #[serde(rename = "type")]
    kind: Option<u64>,
}

/// `/files/{id}` of an HDRI: only the `hdri` tree is read (backplates, tonemapped, colorchart are not).
#[derive(Deserialize)]
struct Files {
    #[serde(default)]
    hdri: BTreeMap<String, BTreeMap<String, serde_json::Value>>,
}

/// A file of the tree (the schema's `file`).
#[derive(Deserialize)]
struct PublishedFile {
    url: String,
    md5: String,
    size: u64,
}

/// The file chosen for one HDRI.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HdriChoice {
    pub id: String,
    /// `exr` or `hdr`.
    pub format: &'static str,
    pub url: String,
    pub md5: String,
    pub size: u64,
}

/// The ids of every HDRI, sorted (the selection order: the first N that offer the resolution).
pub fn list_hdri_ids(client: &Client, api: &str) -> Result<Vec<String>> {
    let url = format!("{}/assets?t=hdris", api.trim_end_matches('/'));
    let listed: BTreeMap<String, Listed> = client.get_json(&url)?;
    Ok(listed
        .into_iter()
        .filter(|(_, a)| a.kind.is_none_or(|k| k == 0))
        .map(|(id, _)| id)
        .collect())
}

/// The EXR of `id` at `res` if the API offers one, else its HDR; `None` when it offers neither.
pub fn choose(
    client: &Client,
    api: &str,
    id: &str,
    res: Resolution,
    max_size: u64,
) -> Result<Option<HdriChoice>> {
    let url = format!("{}/files/{id}", api.trim_end_matches('/'));
    let files: Files = client.get_json(&url)?;
    let key = res.polyhaven();
    let Some(formats) = files.hdri.get(&key) else {
        return Ok(None);
    };
    let Some((format, value)) = FORMATS
        .iter()
        .find_map(|f| formats.get(*f).map(|v| (*f, v)))
    else {
        return Ok(None);
    };
    let file: PublishedFile =
        serde_path_to_error::deserialize(value.clone()).map_err(|e| FetchError::Json {
            url: url.clone(),
            path: format!("hdri.{key}.{format}.{}", e.path()),
            message: e.into_inner().to_string(),
        })?;
    let bad = |field: &'static str, message: String| FetchError::BadValue {
        source_name: "Poly Haven",
        id: id.to_string(),
        field,
        message,
    };
    if !is_http_url(&file.url) {
        return Err(bad("url", format!("{:?} is not an http(s) URL", file.url)));
    }
    if !is_hex(&file.md5, 32) {
        return Err(bad("md5", format!("{:?} is not an md5 digest", file.md5)));
    }
    if file.size == 0 || file.size > max_size {
        return Err(bad(
            "size",
            format!("{} is not within 1..={max_size} bytes", file.size),
        ));
    }
    Ok(Some(HdriChoice {
        id: id.to_string(),
        format,
        url: file.url,
        md5: file.md5.to_ascii_lowercase(),
        size: file.size,
    }))
}

/// Makes `DIR/hdri/<id>.<format>` complete and verified: kept when its md5 and size are the published
/// ones, else downloaded (resuming `<id>.<format>.part`), checked and renamed into place.
pub fn fetch_hdri(f: &mut Fetcher, c: &HdriChoice) -> Result<Outcome> {
    let rel = format!("hdri/{}.{}", c.id, c.format);
    let file = f.out.join(&rel);
    let part = f.out.join(format!("{rel}.part"));
    let entry = |sha256: String| FileEntry {
        path: rel.clone(),
        size: c.size,
        sha256,
        source: SOURCE.to_string(),
        asset: c.id.clone(),
        url: c.url.clone(),
        md5: Some(c.md5.clone()),
        zip_entry: None,
        zip_size: None,
        license: LICENSE.to_string(),
        page: format!("https://polyhaven.com/a/{}", c.id),
    };
    if file.is_file() {
        let d = digests(&file)?;
        if d.md5 == c.md5 && d.size == c.size {
            f.commit(SOURCE, &c.id, vec![entry(d.sha256)])?;
            return Ok(Outcome::Complete);
        }
    }
    let mut sha256 = String::new();
    let transferred = download_checked(
        &f.client,
        &Download {
            url: &c.url,
            part: &part,
            file: &file,
            size: c.size,
            label: &format!("hdri {}", c.id),
        },
        &mut |p| {
            let d = digests(p)?;
            if d.md5 != c.md5 {
                return Err(FetchError::Checksum {
                    file: file.clone(),
                    url: c.url.clone(),
                    expected: c.md5.clone(),
                    actual: d.md5,
                });
            }
            sha256 = d.sha256;
            Ok(())
        },
    )?;
    std::fs::rename(&part, &file).at("renaming", &part)?;
    f.commit(SOURCE, &c.id, vec![entry(sha256)])?;
    Ok(Outcome::Downloaded(transferred))
}
