//! Where the files of a shard live in an output folder (DESIGN section 8), for both layouts:
//!
//! - `bop`: shard n is the chunk folder `train_pbr/{n:06d}/`, plus its canonical tar
//!   `tars/train_pbr_{n:06d}.tar` (members `train_pbr/{n:06d}/...`, so it unpacks in the dataset root).
//! - `webdataset`: shard n is `shard-{n:06d}.tar` with keys `{n:06d}_{im:06d}`; `key_to_shard.json` maps
//!   every key of the job to its tar.
//!
//! Either way `manifests/shard-{n:06d}.json` is written last and marks the shard complete.

use serde::{Deserialize, Serialize};

/// The output layout of a job (`output.layout`).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    #[default]
    Bop,
    Webdataset,
}

impl Layout {
    pub fn name(self) -> &'static str {
        match self {
            Layout::Bop => "bop",
            Layout::Webdataset => "webdataset",
        }
    }

    /// The shard's canonical tar, relative to the output root.
    pub fn tar(self, split: &str, n: u64) -> String {
        match self {
            Layout::Bop => format!("tars/{split}_{n:06}.tar"),
            Layout::Webdataset => format!("shard-{n:06}.tar"),
        }
    }
}

/// The manifest of shard `n`, relative to the output root.
pub fn manifest_path(n: u64) -> String {
    format!("manifests/shard-{n:06}.json")
}

/// The chunk folder of shard `n` in the BOP layout, relative to the output root.
pub fn chunk_dir(split: &str, n: u64) -> String {
    format!("{split}/{n:06}")
}

/// The webdataset key of image `im` of chunk (shard) `chunk`.
pub fn sample_key(chunk: u64, im: u32) -> String {
    format!("{chunk:06}_{im:06}")
}

/// `key_to_shard.json`: every key of the job, in order, with the tar that holds it.
pub fn key_to_shard_json(shard_images: impl Iterator<Item = (u64, u32)>) -> String {
    let mut s = String::from("{\n");
    let mut first = true;
    for (n, im) in shard_images {
        if !first {
            s.push_str(",\n");
        }
        first = false;
        s.push_str(&format!(
            "  \"{}\": \"{}\"",
            sample_key(n, im),
            Layout::Webdataset.tar("", n)
        ));
    }
    s.push_str("\n}\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_design() {
        assert_eq!(Layout::Bop.tar("train_pbr", 3), "tars/train_pbr_000003.tar");
        assert_eq!(Layout::Webdataset.tar("train_pbr", 3), "shard-000003.tar");
        assert_eq!(sample_key(2, 17), "000002_000017");
        let j: serde_json::Value =
            serde_json::from_str(&key_to_shard_json([(0, 0), (0, 1), (1, 0)].into_iter())).unwrap();
        assert_eq!(j["000001_000000"], "shard-000001.tar");
        assert_eq!(j.as_object().unwrap().len(), 3);
    }
}
