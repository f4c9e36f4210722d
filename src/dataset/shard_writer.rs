//! Writing shards (DESIGN section 8): every member name of both layouts, the canonical tar, the manifest
//! and the job-level files (`camera.json`, `key_to_shard.json`) are decided here and nowhere else.
//!
//! [`OutputFolder`] is a job's output folder; [`OutputFolder::begin`] opens a [`ShardWriter`] on a
//! temporary folder, [`ShardWriter::write_image`] (from any thread) writes one [`ImageRecord`]'s members
//! into it, and [`ShardWriter::finish`] adds the scene files (BOP), writes the tar (temporary name, fsync,
//! rename), moves the chunk into place and writes the manifest last, so a shard without a manifest that
//! verifies is never mistaken for a complete one.

use crate::dataset::bop::{scene_json, DatasetCamera, GtInstance, ImageCamera};
use crate::dataset::gt_info::GtInfo;
use crate::dataset::kp_files::KpInfo;
use crate::dataset::manifest::{file_entry, Manifest, ManifestFile};
use crate::dataset::mask_png::encode_gray_png;
use crate::dataset::recon_view::ReconViewEntry;
use crate::dataset::rle::{encode_rle, Rle};
use crate::dataset::shards::{chunk_dir, key_to_shard_json, manifest_path, sample_key, Layout};
use crate::render::gpu::AdapterReport;
use crate::util::atomic::{remove_path, sync_dir, temp_path, write_atomic};
use crate::util::io_at::{IoAt, IoResultAt};
use crate::util::stage_clock::{exclude, thread_cpu_nanos, time, Stage};
use crate::util::tar::write_tar;
use crate::util::write_behind::WriteBehind;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The split folder of rendered data (BOP layout).
pub const SPLIT: &str = "train_pbr";

/// Names the action and the path of an I/O error.
fn at<T>(r: std::io::Result<T>, action: &'static str, path: &Path) -> Result<T, IoAt> {
    r.io_at(action, path)
}

/// An encoded image and its file extension (`png`, `jpg`, `exr`).
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedImage {
    pub bytes: Vec<u8>,
    pub ext: &'static str,
}

/// One labelled image, everything a shard holds of it. Masks are the targets' (`gt` order), one byte per
/// pixel (0 or 255), `width x height`.
#[derive(Debug, Clone)]
pub struct ImageRecord {
    /// The image's index in its shard (its BOP `im_id`).
    pub im_id: u32,
    pub width: u32,
    pub height: u32,
    pub rgb: EncodedImage,
    pub depth: EncodedImage,
    /// `kp/{im:06d}.npz` ([`crate::dataset::kp_files::image_kp_npz`]).
    pub kp_npz: Vec<u8>,
    pub masks: Vec<Vec<u8>>,
    pub masks_visib: Vec<Vec<u8>>,
    pub gt: Vec<GtInstance>,
    pub camera: ImageCamera,
    pub gt_info: Vec<GtInfo>,
    pub kp_info: Vec<KpInfo>,
    /// With CAD-free targets: the reconstruction drawn for each instance of `gt`.
    pub recon_views: Option<Vec<ReconViewEntry>>,
}

/// What every manifest of a run records of the job.
#[derive(Debug, Clone)]
pub struct ManifestBase {
    pub spec_sha256: String,
    pub inputs_sha256: String,
    /// The asset files among the inputs, listed in every manifest.
    pub inputs: Vec<crate::dataset::manifest::InputFile>,
    pub adapter: AdapterReport,
    /// Recorded in each manifest ([`crate::dataset::manifest::Manifest::denoiser`]).
    pub denoiser: Option<String>,
}

/// A job's output folder in one layout.
#[derive(Debug, Clone)]
pub struct OutputFolder {
    out: PathBuf,
    layout: Layout,
}

impl OutputFolder {
    pub fn new(out: &Path, layout: Layout) -> OutputFolder {
        OutputFolder {
            out: out.to_path_buf(),
            layout,
        }
    }

