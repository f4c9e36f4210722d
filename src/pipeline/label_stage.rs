//! The encode + label stage (CPU): a [`RenderedView`] becomes an [`ImageRecord`] — RGB and depth
//! encoded as the spec asks, the targets' full and visible masks and `scene_gt_info` entries from the
//! frame ([`frame_gt`]), and the keypoint labels of every target from its visible mask (DESIGN
//! section 5, the paper's Eq. visib_ex, visib_inner and the PPR selection). It needs no GPU: a test can
//! feed it a frame made on the CPU.

use crate::dataset::depth_exr::encode_depth_exr;
use crate::dataset::depth_png::encode_depth_png;
use crate::dataset::kp_files::{image_kp_npz, KpInfo};
use crate::dataset::shard_writer::{EncodedImage, ImageRecord};
use crate::geometry::Camera;
use crate::labels::instance::{label_instance_with, KeypointSet, VisibilitySources};
use crate::labels::{LabelParams, MaskView};
use crate::pipeline::cards::Cards;
use crate::pipeline::error::{PipelineError, Result};
use crate::pipeline::frame_gt::{frame_gt, VisibilityRule};
use crate::pipeline::gpu_scene::PLANE_HALF_MM;
use crate::pipeline::render_stage::RenderedView;
use crate::pipeline::spec::{DepthFormat, JobSpec, RgbFormat};

/// How images are encoded and labelled.
pub struct LabelStage<'a> {
    pub camera: Camera,
    pub cards: &'a Cards,
    pub params: LabelParams,
    pub rgb: RgbFormat,
    pub jpeg_quality: u8,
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
}

impl<'a> LabelStage<'a> {
    pub fn new(spec: &JobSpec, camera: Camera, cards: &'a Cards) -> LabelStage<'a> {
        LabelStage {
            camera,
            cards,
            params: spec.label_params(),
            rgb: spec.output.rgb,
            jpeg_quality: spec.output.jpeg_quality,
            depth: spec.output.depth,
            depth_scale: spec.output.depth_scale,
            keypoints: spec.keypoints.n,
        }
    }

    /// Encodes and labels one view.
    pub fn run(&self, mut v: RenderedView) -> Result<(ImageRecord, ImageCounts)> {
        if let Some(view) = &v.plane_view {
            let plane = match &v.room {
                Some(room) => room.depth(&self.camera, view),
                None => self.camera.ground_plane_depth(view, PLANE_HALF_MM),
            };
            for ((d, &id), p) in v.frame.depth.iter_mut().zip(&v.frame.ids).zip(plane) {
                if id == 0 {
                    *d = p;
                }
            }
        }
        let (w, h) = (self.camera.width, self.camera.height);
        let rgb = self.encode_rgb(&v.rgb)?;
        let (depth, overflow) = match self.depth {
            DepthFormat::Png => {
                let (bytes, over) = encode_depth_png(w, h, &v.frame.depth, self.depth_scale);
                (EncodedImage { bytes, ext: "png" }, over as u64)
            }
            DepthFormat::Exr => (
                EncodedImage {
                    bytes: encode_depth_exr(w, h, &v.frame.depth),
                    ext: "exr",
                },
                0,
            ),
        };
        // Targets only: the frame's first instances (distractors and the plane occlude them).
        let written_depth = self.written_depth(&v.frame.depth);
        let mut frame = v.frame;
        frame.masks.truncate(v.gt.len());
        frame.full.truncate(v.gt.len());
        let g = frame_gt(&frame, &self.camera, VisibilityRule::IdBuffer, &|p| {
            written_depth[p]
        })?;
        let mut labels = Vec::with_capacity(v.gt.len());
        let mut kp_info = Vec::with_capacity(v.gt.len());
        let mut fallbacks = 0;
        for (k, gt) in v.gt.iter().enumerate() {
            let (card, tables) = &self.cards[&gt.obj_id];
            let set = KeypointSet::new(card, tables);
            let mask = MaskView::new(w, h, &g.masks_visib[k]).ok_or(PipelineError::FrameMask {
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
        let refs: Vec<_> = labels.iter().collect();
        let gt_ids: Vec<i32> = (0..labels.len() as i32).collect();
        let record = ImageRecord {
            im_id: v.im_id,
            width: w,
            height: h,
            rgb,
            depth,
            kp_npz: image_kp_npz(&refs, &gt_ids, self.keypoints),
            masks: g.masks,
            masks_visib: g.masks_visib,
            gt: v.gt,
            camera: v.camera,
            gt_info: g.gt_info,
            kp_info,
            recon_views: v.recon_views,
        };
        let counts = ImageCounts {
            depth_overflow: overflow,
            fallbacks,
        };
        Ok((record, counts))
    }

    /// Whether each pixel's depth is valid as written (`px_count_valid`): in the PNG's range, or > 0.
    fn written_depth(&self, depth: &[f32]) -> Vec<bool> {
        depth
            .iter()
            .map(|&z| {
                let q = (z as f64 / self.depth_scale).round();
                match self.depth {
                    DepthFormat::Png => q > 0.0 && q <= 65535.0,
                    DepthFormat::Exr => z > 0.0,
                }
            })
            .collect()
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
                let mut bytes = Vec::new();
                let enc = jpeg_encoder::Encoder::new(&mut bytes, self.jpeg_quality);
                enc.encode(rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
                    .map_err(|e| PipelineError::Encode {
                        format: "JPEG",
                        message: e.to_string(),
                    })?;
                Ok(EncodedImage { bytes, ext: "jpg" })
            }
        }
    }
}
