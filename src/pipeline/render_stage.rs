//! The render stage (GPU): each view of a sampled scene that falls in a shard, rendered into a
//! [`RenderedView`] — the RGB image, the geometry frame (ids, depth, masks), the targets' poses and the
//! camera — for the label stage. It is the only stage that needs an adapter.

use crate::dataset::bop::{GtInstance, ImageCamera};
use crate::dataset::recon_view::ReconViewEntry;
use crate::geometry::{Camera, Pose};
use crate::pipeline::error::Result;
use crate::pipeline::gpu_scene::{GpuScene, SceneDraws};
use crate::pipeline::objects::JobObject;
use crate::pipeline::sample_stage::SceneSample;
use crate::render::frame::GeometryFrame;
use crate::render::gpu::GeometryOptions;

/// One rendered view on its way to the label stage.
#[derive(Debug, Clone)]
pub struct RenderedView {
    pub shard: u64,
    /// The image's index in its shard.
    pub im_id: u32,
    /// RGB8, row-major, `camera.width x camera.height`.
    pub rgb: Vec<u8>,
    /// The targets are its first `gt.len()` instances (distractors and the plane occlude them).
    pub frame: GeometryFrame,
    pub gt: Vec<GtInstance>,
    pub camera: ImageCamera,
    /// With a ground plane: the view's world-to-camera pose, to fill the plane's depth on the CPU.
    pub plane_view: Option<Pose>,
    /// The scene's room, whose floor and walls fill the depth image where no object is.
    pub room: Option<crate::scene::room::Room>,
    /// With CAD-free targets: the reconstruction drawn for each instance of `gt`.
    pub recon_views: Option<Vec<ReconViewEntry>>,
}

/// What the render stage needs of the job besides the GPU.
pub struct RenderStage<'a> {
    pub camera: &'a Camera,
    pub depth_scale: f64,
    pub targets: &'a [JobObject],
    pub distractors: &'a [JobObject],
}

impl RenderStage<'_> {
    /// Renders view `v` of scene `s` (already begun on `gpu`) as image `im_id` of shard `shard`, the
    /// job's image `image` (which seeds a path-traced view's random streams).
    pub fn render_view(
        &self,
        gpu: &mut GpuScene,
        s: &SceneSample,
        draws: &SceneDraws,
        v: usize,
        (shard, im_id): (u64, u32),
        image: u64,
    ) -> Result<RenderedView> {
        let view = &s.scene.views[v];
        let lists = draws.for_view(view, s, self.targets, self.distractors);
        let background = draws.background.map(|t| t.id());
        let rgb = gpu.render_rgb((self.camera, view), &lists.appearance, background, image)?;
        let options = GeometryOptions {
            instance_depth: false,
            annotated: Some(draws.n_targets),
        };
        let frame = gpu
            .gpu
            .render_geometry(self.camera, &lists.geometry, options)?;
        let gt: Vec<GtInstance> = s.order[..s.n_targets]
            .iter()
            .map(|&k| {
                let o = &s.scene.objects[k];
                let p = view.compose(&o.model_to_world);
                GtInstance {
                    cam_R_m2c: p.r_row_major(),
                    cam_t_m2c: p.t.to_array(),
                    obj_id: self.targets[o.object].obj_id(),
                }
            })
            .collect();
        Ok(RenderedView {
            shard,
            im_id,
            rgb,
            frame,
            gt,
            camera: ImageCamera {
                cam_K: self.camera.k_row_major(),
                depth_scale: self.depth_scale,
                cam_R_w2c: Some(view.r_row_major()),
                cam_t_w2c: Some(view.t.to_array()),
            },
            plane_view: draws.on_plane.then_some(*view),
            room: s.scene.room.clone(),
            recon_views: lists.recon_views,
        })
    }
}
