//! The pipeline's CPU stages run alone, without a GPU: the label stage on a frame made by the CPU
//! rasteriser (against the label functions called directly and the rasteriser's own buffers), and the
//! shard writer on records made by hand (both layouts, tar members against the files, the manifest
//! verifying, an abandoned shard leaving nothing behind).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;
use vapo_synth::dataset::bop::{GtInstance, ImageCamera};
use vapo_synth::dataset::manifest::Manifest;
use vapo_synth::dataset::rle::{decode_rle, Rle};
use vapo_synth::dataset::shard_writer::{
    EncodedImage, ImageRecord, ManifestBase, OutputFolder, SPLIT,
};
use vapo_synth::dataset::shards::{manifest_path, Layout};
use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::labels::instance::{label_instance, KeypointSet, LabelTables};
use vapo_synth::labels::{LabelParams, MaskView};
use vapo_synth::objects::card::{CardParams, CardSource, ObjectCard};
use vapo_synth::objects::{Builtin, ModelInfo};
use vapo_synth::pipeline::cards::Cards;
use vapo_synth::pipeline::label_stage::LabelStage;
use vapo_synth::pipeline::render_stage::RenderedView;
use vapo_synth::pipeline::spec::{DepthFormat, RgbFormat};
use vapo_synth::render::cpu_raster::{rasterise, RasterInstance};
use vapo_synth::render::frame::{BitMask, FullSilhouette, GeometryFrame};

const N: usize = 64;

fn card(b: Builtin) -> ObjectCard {
    let mesh = b.mesh();
    let info = ModelInfo::compute(&mesh.positions);
    let params = CardParams {
        n: N,
        k: 10,
        c: 0.85,
    };
    let source = CardSource {
        file: format!("builtin:{}", b.name()),
        sha256: "-".into(),
    };
    ObjectCard::build(b.id(), &mesh, &info, params, source, Path::new("-")).unwrap()
}

fn pose(rx: f64, t: [f64; 3]) -> Pose {
    Pose {
        r: glam::DMat3::from_rotation_x(rx) * glam::DMat3::from_rotation_z(0.4),
        t: glam::DVec3::from_array(t),
    }
}

