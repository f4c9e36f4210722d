//! The encode + label stage (CPU): a [`RenderedView`] becomes an [`ImageRecord`] — RGB and depth
//! encoded as the spec asks, the targets' full and visible masks and `scene_gt_info` entries from the
//! frame ([`frame_gt`]), and the keypoint labels of every target from its visible mask (DESIGN
//! section 5, the paper's Eq. visib_ex, visib_inner and the PPR selection). It needs no GPU: a test can
//! feed it a frame made on the CPU.

use crate::dataset::bop::GtInstance;
use crate::dataset::depth_exr::encode_depth_exr;
use crate::dataset::depth_png::{depth_units_image, encode_depth_units_png};
use crate::dataset::kp_files::{image_kp_npz, KpInfo};
use crate::dataset::rgb_jpeg::{encode_rgb_jpeg, JpegChroma};
use crate::dataset::shard_writer::{EncodedImage, ImageRecord};
use crate::geometry::Camera;
use crate::labels::instance::{label_instance_with, KeypointSet, VisibilitySources};
use crate::labels::{InstanceLabels, LabelParams, MaskView};
use crate::pipeline::cards::Cards;
use crate::pipeline::error::{PipelineError, Result};
use crate::pipeline::frame_gt::{frame_gt, FrameGtError, VisibilityRule};
use crate::pipeline::gpu_scene::PLANE_HALF_MM;
use crate::pipeline::render_stage::RenderedView;
use crate::pipeline::spec::{DepthFormat, JobSpec, RgbFormat};
use crate::util::stage_clock::{time, Stage};

thread_local! {
    /// The image the next view's merged depth is written into: the previous view's rasterised depth,
    /// kept, so a thread reuses two buffers instead of allocating and zeroing one per view.
    static SPARE_DEPTH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The view's depth with the ground plane's or the room's depth where no object was drawn (the
/// rasteriser draws only objects into the depth target).
pub fn fill_background_depth(camera: &Camera, v: &mut RenderedView) {
    if let Some(view) = &v.plane_view {
        let frame = &mut v.frame;
        SPARE_DEPTH.with_borrow_mut(|out| {
            // Only a buffer of another size is resized (and zeroed): every pixel is written below.
            out.resize(frame.depth.len(), 0.0);
            match &v.room {
                Some(room) => room.depth_where(camera, view, &frame.ids, &frame.depth, out),
                None => camera.ground_plane_depth_where(
                    view,
                    PLANE_HALF_MM,
                    &frame.ids,
                    &frame.depth,
                    out,
                ),
            }
            std::mem::swap(&mut frame.depth, out);
        });
    }
}

/// How images are encoded and labelled.
pub struct LabelStage<'a> {
    pub camera: Camera,
    pub cards: &'a Cards,
    /// `scene.occlusion`'s `visib_fract` range, counted in [`ImageCounts`].
    pub occlusion_range: Option<[f64; 2]>,
    /// The range applies to each instance's share of externally visible keypoints (`n_ex / N`)
    /// instead of its `visib_fract` (`scene.occlusion.by: "keypoints"`).
    pub occlusion_by_keypoints: bool,
    pub params: LabelParams,
    pub rgb: RgbFormat,
    pub jpeg_quality: u8,
    pub jpeg_chroma: JpegChroma,
    pub depth: DepthFormat,
    /// Millimetres per unit of a 16-bit depth PNG.
    pub depth_scale: f64,
    /// N, the keypoints per object (the width of the kp arrays).
    pub keypoints: usize,
}

/// What one image adds to the run's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ImageCounts {
    /// Depth values that did not fit the 16-bit PNG (written 0).
    pub depth_overflow: u64,
    /// Instances whose labels fell back to the first N/2 FPS keypoints.
    pub fallbacks: u64,
    /// Annotated instances per tenth of `visib_fract` (`[0, 0.1)`, ..., `[0.9, 1]`), as written to
    /// `scene_gt_info`.
    pub visib_fract_histogram: [u64; 10],
    /// Annotated instances whose `visib_fract` (or share of externally visible keypoints) lies in the
    /// occlusion target's range (0 without one).
    pub in_occlusion_range: u64,
}

