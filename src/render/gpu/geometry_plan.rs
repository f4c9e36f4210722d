//! A geometry frame planned on the CPU before anything is recorded: each instance's id/depth draw and
//! cull mode, a whole-silhouette window for each annotated instance that can leave the image, where each
//! bit plane lives in the read-back buffer, and the sizes the adapter must allow; and the frame decoded
//! from the read-back bytes by that plan.

use super::mesh_cache::{GpuMesh, MeshCache};
use super::uniforms::{mat, GeometryDrawUniform};
use super::{GeometryOptions, GpuError};
use crate::geometry::Camera;
use crate::render::frame::{
    beyond_near_plane, silhouette_window, BitMask, DrawInstance, FullSilhouette, GeometryFrame,
    SilhouetteWindow,
};
use crate::render::NEAR_MM;

/// One draw of a frame: which mesh, its uniforms (where its planes live) and its cull mode (an index
/// into [`CULL_MODES`](super::mesh_cache::CULL_MODES)).
pub(super) struct PlannedDraw<'a> {
    pub(super) mesh: &'a GpuMesh,
    pub(super) uniform: GeometryDrawUniform,
    pub(super) cull: usize,
}

/// A whole-silhouette draw of instance `k` into the window `(ox, oy, w, h)` around it.
pub(super) struct WindowDraw<'a> {
    pub(super) k: usize,
    pub(super) ox: i64,
    pub(super) oy: i64,
    pub(super) w: u32,
    pub(super) h: u32,
    pub(super) draw: PlannedDraw<'a>,
}

/// What a frame draws and reads back, planned on the CPU before anything is recorded.
pub(super) struct FramePlan<'a> {
    pub(super) width: u32,
    pub(super) height: u32,
    /// One id/depth draw per instance.
    pub(super) draws: Vec<PlannedDraw<'a>>,
    /// A whole-silhouette draw for each annotated instance that can leave the image.
    pub(super) windows: Vec<WindowDraw<'a>>,
    /// Whole silhouettes known without drawing (empty windows).
    pub(super) fulls: Vec<Option<FullSilhouette>>,
    pub(super) plane_words: u32,
    pub(super) canvas_size: (u32, u32),
    pub(super) bits_bytes: u64,
    pub(super) depth_bytes: u64,
    pub(super) instance_depth: bool,
}

/// The adapter's limits a plan must fit.
#[derive(Debug, Clone, Copy)]
pub(super) struct PlanLimits {
    /// Largest side of a 2D texture.
    pub(super) max_texture: u32,
    /// Largest storage buffer binding (and buffer).
    pub(super) max_storage: u64,
}