    pub fn root(&self) -> &Path {
        &self.out
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Where shard n's images are written while it is rendered (the process id keeps two processes
    /// on one shared folder apart).
    pub fn tmp_dir(&self, n: u64) -> PathBuf {
        let pid = std::process::id();
        match self.layout {
            Layout::Bop => self.out.join(SPLIT).join(format!(".{n:06}.tmp-{pid}")),
            Layout::Webdataset => self.out.join(format!(".shard-{n:06}.tmp-{pid}")),
        }
    }

    /// Removes everything of shard n (manifest first, so nothing of it verifies meanwhile), stale
    /// temporaries of other processes included.
    pub fn clear(&self, n: u64) -> std::io::Result<()> {
        {
            remove_path(&self.out.join(manifest_path(n)))?;
            let tar = self.out.join(self.layout.tar(SPLIT, n));
            remove_path(&tar)?;
            let tar_name = tar
                .file_name()
                .expect("file")
                .to_string_lossy()
                .into_owned();
            remove_prefixed(tar.parent().expect("parent"), &format!(".{tar_name}.tmp-"))?;
            match self.layout {
                Layout::Bop => {
                    remove_path(&self.out.join(chunk_dir(SPLIT, n)))?;
                    remove_prefixed(&self.out.join(SPLIT), &format!(".{n:06}.tmp-"))
                }
                Layout::Webdataset => remove_prefixed(&self.out, &format!(".shard-{n:06}.tmp-")),
            }
        }
    }

    /// `camera.json` (the dataset's intrinsics and depth scale), keys in sorted order.
    pub fn write_camera(&self, camera: &DatasetCamera) -> Result<(), IoAt> {
        let value = serde_json::to_value(camera).expect("plain data");
        let text = serde_json::to_string_pretty(&value).expect("json");
        let p = self.out.join("camera.json");
        at(write_atomic(&p, text.as_bytes()), "writing", &p)
    }

    /// The job-level index of the layout: `key_to_shard.json` (webdataset) from every shard's image
    /// count; nothing for BOP, whose split folder is created instead.
    pub fn write_index(&self, shard_sizes: impl Iterator<Item = u64>) -> Result<(), IoAt> {
        match self.layout {
            Layout::Bop => {
                let split = self.out.join(SPLIT);
                at(std::fs::create_dir_all(&split), "creating", &split)
            }
            Layout::Webdataset => {
                let keys = shard_sizes
                    .enumerate()
                    .flat_map(|(n, count)| (0..count as u32).map(move |im| (n as u64, im)));
                let p = self.out.join("key_to_shard.json");
                at(
                    write_atomic(&p, key_to_shard_json(keys).as_bytes()),
                    "writing",
                    &p,
                )
            }
        }
    }

    /// Opens shard n, which holds the job's images `images`, on a fresh temporary folder.
    pub fn begin(&self, n: u64, images: Range<u64>) -> Result<ShardWriter, IoAt> {
        let tmp = self.tmp_dir(n);
        let subs: &[&str] = match self.layout {
            Layout::Bop => &["rgb", "depth", "mask", "mask_visib", "kp"],
            Layout::Webdataset => &[""],
        };
        for sub in subs {
            if let Err(error) = std::fs::create_dir_all(tmp.join(sub)) {
                let _ = remove_path(&tmp);
                return Err(IoAt::new("creating", tmp, error));
            }
        }
        Ok(ShardWriter {
            folder: self.clone(),
            shard: n,
            images,
            tmp,
            state: Mutex::new(ShardState::default()),
            tally: Mutex::new(SceneTally::default()),
        })
    }
}

/// The per-image JSON entries of a shard (BOP: its scene files), and how many of its images are written.
#[derive(Default)]
struct ShardState {
    gt: BTreeMap<u32, Vec<GtInstance>>,
    camera: BTreeMap<u32, ImageCamera>,
    info: BTreeMap<u32, Vec<GtInfo>>,
    kp: BTreeMap<u32, Vec<KpInfo>>,
    recon_view: BTreeMap<u32, Vec<ReconViewEntry>>,
    written: u64,
    /// BOP layout: each file's size and sha256 (path relative to the chunk), hashed from the bytes as
    /// they were written, so finishing the shard hashes only its tar.
    digests: BTreeMap<String, FileDigest>,
}

/// One shard being written; see the module documentation.
pub struct ShardWriter {
    folder: OutputFolder,
    shard: u64,
    images: Range<u64>,
    tmp: PathBuf,
    state: Mutex<ShardState>,
    /// What scene sampling took out or drew again, over the scenes with images in this shard.
    tally: Mutex<SceneTally>,
}

/// What the sample stage took out of, or drew again for, the scenes with images in a shard (a scene
/// whose images span two shards counts in both): written to the shard's manifest when non-zero.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SceneTally {
    /// Objects removed (a drop's: no free start, off the floor, never at rest; upright: no free spot).
    pub removed_objects: u64,
    /// Scenes drawn again because their views failed the obstacle-in-view check.
    pub scene_redraws: u64,
    /// Drops done again because two meshes of the pile interpenetrated too deep.
    pub drop_redraws: u64,
}

