//! scene_gt_info of a hand-built scene, rendered by the GPU renderer, against values computed by hand
//! (bop_toolkit's `calc_gt_info` rules, DESIGN section 7).

mod common;

use common::square;
use glam::{DMat3, DVec3};
use vapo_synth::dataset::gt_info::GtInfo;
use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::pipeline::frame_gt::{frame_gt, VisibilityRule};
use vapo_synth::render::frame::DrawInstance;
use vapo_synth::render::gpu::{GeometryOptions, GpuRenderer};

fn info(bbox_obj: [i64; 4], bbox_visib: [i64; 4], all: u64, valid: u64, visib: u64) -> GtInfo {
    GtInfo {
        bbox_obj,
        bbox_visib,
        px_count_all: all,
        px_count_valid: valid,
        px_count_visib: visib,
        visib_fract: if all > 0 {
            visib as f64 / all as f64
        } else {
            0.0
        },
    }
}

#[test]
fn scene_gt_info_of_a_hand_built_scene_equals_hand_computed_values() {
    // 64 x 48 pixels; at Z = 100 a model point (x, y) projects to (32 + x, 24 + y), at Z = 200 to
    // (32 + x/2, 24 + y/2). Projected edges sit on integers, never on pixel centres.
    let cam = Camera {
        fx: 100.0,
        fy: 100.0,
        cx: 32.0,
        cy: 24.0,
        width: 64,
        height: 48,
    };
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    // A: partly outside on the left: u in [-18, 12], v in [19, 29].
    let a = square(-50.0, -20.0, -5.0, 5.0);
    // B: behind C, fully hidden: at Z = 200, u in [32, 37], v in [22, 27].
    let b = square(0.0, 10.0, -4.0, 6.0);
    // C: the occluder: u in [22, 52], v in [14, 34].
    let c = square(-10.0, 20.0, -10.0, 10.0);
    // D: nothing visible, right of the image (inside bop_toolkit's 3x canvas): u in [70, 90].
    let d = square(38.0, 58.0, -5.0, 5.0);
    for (k, (p, t)) in [a, b, c, d].iter().enumerate() {
        gpu.upload_mesh(k as u64, p, t).unwrap();
    }
    let at = |mesh: u64, z: f64| DrawInstance {
        mesh,
        pose: Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, z)),
    };
    let scene = [at(0, 100.0), at(1, 200.0), at(2, 100.0), at(3, 100.0)];
    let frame = gpu
        .render_geometry(&cam, &scene, GeometryOptions::default())
        .unwrap();
    let valid = |p: usize| frame.depth[p] > 0.0;
    let gt = frame_gt(&frame, &cam, VisibilityRule::IdBuffer, &valid).unwrap();
    let expected = [
        // A: whole silhouette columns -18..=11 (30) x rows 19..=28 (10); 12 columns inside the image.
        info([-18, 19, 29, 9], [0, 19, 11, 9], 300, 120, 120),
        // B: columns 32..=36 x rows 22..=26, all behind C.
        info([-1; 4], [-1; 4], 25, 25, 0),
        // C: columns 22..=51 x rows 14..=33, all visible.
        info([22, 14, 29, 19], [22, 14, 29, 19], 600, 600, 600),
        // D: columns 70..=89 x rows 19..=28, none inside the image.
        info([-1; 4], [-1; 4], 200, 0, 0),
    ];
    for (k, (got, want)) in gt.gt_info.iter().zip(&expected).enumerate() {
        assert_eq!(got, want, "instance {k}");
    }
    // Masks: A's full mask in the image is its visible mask; B's mask is its silhouette, its mask_visib empty.
    assert_eq!(gt.masks[0], gt.masks_visib[0]);
    assert_eq!(gt.masks[1].iter().filter(|&&v| v == 255).count(), 25);
    assert!(gt.masks_visib[1].iter().all(|&v| v == 0));
    assert!(gt.masks[3].iter().all(|&v| v == 0));
    // The JSON keys and values as bop_toolkit writes them.
    let json = serde_json::to_string(&gt.gt_info[0]).unwrap();
    assert_eq!(
        json,
        r#"{"bbox_obj":[-18,19,29,9],"bbox_visib":[0,19,11,9],"px_count_all":300,"px_count_valid":120,"px_count_visib":120,"visib_fract":0.4}"#
    );
}