#[test]
fn the_label_stage_labels_a_cpu_frame_as_the_label_functions_do() {
    let camera = Camera {
        width: 320,
        height: 240,
        ..Camera::LINEMOD
    };
    let (mug, brick) = (Builtin::Mug, Builtin::Brick);
    let objects = [
        (mug, pose(0.3, [0.0, 0.0, 600.0])),
        (brick, pose(1.1, [30.0, 10.0, 450.0])),
    ];
    let meshes: Vec<_> = objects.iter().map(|(b, _)| b.mesh()).collect();
    let instances: Vec<RasterInstance> = meshes
        .iter()
        .zip(&objects)
        .map(|(m, (_, p))| RasterInstance {
            positions: &m.positions,
            triangles: &m.triangles,
            pose: *p,
        })
        .collect();
    let raster = rasterise(&camera, &instances);
    let (w, h) = (camera.width, camera.height);
    let frame = GeometryFrame {
        width: w,
        height: h,
        ids: raster.ids.clone(),
        depth: raster.depth.clone(),
        masks: raster
            .silhouettes
            .iter()
            .map(|s| BitMask::from_bytes(w, h, s))
            .collect(),
        full: raster
            .silhouettes
            .iter()
            .map(|s| {
                let m = BitMask::from_bytes(w, h, s);
                FullSilhouette {
                    px_count: m.count(),
                    bbox: m.bbox(0, 0),
                }
            })
            .collect(),
        instance_depth: None,
    };
    let gt: Vec<GtInstance> = objects
        .iter()
        .map(|(b, p)| GtInstance {
            cam_R_m2c: p.r_row_major(),
            cam_t_m2c: p.t.to_array(),
            obj_id: b.id(),
        })
        .collect();
    let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
    let view = RenderedView {
        shard: 2,
        im_id: 5,
        rgb: rgb.clone(),
        frame,
        gt: gt.clone(),
        camera: ImageCamera {
            cam_K: camera.k_row_major(),
            depth_scale: 0.1,
            cam_R_w2c: None,
            cam_t_w2c: None,
        },
        plane_view: None,
        room: None,
        recon_views: None,
    };
    let mut cards = Cards::new();
    for b in [mug, brick] {
        let c = card(b);
        let tables = LabelTables::new(&c);
        cards.insert(b.id(), (c, tables));
    }
    let params = LabelParams::default();
    let stage = LabelStage {
        camera,
        cards: &cards,
        occlusion_range: None,
        occlusion_by_keypoints: false,
        params,
        rgb: RgbFormat::Png,
        jpeg_quality: 95,
        jpeg_chroma: Default::default(),
        depth: DepthFormat::Png,
        depth_scale: 0.1,
        keypoints: N,
    };
    let (record, counts) = stage.run(view).unwrap();
    assert_eq!((record.im_id, record.gt.len()), (5, 2));
    assert_eq!(counts.depth_overflow, 0);

    // Images: the PNG holds the RGB given; the depth PNG the rasteriser's Z in 0.1 mm.
    let decoded = image::load_from_memory(&record.rgb.bytes)
        .unwrap()
        .to_rgb8();
    assert_eq!((record.rgb.ext, decoded.as_raw()), ("png", &rgb));
    let depth = image::load_from_memory(&record.depth.bytes)
        .unwrap()
        .to_luma16();
    for (p, (&z, &d)) in raster.depth.iter().zip(depth.as_raw()).enumerate() {
        let want = if raster.ids[p] == 0 {
            0
        } else {
            (z as f64 / 0.1).round() as u16
        };
        assert_eq!(d, want, "pixel {p}");
    }
    // Masks and gt_info from the frame: the brick occludes the mug.
    let kp = vapo_synth::util::npz::read_npz(&record.kp_npz).unwrap();
    let v = kp["v"].to_u8().unwrap();
    let fallback = kp["fallback"].to_u8().unwrap();
    for (k, (b, p)) in objects.iter().enumerate() {
        let visible = raster.visible_mask(k);
        assert_eq!(record.masks_visib[k], visible, "instance {k}");
        assert_eq!(record.masks[k], raster.silhouettes[k], "instance {k}");
        let n_visible = visible.iter().filter(|&&x| x != 0).count() as u64;
        assert_eq!(record.gt_info[k].px_count_visib, n_visible);
        assert!(n_visible > 0);
        let (c, tables) = &cards[&b.id()];
        let direct = label_instance(
            &KeypointSet::new(c, tables),
            p,
            &camera,
            &MaskView::new(w, h, &visible).unwrap(),
            &params,
        );
        assert_eq!(&v[k * N..(k + 1) * N], &direct.v[..], "instance {k}");
        assert_eq!(fallback[k], direct.fallback as u8);
        assert_eq!(record.kp_info[k].obj_id, b.id());
    }
    let mug_visib = record.gt_info[0].visib_fract;
    assert!(mug_visib > 0.0 && mug_visib < 1.0, "{mug_visib}");
}

/// An image of `w x h` whose masks are a rectangle per instance.
fn record(im_id: u32, w: u32, h: u32, instances: usize) -> ImageRecord {
    let rect = |k: usize| -> Vec<u8> {
        (0..w * h)
            .map(|p| {
                let (i, j) = (p % w, p / w);
                if i as usize % 4 == k && j > 1 {
                    255
                } else {
                    0
                }
            })
            .collect()
    };
    let masks: Vec<Vec<u8>> = (0..instances).map(rect).collect();
    ImageRecord {
        im_id,
        width: w,
        height: h,
        rgb: EncodedImage {
            bytes: vec![im_id as u8; 10],
            ext: "jpg",
        },
        depth: EncodedImage {
            bytes: vec![1, 2, 3, im_id as u8],
            ext: "png",
        },
        kp_npz: vec![9, im_id as u8],
        masks_visib: masks.clone(),
        masks,
        gt: (0..instances)
            .map(|k| GtInstance {
                cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                cam_t_m2c: [0.0, 0.0, 500.0 + k as f64],
                obj_id: k as u32 + 1,
            })
            .collect(),
        camera: ImageCamera {
            cam_K: [500.0, 0.0, 4.0, 0.0, 500.0, 3.0, 0.0, 0.0, 1.0],
            depth_scale: 0.1,
            cam_R_w2c: None,
            cam_t_w2c: None,
        },
        gt_info: vec![],
        kp_info: vec![],
        recon_views: None,
    }
}

fn tar_members(path: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut a = tar::Archive::new(std::fs::File::open(path).unwrap());
    for e in a.entries().unwrap() {
        let mut e = e.unwrap();
        let name = e.path().unwrap().to_string_lossy().into_owned();
        let mut bytes = Vec::new();
        e.read_to_end(&mut bytes).unwrap();
        out.insert(name, bytes);
    }
    out
}

