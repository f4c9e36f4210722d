//! ambientCG's public API v2 (<https://ambientcg.com/api/v2/full_json>, documented at
//! docs.ambientcg.com): `full_json?type=Material&sort=Alphabet&include=downloadData&limit=&offset=`
//! returns `foundAssets`, each with `assetId` and `downloadFolders.<folder>.downloadFiletypeCategories
//! .zip.downloads[]` of `{downloadLink, fullDownloadPath, fileName, size, attribute}` (`attribute`
//! `1K-JPG`, ...), and `numberOfResults`. The API publishes no checksum: a set is verified by its size
//! and by unpacking its zip (the central directory and each entry's CRC-32), into `DIR/materials/<Id>/`
//! with ambientCG's file names.

use crate::assets::fetch::download::{download_checked, remove_part, Download};
use crate::assets::fetch::error::{IoContext, Result};
use crate::assets::fetch::http::{is_http_url, Client};
use crate::assets::fetch::manifest::{FileEntry, LICENSE};
use crate::assets::fetch::unpack::{unpack, UnpackLimits, UnpackedFile};
use crate::assets::fetch::verify::digests;
use crate::assets::fetch::{valid_id, Fetcher, Note, Outcome, Resolution};
use crate::util::atomic::remove_path;
use serde::Deserialize;
use std::collections::BTreeMap;

pub const SOURCE: &str = "ambientcg";
pub const DEFAULT_API: &str = "https://ambientcg.com/api/v2";
/// Assets per listing request, and the most requests one selection makes.
const PAGE: usize = 100;
const MAX_PAGES: usize = 100;