impl ShardWriter {
    pub fn shard(&self) -> u64 {
        self.shard
    }

    /// Adds a scene with images in this shard to the manifest's tally.
    pub fn note_scene(&self, t: SceneTally) {
        let mut tally = self.tally.lock().unwrap_or_else(|e| e.into_inner());
        tally.removed_objects += t.removed_objects;
        tally.scene_redraws += t.scene_redraws;
        tally.drop_redraws += t.drop_redraws;
    }

    /// Writes one image's members into the shard's temporary folder (any thread, any order). Returns
    /// whether the shard now holds all its images (then [`ShardWriter::finish`] it).
    pub fn write_image(&self, r: &ImageRecord) -> Result<bool, IoAt> {
        let members = time(Stage::MaskEncode, || match self.folder.layout {
            Layout::Bop => bop_members(r),
            Layout::Webdataset => webdataset_members(self.shard, r),
        });
        time(Stage::WriteFiles, || {
            for (name, bytes) in &members {
                let p = self.tmp.join(name);
                at(std::fs::write(&p, bytes), "writing", &p)?;
            }
            Ok::<(), IoAt>(())
        })?;
        let digests: Vec<(String, FileDigest)> = match self.folder.layout {
            Layout::Bop => time(Stage::Sha256, || {
                members
                    .iter()
                    .map(|(name, bytes)| (name.clone(), digest(bytes)))
                    .collect()
            }),
            Layout::Webdataset => Vec::new(),
        };
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        s.digests.extend(digests);
        // The scene files are the BOP layout's; a webdataset shard keeps nothing per image.
        if self.folder.layout == Layout::Bop {
            let im = r.im_id;
            s.gt.insert(im, r.gt.clone());
            s.camera.insert(im, r.camera.clone());
            s.info.insert(im, r.gt_info.clone());
            s.kp.insert(im, r.kp_info.clone());
            if let Some(v) = &r.recon_views {
                s.recon_view.insert(im, v.clone());
            }
        }
        s.written += 1;
        Ok(s.written == self.images.end - self.images.start)
    }

    /// Turns the finished temporary folder into the shard's final files and writes its manifest (last).
    /// On failure the temporaries go; the shard then has no manifest and is rendered again next run.
    pub fn finish(&self, base: &ManifestBase) -> Result<Manifest, IoAt> {
        let r = time(Stage::ShardFinish, || self.finish_files(base));
        if r.is_err() {
            self.abandon();
            let tar = self
                .folder
                .out
                .join(self.folder.layout.tar(SPLIT, self.shard));
            let _ = std::fs::remove_file(temp_path(&tar));
        }
        r
    }