impl<'a> LabelStage<'a> {
    pub fn new(spec: &JobSpec, camera: Camera, cards: &'a Cards) -> LabelStage<'a> {
        LabelStage {
            camera,
            cards,
            occlusion_range: spec.scene.occlusion.as_ref().map(|o| o.visib_fract),
            occlusion_by_keypoints: spec.scene.occlusion.as_ref().is_some_and(|o| {
                o.by == crate::pipeline::spec::occlusion::OcclusionMeasure::Keypoints
            }),
            params: spec.label_params(),
            rgb: spec.output.rgb,
            jpeg_quality: spec.output.jpeg_quality,
            jpeg_chroma: spec.output.jpeg_chroma,
            depth: spec.output.depth,
            depth_scale: spec.output.depth_scale,
            keypoints: spec.keypoints.n,
        }
    }

    /// Encodes and labels one view.
    pub fn run(&self, mut v: RenderedView) -> Result<(ImageRecord, ImageCounts)> {
        if v.plane_view.is_some() {
            time(Stage::BackgroundDepth, || {
                fill_background_depth(&self.camera, &mut v)
            });
        }
        let (w, h) = (self.camera.width, self.camera.height);
        let rgb = time(Stage::RgbEncode, || self.encode_rgb(&v.rgb))?;
        // The PNG's depth units are kept: `px_count_valid` counts the pixels whose written value is > 0.
        let (depth, units, overflow) = time(Stage::DepthEncode, || match self.depth {
            DepthFormat::Png => {
                let (units, over) = depth_units_image(&v.frame.depth, self.depth_scale);
                let bytes = encode_depth_units_png(w, h, &units);
                (EncodedImage { bytes, ext: "png" }, Some(units), over as u64)
            }
            DepthFormat::Exr => (
                EncodedImage {
                    bytes: encode_depth_exr(w, h, &v.frame.depth),
                    ext: "exr",
                },
                None,
                0,
            ),
        });
        // Targets only: the frame's first instances (distractors and the plane occlude them).
        let g = time(Stage::MasksGtInfo, || {
            let frame = &mut v.frame;
            frame.masks.truncate(v.gt.len());
            frame.full.truncate(v.gt.len());
            let depth = &frame.depth;
            // Whether a depth is valid as written (`px_count_valid`): a PNG value > 0, an EXR value > 0.
            let valid = |p: usize| match &units {
                Some(units) => units.is_set(p),
                None => depth[p] > 0.0,
            };
            frame_gt(frame, &self.camera, VisibilityRule::IdBuffer, &valid)
        })?;
        let (labels, kp_info, fallbacks) = time(Stage::Labels, || {
            self.label_instances(&v.gt, &g.masks_visib)
        })?;
        let refs: Vec<_> = labels.iter().collect();
        let gt_ids: Vec<i32> = (0..labels.len() as i32).collect();
        let kp_npz = time(Stage::KpNpz, || {
            image_kp_npz(&refs, &gt_ids, self.keypoints)
        });
        let record = ImageRecord {
            im_id: v.im_id,
            width: w,
            height: h,
            rgb,
            depth,
            kp_npz,
            masks: g.masks,
            masks_visib: g.masks_visib,
            gt: v.gt,
            camera: v.camera,
            gt_info: g.gt_info,
            kp_info,
            recon_views: v.recon_views,
        };
        let mut counts = ImageCounts {
            depth_overflow: overflow,
            fallbacks,
            ..ImageCounts::default()
        };
        for info in &record.gt_info {
            let f = info.visib_fract;
            counts.visib_fract_histogram[((f * 10.0).floor().max(0.0) as usize).min(9)] += 1;
            if let (Some([lo, hi]), false) = (self.occlusion_range, self.occlusion_by_keypoints) {
                counts.in_occlusion_range += (f >= lo && f <= hi) as u64;
            }
        }
        if let (Some([lo, hi]), true) = (self.occlusion_range, self.occlusion_by_keypoints) {
            for k in &record.kp_info {
                let f = k.n_ex as f64 / self.keypoints.max(1) as f64;
                counts.in_occlusion_range += (f >= lo && f <= hi) as u64;
            }
        }
        Ok((record, counts))
    }

    /// The keypoint labels of every target from its visible mask (DESIGN section 5), their
    /// `scene_kp_info` entries, and how many fell back to the first N/2 FPS keypoints.
    fn label_instances(
        &self,
        gt: &[GtInstance],
        masks_visib: &[Vec<u8>],
    ) -> Result<(Vec<InstanceLabels>, Vec<KpInfo>, u64)> {
        let (w, h) = (self.camera.width, self.camera.height);
        let mut labels = Vec::with_capacity(gt.len());
        let mut kp_info = Vec::with_capacity(gt.len());
        let mut fallbacks = 0;
        for (k, gt) in gt.iter().enumerate() {
            let (card, tables) = &self.cards[&gt.obj_id];
            let set = KeypointSet::new(card, tables);
            let mask = MaskView::new(w, h, &masks_visib[k]).ok_or(FrameGtError::MaskSize {
                index: k,
                width: w,
                height: h,
            })?;
            let l = label_instance_with(
                &set,
                &gt.pose(),
                &self.camera,
                &mask,
                &self.params,
                &VisibilitySources::default(),
            );
            fallbacks += l.fallback as u64;
            kp_info.push(KpInfo::new(k, gt.obj_id, &l));
            labels.push(l);
        }
        Ok((labels, kp_info, fallbacks))
    }

    fn encode_rgb(&self, rgb: &[u8]) -> Result<EncodedImage> {
        let (w, h) = (self.camera.width, self.camera.height);
        match self.rgb {
            RgbFormat::Png => Ok(EncodedImage {
                bytes: crate::util::png_frame::encode_png(
                    w,
                    h,
                    png::ColorType::Rgb,
                    png::BitDepth::Eight,
                    rgb,
                ),
                ext: "png",
            }),
            RgbFormat::Jpg => {
                let bytes = encode_rgb_jpeg(w, h, rgb, self.jpeg_quality, self.jpeg_chroma)
                    .map_err(|e| PipelineError::Encode {
                        format: "JPEG",
                        message: e.to_string(),
                    })?;
                Ok(EncodedImage { bytes, ext: "jpg" })
            }
        }
    }
}