fn base() -> ManifestBase {
    ManifestBase {
        spec_sha256: "spec".into(),
        inputs_sha256: "inputs".into(),
        inputs: Vec::new(),
        adapter: vapo_synth::render::gpu::AdapterReport {
            name: "none".into(),
            ..Default::default()
        },
        denoiser: None,
    }
}

#[test]
fn the_shard_writer_writes_a_bop_chunk_its_tar_and_a_manifest_that_verifies() {
    let tmp = tempfile::tempdir().unwrap();
    let folder = OutputFolder::new(tmp.path(), Layout::Bop);
    folder.write_index([2u64].into_iter()).unwrap();
    let shard = folder.begin(0, 0..2).unwrap();
    // Any order, and only the last image completes the shard.
    assert!(!shard.write_image(&record(1, 8, 6, 2)).unwrap());
    assert!(shard.write_image(&record(0, 8, 6, 1)).unwrap());
    let m = shard.finish(&base()).unwrap();
    assert_eq!((m.shard, m.first_image, m.images), (0, 0, 2));
    assert_eq!(m.tar, "tars/train_pbr_000000.tar");
    Manifest::read(&tmp.path().join(manifest_path(0)))
        .unwrap()
        .verify(tmp.path(), "spec", "inputs")
        .unwrap();
    let chunk = tmp.path().join(SPLIT).join("000000");
    let gt: serde_json::Value =
        serde_json::from_slice(&std::fs::read(chunk.join("scene_gt.json")).unwrap()).unwrap();
    assert_eq!(gt["1"].as_array().unwrap().len(), 2);
    assert_eq!(gt["0"][0]["obj_id"], 1);
    let members = tar_members(&tmp.path().join(&m.tar));
    for name in [
        "rgb/000001.jpg",
        "depth/000000.png",
        "kp/000001.npz",
        "mask/000001_000001.png",
        "mask_visib/000000_000000.png",
        "scene_camera.json",
        "scene_gt_info.json",
        "scene_kp_info.json",
    ] {
        let bytes = &members[&format!("train_pbr/000000/{name}")];
        assert_eq!(bytes, &std::fs::read(chunk.join(name)).unwrap(), "{name}");
    }
    // Every listed file is in the manifest, the tar last.
    assert_eq!(m.files.len(), members.len() + 1);
    assert!(!folder.tmp_dir(0).exists());
}

#[test]
fn the_shard_writer_writes_webdataset_members_and_abandoned_shards_leave_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let folder = OutputFolder::new(tmp.path(), Layout::Webdataset);
    folder.write_index([1u64, 1].into_iter()).unwrap();
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("key_to_shard.json")).unwrap())
            .unwrap();
    assert_eq!(index["000001_000000"], "shard-000001.tar");
    let shard = folder.begin(1, 1..2).unwrap();
    let r = record(0, 8, 6, 3);
    assert!(shard.write_image(&r).unwrap());
    let m = shard.finish(&base()).unwrap();
    let members = tar_members(&tmp.path().join("shard-000001.tar"));
    let names: Vec<&str> = members.keys().map(|s| s.as_str()).collect();
    assert_eq!(
        names,
        [
            "000001_000000.camera.json",
            "000001_000000.depth.png",
            "000001_000000.gt.json",
            "000001_000000.gt_info.json",
            "000001_000000.kp.npz",
            "000001_000000.kp_info.json",
            "000001_000000.mask.json",
            "000001_000000.mask_visib.json",
            "000001_000000.rgb.jpg",
        ]
    );
    assert_eq!(m.files.len(), 1, "a webdataset shard is its tar");
    let rles: BTreeMap<usize, Rle> =
        serde_json::from_slice(&members["000001_000000.mask_visib.json"]).unwrap();
    for (k, mask) in r.masks_visib.iter().enumerate() {
        assert_eq!(&decode_rle(&rles[&k]).unwrap(), mask, "instance {k}");
    }
    // A run stopped mid-shard: its temporary folder goes, and nothing of the shard is left.
    let stopped = folder.begin(0, 0..1).unwrap();
    stopped.abandon();
    assert!(!folder.tmp_dir(0).exists());
    assert!(!tmp.path().join("shard-000000.tar").exists());
    folder.clear(1).unwrap();
    assert!(!tmp.path().join("shard-000001.tar").exists());
    assert!(!tmp.path().join(manifest_path(1)).exists());
}