    fn finish_files(&self, base: &ManifestBase) -> Result<Manifest, IoAt> {
        let mut state = std::mem::take(&mut *self.state.lock().unwrap_or_else(|p| p.into_inner()));
        let out = &self.folder.out;
        let tmp = &self.tmp;
        let n = self.shard;
        let tar_rel = self.folder.layout.tar(SPLIT, n);
        let tar_path = out.join(&tar_rel);
        let mut listed: Vec<String> = Vec::new();
        let tar_digest: Option<FileDigest>;
        match self.folder.layout {
            Layout::Bop => {
                let scene_files = write_scene_files(tmp, &state)?;
                state.digests.extend(scene_files);
                let chunk = chunk_dir(SPLIT, n);
                let rels = at(files_under(tmp), "listing", tmp)?;
                let members = rels.iter().map(|r| (format!("{chunk}/{r}"), tmp.join(r)));
                tar_digest = Some(at(
                    write_tar_atomic(&tar_path, members),
                    "writing",
                    &tar_path,
                )?);
                at(std::fs::rename(tmp, out.join(&chunk)), "renaming", tmp)?;
                let chunk_path = out.join(&chunk);
                let parent = chunk_path.parent().expect("chunk parent");
                at(sync_dir(parent), "syncing", parent)?;
                listed.extend(rels.iter().map(|r| format!("{chunk}/{r}")));
            }
            Layout::Webdataset => {
                let rels = at(files_under(tmp), "listing", tmp)?;
                let members = rels.iter().map(|r| (r.as_str(), tmp.join(r)));
                tar_digest = Some(at(
                    write_tar_atomic(&tar_path, members),
                    "writing",
                    &tar_path,
                )?);
                at(std::fs::remove_dir_all(tmp), "removing", tmp)?;
            }
        }
        listed.push(tar_rel.clone());
        let hashing = thread_cpu_nanos();
        // Every file's digest as written (the tar's computed while it was written); a file the shard
        // did not write itself (none are expected) is hashed from the disk.
        let chunk_prefix = format!("{}/", chunk_dir(SPLIT, n));
        let files = listed
            .iter()
            .map(|r| {
                let known = if *r == tar_rel {
                    tar_digest.clone()
                } else {
                    r.strip_prefix(&chunk_prefix)
                        .and_then(|rel| state.digests.get(rel).cloned())
                };
                match known {
                    Some((size, sha256)) => Ok(ManifestFile {
                        path: r.clone(),
                        size,
                        sha256,
                    }),
                    None => at(file_entry(out, r), "hashing", &out.join(r)),
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        // Hashing is its own stage: taken out of the finish stage's time again.
        exclude(Stage::ShardFinish, Stage::Sha256, hashing);
        let tally = *self.tally.lock().unwrap_or_else(|e| e.into_inner());
        let manifest = Manifest {
            shard: n,
            layout: self.folder.layout.name().to_string(),
            first_image: self.images.start,
            images: self.images.end - self.images.start,
            spec_sha256: base.spec_sha256.clone(),
            inputs_sha256: base.inputs_sha256.clone(),
            inputs: base.inputs.clone(),
            binary_version: env!("CARGO_PKG_VERSION").to_string(),
            adapter: base.adapter.clone(),
            denoiser: base.denoiser.clone(),
            tar: tar_rel,
            files,
            removed_objects: tally.removed_objects,
            scene_redraws: tally.scene_redraws,
            drop_redraws: tally.drop_redraws,
        };
        let mp = out.join(manifest_path(n));
        at(
            write_atomic(&mp, manifest.to_json().as_bytes()),
            "writing",
            &mp,
        )?;
        Ok(manifest)
    }

    /// Removes the shard's temporary folder (a run that stops before the shard is complete).
    pub fn abandon(&self) {
        let _ = remove_path(&self.tmp);
    }
}

/// A file's size and sha256 (hex).
type FileDigest = (u64, String);

/// Size and sha256 (hex) of bytes.
fn digest(bytes: &[u8]) -> FileDigest {
    use sha2::{Digest, Sha256};
    (bytes.len() as u64, format!("{:x}", Sha256::digest(bytes)))
}

/// The BOP scene files of a chunk, from its images' entries; returns each one's name and digest.
fn write_scene_files(tmp: &Path, state: &ShardState) -> Result<Vec<(String, FileDigest)>, IoAt> {
    let mut files = vec![
        ("scene_gt.json", scene_json(&state.gt)),
        ("scene_camera.json", scene_json(&state.camera)),
        ("scene_gt_info.json", scene_json(&state.info)),
        ("scene_kp_info.json", scene_json(&state.kp)),
    ];
    if !state.recon_view.is_empty() {
        files.push(("scene_recon_view.json", scene_json(&state.recon_view)));
    }
    let mut digests = Vec::with_capacity(files.len());
    for (name, text) in files {
        let p = tmp.join(name);
        at(std::fs::write(&p, &text), "writing", &p)?;
        digests.push((name.to_string(), digest(text.as_bytes())));
    }
    Ok(digests)
}

/// A member's name and bytes: the record's own (encoded images, kp) or encoded here (masks, JSON).
type Member<'a> = (String, Cow<'a, [u8]>);

/// An image's files in a BOP chunk: `rgb/`, `kp/`, `depth/`, and per instance `mask/` and
/// `mask_visib/` PNGs.
fn bop_members(r: &ImageRecord) -> Vec<Member<'_>> {
    let im = r.im_id;
    let mut m = vec![
        (
            format!("rgb/{im:06}.{}", r.rgb.ext),
            Cow::from(&r.rgb.bytes[..]),
        ),
        (format!("kp/{im:06}.npz"), Cow::from(&r.kp_npz[..])),
        (
            format!("depth/{im:06}.{}", r.depth.ext),
            Cow::from(&r.depth.bytes[..]),
        ),
    ];
    for (k, (full, visib)) in r.masks.iter().zip(&r.masks_visib).enumerate() {
        m.push((
            format!("mask/{im:06}_{k:06}.png"),
            encode_gray_png(r.width, r.height, full).into(),
        ));
        m.push((
            format!("mask_visib/{im:06}_{k:06}.png"),
            encode_gray_png(r.width, r.height, visib).into(),
        ));
    }
    m
}

/// An image's members in a webdataset tar: `{key}.rgb.*`, `.depth.*`, the JSON members (one line each),
/// masks as RLE JSON and `.kp.npz`.
fn webdataset_members(shard: u64, r: &ImageRecord) -> Vec<Member<'_>> {
    let key = sample_key(shard, r.im_id);
    let rles = |ms: &[Vec<u8>]| {
        let map: BTreeMap<usize, Rle> = ms
            .iter()
            .enumerate()
            .map(|(k, m)| (k, encode_rle(r.width, r.height, m)))
            .collect();
        Cow::from(json_line(&map))
    };
    let mut m: Vec<Member> = vec![
        (
            format!("{key}.rgb.{}", r.rgb.ext),
            Cow::from(&r.rgb.bytes[..]),
        ),
        (
            format!("{key}.depth.{}", r.depth.ext),
            Cow::from(&r.depth.bytes[..]),
        ),
        (format!("{key}.camera.json"), json_line(&r.camera).into()),
        (format!("{key}.gt.json"), json_line(&r.gt).into()),
        (format!("{key}.gt_info.json"), json_line(&r.gt_info).into()),
        (format!("{key}.kp_info.json"), json_line(&r.kp_info).into()),
        (format!("{key}.mask.json"), rles(&r.masks)),
        (format!("{key}.mask_visib.json"), rles(&r.masks_visib)),
        (format!("{key}.kp.npz"), Cow::from(&r.kp_npz[..])),
    ];
    if let Some(v) = &r.recon_views {
        m.push((format!("{key}.recon_view.json"), json_line(v).into()));
    }
    m
}

