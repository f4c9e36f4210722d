//! The CPU side of a run after readback: each [`RenderedView`] is encoded and labelled
//! ([`LabelStage`]) and written into its shard; the view that completes a shard finishes it (scene
//! files, canonical tar, manifest last). Any number of threads may call [`WriteStage::consume`] at
//! once. A normal run feeds it from the GPU thread; `bench pipeline` feeds it recorded views
//! ([`crate::pipeline::replay`]), so both measure and write through the same code.

use crate::dataset::manifest::Manifest;
use crate::dataset::shard_writer::{ManifestBase, OutputFolder, ShardWriter};
use crate::dataset::store_output::StoreOutput;
use crate::dataset::store_shards::{publish_shard, Published};
use crate::pipeline::error::Result;
use crate::pipeline::label_stage::{ImageCounts, LabelStage};
use crate::pipeline::plan::Plan;
use crate::pipeline::render_stage::RenderedView;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Labels and writes views into the shards of one output folder.
pub struct WriteStage<'a> {
    labels: LabelStage<'a>,
    folder: &'a OutputFolder,
    plan: &'a Plan,
    manifest_base: &'a ManifestBase,
    on_shard: Option<&'a (dyn Fn(&Manifest) + Sync)>,
    store: Option<&'a StoreOutput>,
    writers: Mutex<BTreeMap<u64, Arc<ShardWriter>>>,
    overflow: AtomicU64,
    fallbacks: AtomicU64,
    visib: Mutex<([u64; 10], u64)>,
}

impl<'a> WriteStage<'a> {
    pub fn new(
        labels: LabelStage<'a>,
        folder: &'a OutputFolder,
        plan: &'a Plan,
        manifest_base: &'a ManifestBase,
        on_shard: Option<&'a (dyn Fn(&Manifest) + Sync)>,
    ) -> WriteStage<'a> {
        WriteStage {
            labels,
            folder,
            plan,
            manifest_base,
            on_shard,
            store: None,
            writers: Mutex::new(BTreeMap::new()),
            overflow: AtomicU64::new(0),
            fallbacks: AtomicU64::new(0),
            visib: Mutex::new(([0; 10], 0)),
        }
    }

    /// Uploads each finished shard to `store` (and removes it from the local folder) before
    /// `on_shard` hears of it.
    pub fn with_store(mut self, store: Option<&'a StoreOutput>) -> WriteStage<'a> {
        self.store = store;
        self
    }

    fn writers(&self) -> std::sync::MutexGuard<'_, BTreeMap<u64, Arc<ShardWriter>>> {
        self.writers.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Opens shard `n` for writing (before its first view is consumed).
    pub fn begin(&self, n: u64) -> Result<()> {
        let writer = self.folder.begin(n, self.plan.shard_images(n))?;
        self.writers().insert(n, Arc::new(writer));
        Ok(())
    }

    /// Adds a scene with images in shard `n` (begun) to its manifest's tally.
    pub fn note_scene(&self, n: u64, tally: crate::dataset::shard_writer::SceneTally) {
        if let Some(w) = self.writers().get(&n) {
            w.note_scene(tally);
        }
    }

    /// Encodes, labels and writes one view; finishes its shard when it is the shard's last.
    pub fn consume(&self, view: RenderedView) -> Result<()> {
        let shard = view.shard;
        let (record, counts) = self.labels.run(view)?;
        {
            let mut v = self.visib.lock().unwrap_or_else(|p| p.into_inner());
            for (bin, n) in v.0.iter_mut().zip(counts.visib_fract_histogram) {
                *bin += n;
            }
            v.1 += counts.in_occlusion_range;
        }
        self.overflow
            .fetch_add(counts.depth_overflow, Ordering::Relaxed);
        self.fallbacks
            .fetch_add(counts.fallbacks, Ordering::Relaxed);
        let writer = self.writers()[&shard].clone();
        if writer.write_image(&record)? {
            self.writers().remove(&shard);
            let m = writer.finish(self.manifest_base)?;
            if let Some(store) = self.store {
                let published = publish_shard(store, self.folder, &m)?;
                if published == Published::KeptOther {
                    tracing::warn!(
                        shard = m.shard,
                        "shard {} was completed by another worker first; its manifest was kept",
                        m.shard
                    );
                }
            }
            if let Some(f) = self.on_shard {
                f(&m);
            }
        }
        Ok(())
    }

    /// Removes the temporaries of every shard not finished (a run that failed or was cancelled), so
    /// nothing of it stays behind looking complete.
    pub fn abandon_unfinished(&self) {
        for w in self.writers().values() {
            w.abandon();
        }
    }

    /// What the consumed views added to the run's counters.
    pub fn counts(&self) -> ImageCounts {
        let (visib_fract_histogram, in_occlusion_range) =
            *self.visib.lock().unwrap_or_else(|p| p.into_inner());
        ImageCounts {
            depth_overflow: self.overflow.load(Ordering::Relaxed),
            fallbacks: self.fallbacks.load(Ordering::Relaxed),
            visib_fract_histogram,
            in_occlusion_range,
        }
    }
}