impl PlanLimits {
    /// Plans the draws of a frame: one id/depth draw per instance, plus a whole-silhouette draw for
    /// those that can leave the image. Bit planes: first the in-image ones, then one per window.
    pub(super) fn plan<'m>(
        &self,
        adapter: &str,
        meshes: &'m MeshCache,
        camera: &Camera,
        instances: &[DrawInstance],
        options: GeometryOptions,
    ) -> Result<FramePlan<'m>, GpuError> {
        let (w, h) = (camera.width, camera.height);
        if w == 0 || h == 0 || 3 * w.max(h) > self.max_texture {
            return Err(GpuError::InvalidRequest(format!(
                "image size {w}x{h}: each side must be at least 1 and at most {} (a third of the adapter's \
                 largest texture, for the whole-silhouette canvas)",
                self.max_texture / 3
            )));
        }
        if instances.len() >= u32::MAX as usize / 2 {
            return Err(GpuError::InvalidRequest("too many instances".into()));
        }
        let plane_words = BitMask::word_count(w, h) as u32;
        let image_clip = camera.clip_from_camera(0, 0, w, h, NEAR_MM);
        let mut plan = FramePlan {
            width: w,
            height: h,
            draws: Vec::with_capacity(instances.len()),
            windows: Vec::new(),
            fulls: vec![None; instances.len()],
            plane_words,
            canvas_size: (1, 1),
            bits_bytes: 0,
            depth_bytes: 4,
            instance_depth: options.instance_depth,
        };
        let mut words = plane_words as u64 * instances.len() as u64;
        for (k, inst) in instances.iter().enumerate() {
            let mesh = meshes.get(inst.mesh).ok_or_else(|| {
                GpuError::InvalidRequest(format!(
                    "instance {k} uses mesh {} which was not uploaded",
                    inst.mesh
                ))
            })?;
            let model = inst.pose.to_mat4();
            let cull = mesh.cull_index(
                inst.pose.r.determinant() < 0.0,
                beyond_near_plane(&inst.pose, mesh.bbox.0, mesh.bbox.1, NEAR_MM),
            );
            let depth_plane = if options.instance_depth {
                (k as u64 * w as u64 * h as u64) as u32
            } else {
                u32::MAX
            };
            plan.draws.push(PlannedDraw {
                mesh,
                uniform: GeometryDrawUniform {
                    clip_from_model: mat((image_clip * model).as_mat4()),
                    canvas_width: w,
                    plane_word: (plane_words as u64 * k as u64) as u32,
                    id: k as u32 + 1,
                    depth_plane,
                },
                cull,
            });
            let window = if options.annotated.is_some_and(|n| k >= n) {
                SilhouetteWindow::InsideImage
            } else {
                silhouette_window(camera, &inst.pose, mesh.bbox.0, mesh.bbox.1, NEAR_MM)
            };
            match window {
                SilhouetteWindow::InsideImage => {}
                SilhouetteWindow::Empty => {
                    plan.fulls[k] = Some(FullSilhouette {
                        px_count: 0,
                        bbox: None,
                    })
                }
                SilhouetteWindow::Window {
                    ox,
                    oy,
                    w: ww,
                    h: wh,
                } => {
                    let clip = camera.clip_from_camera(ox, oy, ww, wh, NEAR_MM);
                    let uniform = GeometryDrawUniform {
                        clip_from_model: mat((clip * model).as_mat4()),
                        canvas_width: ww,
                        plane_word: words as u32,
                        id: k as u32 + 1,
                        depth_plane: u32::MAX,
                    };
                    plan.windows.push(WindowDraw {
                        k,
                        ox,
                        oy,
                        w: ww,
                        h: wh,
                        draw: PlannedDraw {
                            mesh,
                            uniform,
                            cull,
                        },
                    });
                    words += BitMask::word_count(ww, wh) as u64;
                    plan.canvas_size = (plan.canvas_size.0.max(ww), plan.canvas_size.1.max(wh));
                }
            }
        }
        if words > u32::MAX as u64 / 2 {
            return Err(GpuError::InvalidRequest(format!(
                "{} instances at {w}x{h} need too many silhouette words",
                instances.len()
            )));
        }
        plan.bits_bytes = words * 4;
        if options.instance_depth {
            plan.depth_bytes = instances.len() as u64 * w as u64 * h as u64 * 4;
        }
        for (what, bytes) in [
            ("silhouette planes", plan.bits_bytes),
            ("per-instance depth", plan.depth_bytes),
        ] {
            if bytes > self.max_storage {
                return Err(GpuError::InvalidRequest(format!(
                    "{} instances at {w}x{h} need {bytes} bytes of {what}; {adapter} allows {} per buffer \
                     (render fewer instances per frame or smaller images)",
                    instances.len(),
                    self.max_storage
                )));
            }
        }
        Ok(plan)
    }
}

/// The frame from the read-back bytes (the unpadded id/depth image, the bit planes, the per-instance
/// depth planes).
pub(super) fn assemble_frame(plan: FramePlan, bytes: &[Vec<u8>]) -> GeometryFrame {
    let (w, h) = (plan.width, plan.height);
    let n_px = w as usize * h as usize;
    let mut ids = Vec::with_capacity(n_px);
    let mut depth = Vec::with_capacity(n_px);
    for px in bytes[0].chunks_exact(8) {
        let id = u32::from_le_bytes(px[0..4].try_into().expect("4 bytes"));
        ids.push(id);
        depth.push(if id == 0 {
            0.0
        } else {
            f32::from_bits(u32::from_le_bytes(px[4..8].try_into().expect("4 bytes")))
        });
    }
    let all_words: Vec<u32> = bytes[1]
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
        .collect();
    let plane = |start: usize, ww: u32, wh: u32| {
        let n = BitMask::word_count(ww, wh);
        BitMask::from_words(ww, wh, all_words[start..start + n].to_vec()).expect("sized")
    };
    let masks: Vec<BitMask> = (0..plan.draws.len())
        .map(|k| plane(k * plan.plane_words as usize, w, h))
        .collect();
    let mut fulls = plan.fulls;
    for win in &plan.windows {
        let m = plane(win.draw.uniform.plane_word as usize, win.w, win.h);
        fulls[win.k] = Some(FullSilhouette {
            px_count: m.count(),
            bbox: m.bbox(win.ox, win.oy),
        });
    }
    let full = fulls
        .into_iter()
        .zip(&masks)
        .map(|(f, m)| {
            f.unwrap_or_else(|| FullSilhouette {
                px_count: m.count(),
                bbox: m.bbox(0, 0),
            })
        })
        .collect();
    let instance_depth = plan.instance_depth.then(|| {
        bytes[2]
            .chunks_exact(4)
            .map(|b| {
                let inv = u32::from_le_bytes(b.try_into().expect("4 bytes"));
                if inv == 0 {
                    0.0
                } else {
                    f32::from_bits(!inv)
                }
            })
            .collect::<Vec<f32>>()
            .chunks_exact(n_px)
            .map(|c| c.to_vec())
            .collect()
    });
    GeometryFrame {
        width: w,
        height: h,
        ids,
        depth,
        masks,
        full,
        instance_depth,
    }
}