/// One JSON value on one line, as a webdataset member.
fn json_line<T: serde::Serialize>(x: &T) -> Vec<u8> {
    let mut s = serde_json::to_string(x).expect("plain data");
    s.push('\n');
    s.into_bytes()
}

/// Removes the entries of `dir` whose names start with `prefix` (stale temporaries of a shard).
fn remove_prefixed(dir: &Path, prefix: &str) -> std::io::Result<()> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for e in rd.flatten() {
        if e.file_name().to_string_lossy().starts_with(prefix) {
            remove_path(&e.path())?;
        }
    }
    Ok(())
}

/// The sorted relative paths ('/'-separated) of the files under `dir`.
pub fn files_under(dir: &Path) -> std::io::Result<Vec<String>> {
    let mut out = Vec::new();
    let mut stack = vec![(dir.to_path_buf(), String::new())];
    while let Some((d, rel)) = stack.pop() {
        for e in std::fs::read_dir(&d)? {
            let e = e?;
            let name = e.file_name().to_string_lossy().into_owned();
            let r = if rel.is_empty() {
                name
            } else {
                format!("{rel}/{name}")
            };
            if e.file_type()?.is_dir() {
                stack.push((e.path(), r));
            } else {
                out.push(r);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// A writer that hashes (sha256) and counts what passes through it.
struct HashingWriter<W> {
    inner: W,
    hasher: sha2::Sha256,
    size: u64,
}

impl<W: std::io::Write> std::io::Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        use sha2::Digest;
        let n = self.inner.write(buf)?;
        // Charged to the sha256 stage, out of the shard-finishing stage this runs inside.
        let t0 = thread_cpu_nanos();
        self.hasher.update(&buf[..n]);
        exclude(Stage::ShardFinish, Stage::Sha256, t0);
        self.size += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes a canonical tar of `members` to `dest` under a temporary name, fsync'd, then renamed; returns
/// its size and sha256, computed while writing. Its writeback starts while it is written
/// ([`WriteBehind`]), so the fsync waits for the last few megabytes only.
fn write_tar_atomic<N: AsRef<str>>(
    dest: &Path,
    members: impl Iterator<Item = (N, PathBuf)>,
) -> std::io::Result<FileDigest> {
    use sha2::Digest;
    std::fs::create_dir_all(dest.parent().expect("parent"))?;
    let tmp = temp_path(dest);
    let result = (|| {
        let f = WriteBehind::new(std::fs::File::create(&tmp)?);
        let mut w = HashingWriter {
            inner: std::io::BufWriter::with_capacity(1 << 20, f),
            hasher: sha2::Sha256::new(),
            size: 0,
        };
        write_tar(&mut w, members)?;
        let digest = (w.size, format!("{:x}", w.hasher.finalize()));
        let f = w
            .inner
            .into_inner()
            .map_err(|e| e.into_error())?
            .into_inner();
        f.sync_all()?;
        std::fs::rename(&tmp, dest)?;
        sync_dir(dest.parent().expect("parent"))?;
        Ok(digest)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