/// A page of `full_json`; the assets are read one by one, so that one odd entry is skipped alone.
#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Page {
    found_assets: Vec<serde_json::Value>,
    #[serde(default)]
    number_of_results: Option<u64>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Asset {
    asset_id: String,
    #[serde(default)]
    data_type: Option<String>,
    #[serde(default)]
    download_folders: Option<BTreeMap<String, Folder>>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Folder {
    #[serde(default)]
    download_filetype_categories: BTreeMap<String, Category>,
}

#[derive(Deserialize)]
struct Category {
    #[serde(default)]
    downloads: Vec<DownloadEntry>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct DownloadEntry {
    #[serde(default)]
    download_link: Option<String>,
    #[serde(default)]
    full_download_path: Option<String>,
    #[serde(default)]
    size: Option<u64>,
    #[serde(default)]
    attribute: Option<String>,
}

/// The zip chosen for one material.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaterialChoice {
    pub id: String,
    /// `1K-JPG`, ...
    pub attribute: String,
    pub url: String,
    pub size: u64,
}

/// The first `n` materials, in ambientCG's `sort=Alphabet` order, that offer a `<RES>-JPG` zip.
/// Entries that do not parse, or have an id that is no file name, are skipped with a note.
pub fn select(
    client: &Client,
    api: &str,
    n: usize,
    res: Resolution,
    max_size: u64,
    note: &mut dyn FnMut(Note),
) -> Result<Vec<MaterialChoice>> {
    let attribute = res.ambientcg_jpg();
    let mut chosen = Vec::new();
    for page in 0..MAX_PAGES {
        if chosen.len() >= n {
            break;
        }
        let offset = page * PAGE;
        let url = format!(
            "{}/full_json?type=Material&sort=Alphabet&include=downloadData&limit={PAGE}&offset={offset}",
            api.trim_end_matches('/')
        );
        let listing: Page = client.get_json(&url)?;
        let count = listing.found_assets.len();
        for (i, value) in listing.found_assets.into_iter().enumerate() {
            if chosen.len() >= n {
                break;
            }
            let asset: Asset = match serde_path_to_error::deserialize(value) {
                Ok(a) => a,
                Err(e) => {
                    note(Note::Warning(format!(
                        "GET {url}: foundAssets[{i}].{}: {}; skipped",
                        e.path(),
                        e.inner()
                    )));
                    continue;
                }
            };
            match choice_of(&asset, &attribute, max_size) {
                Ok(Some(c)) => chosen.push(c),
                Ok(None) => {}
                Err(message) => note(Note::Warning(format!(
                    "ambientCG asset {:?}: {message}; skipped",
                    asset.asset_id
                ))),
            }
        }
        let seen = (offset + count) as u64;
        if count < PAGE || listing.number_of_results.is_some_and(|total| seen >= total) {
            break;
        }
    }
    Ok(chosen)
}

/// The `attribute` zip of a material, `None` when it has none; `Err` for values that cannot be used.
fn choice_of(
    asset: &Asset,
    attribute: &str,
    max_size: u64,
) -> std::result::Result<Option<MaterialChoice>, String> {
    if asset.data_type.as_deref().is_some_and(|t| t != "Material") {
        return Ok(None);
    }
    let Some(folders) = &asset.download_folders else {
        return Ok(None);
    };
    // The `default` folder first, then the others by name.
    let ordered = folders.get("default").into_iter().chain(
        folders
            .iter()
            .filter(|(k, _)| *k != "default")
            .map(|(_, v)| v),
    );
    let found = ordered
        .filter_map(|folder| folder.download_filetype_categories.get("zip"))
        .flat_map(|c| c.downloads.iter())
        .find(|d| {
            d.attribute
                .as_deref()
                .is_some_and(|a| a.eq_ignore_ascii_case(attribute))
        });
    let Some(d) = found else {
        return Ok(None);
    };
    if !valid_id(&asset.asset_id) {
        return Err("the id is not a plain name (letters, digits, _ and -)".into());
    }
    // `downloadLink` is the one ambientCG asks clients to use (it counts the download and redirects).
    let url = d
        .download_link
        .clone()
        .or_else(|| d.full_download_path.clone())
        .filter(|u| is_http_url(u))
        .ok_or_else(|| format!("the {attribute} zip has no http(s) downloadLink"))?;
    let size = d
        .size
        .filter(|s| (1..=max_size).contains(s))
        .ok_or_else(|| format!("the {attribute} zip's size is missing or over {max_size} bytes"))?;
    Ok(Some(MaterialChoice {
        id: asset.asset_id.clone(),
        attribute: attribute.to_string(),
        url,
        size,
    }))
}

/// Makes `DIR/materials/<Id>/` complete: kept when the manifest lists the same zip for it and every
/// listed file is there with its sha256; else the zip is downloaded (resuming
/// `<Id>_<attribute>.zip.part`), unpacked into a hidden folder that then replaces the set, and removed.
pub fn fetch_material(f: &mut Fetcher, c: &MaterialChoice) -> Result<Outcome> {
    if is_complete(f, c)? {
        return Ok(Outcome::Complete);
    }
    let materials = f.out.join("materials");
    let dir = materials.join(&c.id);
    let zip = materials.join(format!("{}_{}.zip", c.id, c.attribute));
    let part = materials.join(format!("{}_{}.zip.part", c.id, c.attribute));
    let unpacking = materials.join(format!(".{}.unpacking", c.id));
    let limits = UnpackLimits {
        max_entries: 1000,
        max_bytes: (c.size.saturating_mul(16)).max(256 << 20),
    };
    let mut files: Vec<UnpackedFile> = Vec::new();
    let transferred = download_checked(
        &f.client,
        &Download {
            url: &c.url,
            part: &part,
            file: &zip,
            size: c.size,
            label: &format!("material {}", c.id),
        },
        &mut |p| {
            remove_path(&unpacking).at("removing", &unpacking)?;
            match unpack(p, &unpacking, &c.url, limits) {
                Ok(unpacked) => {
                    files = unpacked;
                    Ok(())
                }
                Err(e) => {
                    remove_path(&unpacking).at("removing", &unpacking)?;
                    Err(e)
                }
            }
        },
    )?;
    remove_path(&dir).at("removing", &dir)?;
    std::fs::rename(&unpacking, &dir).at("renaming", &unpacking)?;
    remove_part(&part)?;
    let mut entries = Vec::with_capacity(files.len());
    for u in &files {
        let d = digests(&dir.join(&u.name))?;
        entries.push(FileEntry {
            path: format!("materials/{}/{}", c.id, u.name),
            size: d.size,
            sha256: d.sha256,
            source: SOURCE.to_string(),
            asset: c.id.clone(),
            url: c.url.clone(),
            md5: None,
            zip_entry: Some(u.name.clone()),
            zip_size: Some(c.size),
            license: LICENSE.to_string(),
            page: format!("https://ambientcg.com/view?id={}", c.id),
        });
    }
    f.commit(SOURCE, &c.id, entries)?;
    Ok(Outcome::Downloaded(transferred))
}

/// Whether the manifest lists this zip for the material and every listed file is intact.
fn is_complete(f: &Fetcher, c: &MaterialChoice) -> Result<bool> {
    let listed: Vec<&FileEntry> = f.manifest.of_asset(SOURCE, &c.id).collect();
    if listed.is_empty()
        || listed
            .iter()
            .any(|e| e.url != c.url || e.zip_size != Some(c.size))
    {
        return Ok(false);
    }
    for e in listed {
        let path = f.out.join(&e.path);
        if !path.is_file() {
            return Ok(false);
        }
        let d = digests(&path)?;
        if d.sha256 != e.sha256 || d.size != e.size {
            return Ok(false);
        }
    }
    Ok(true)
}
