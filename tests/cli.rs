//! The real binary on temporary folders: `fixture`, `prepare`, `label`, and bad datasets.

mod common;

use common::{bin, snapshot};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("binary runs")
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(
        o.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fail(args: &[&str]) -> String {
    let o = run(args);
    assert!(
        !o.status.success(),
        "{args:?} succeeded, expected a failure"
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fixture(root: &Path, scenes: u32, images: u32) {
    ok(&[
        "fixture",
        "--out",
        root.to_str().unwrap(),
        "--scenes",
        &scenes.to_string(),
        "--images",
        &images.to_string(),
        "--objects",
        "3",
        "--seed",
        "1",
    ]);
}

#[test]
fn fixture_then_label_writes_every_label_file_and_is_idempotent() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    fixture(&root, 2, 4);
    let before = snapshot(&root);
    let msg = ok(&[
        "label",
        "--dataset",
        root.to_str().unwrap(),
        "--split",
        "train",
    ]);
    assert!(
        msg.contains("labelled 8 images, 24 instances in 2 scenes"),
        "{msg}"
    );
    let after = snapshot(&root);
    // Originals untouched; the new files are exactly the cards and label files.
    for (p, b) in &before {
        let now = after
            .iter()
            .find(|(q, _)| q == p)
            .expect("original still there");
        assert_eq!(&now.1, b, "{} changed", p.display());
    }
    let added: Vec<String> = after
        .iter()
        .filter(|(p, _)| !before.iter().any(|(q, _)| q == p))
        .map(|(p, _)| p.display().to_string())
        .collect();
    for a in &added {
        assert!(
            a.starts_with("models_kp/") || a.contains("/kp/") || a.ends_with("scene_kp_info.json"),
            "unexpected file {a}"
        );
    }
    assert_eq!(added.iter().filter(|a| a.contains("/kp/")).count(), 8);
    // Labelling again (cards now cached) gives the same bytes.
    let msg = ok(&[
        "label",
        "--dataset",
        root.to_str().unwrap(),
        "--split",
        "train",
    ]);
    assert!(msg.contains("0 cards prepared"), "{msg}");
    assert_eq!(snapshot(&root), after);
}

#[test]
fn prepare_builtin_writes_loadable_cards() {
    let tmp = tempfile::tempdir().unwrap();
    let out = ok(&[
        "prepare",
        "--builtin",
        "all",
        "--n",
        "128",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    let _ = out;
    for id in 1..=6u32 {
        let card = vapo_synth::objects::ObjectCard::load(tmp.path(), id).unwrap();
        assert_eq!(card.n(), 128);
    }
    let e = fail(&[
        "prepare",
        "--builtin",
        "teapot",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    assert!(e.contains("unknown object `teapot`"), "{e}");
    let e = fail(&[
        "prepare",
        "--builtin",
        "mug",
        "--k",
        "200",
        "--n",
        "100",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    assert!(e.contains("k: must be in 1..100"), "{e}");
}

/// A broken dataset: `label` names the problem and leaves no label file behind.
#[test]
fn bad_datasets_are_reported_with_their_path_and_leave_nothing_partial() {
    type Break = fn(&Path);
    let cases: Vec<(&str, Break, Vec<&str>)> = vec![
        (
            "missing mask",
            |r| std::fs::remove_file(r.join("train/000001/mask_visib/000002_000001.png")).unwrap(),
            vec!["mask_visib/000002_000001.png", "cannot read"],
        ),
        (
            "corrupt mask",
            |r| {
                std::fs::write(
                    r.join("train/000001/mask_visib/000001_000000.png"),
                    b"\x89PNG garbage",
                )
                .unwrap()
            },
            vec!["000001_000000.png", "not a valid PNG"],
        ),
        (
            "bad json",
            |r| std::fs::write(r.join("train/000001/scene_gt.json"), "{\"0\": [}").unwrap(),
            vec!["scene_gt.json", "line 1 column"],
        ),
        (
            "unknown object",
            |r| {
                let p = r.join("train/000001/scene_gt.json");
                let s =
                    std::fs::read_to_string(&p)
                        .unwrap()
                        .replacen("\"obj_id\":", "\"obj_id\":9", 1);
                std::fs::write(p, s).unwrap();
            },
            vec!["has no obj_", "used in scene_gt"],
        ),
        (
            "camera missing image",
            |r| {
                std::fs::write(r.join("train/000001/scene_camera.json"), "{}").unwrap();
            },
            vec!["scene_camera.json", "has no entry for image 0"],
        ),
        (
            "mask size",
            |r| {
                let png = vapo_synth::dataset::mask_png::encode_gray_png(10, 10, &[0u8; 100]);
                std::fs::write(r.join("train/000001/mask_visib/000000_000000.png"), png).unwrap();
            },
            vec!["000000_000000.png", "is 10x10, the camera is 640x480"],
        ),
    ];
    for (name, breaker, expect) in cases {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("ds");
        fixture(&root, 1, 3);
        breaker(&root);
        let e = fail(&[
            "label",
            "--dataset",
            root.to_str().unwrap(),
            "--split",
            "train",
        ]);
        for x in expect {
            assert!(e.contains(x), "{name}: expected `{x}` in: {e}");
        }
        let scene = root.join("train/000001");
        assert!(!scene.join("kp").exists(), "{name}: kp/ left behind");
        assert!(
            !scene.join("scene_kp_info.json").exists(),
            "{name}: scene_kp_info.json left behind"
        );
        let leftovers: Vec<_> = std::fs::read_dir(&scene)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
            .collect();
        assert!(
            leftovers.is_empty(),
            "{name}: temporary files left: {leftovers:?}"
        );
    }
    let e = fail(&["label", "--dataset", "/nonexistent/ds", "--split", "train"]);
    assert!(e.contains("/nonexistent/ds/train"), "{e}");
}

#[test]
fn keep_going_labels_the_good_scenes_and_still_fails() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    fixture(&root, 3, 2);
    std::fs::remove_file(root.join("train/000002/mask_visib/000001_000002.png")).unwrap();
    let e = fail(&[
        "label",
        "--dataset",
        root.to_str().unwrap(),
        "--split",
        "train",
        "--keep-going",
    ]);
    assert!(
        e.contains("labelled 4 images, 12 instances in 2 scenes"),
        "{e}"
    );
    assert!(e.contains("000002/mask_visib/000001_000002.png"), "{e}");
    assert!(root.join("train/000001/kp/000001.npz").exists());
    assert!(root.join("train/000003/scene_kp_info.json").exists());
    assert!(!root.join("train/000002/kp").exists());
}

/// `--visibility raytraced` replaces V_in by exact self-occlusion; `--external depth` takes V_ex from the
/// depth images. Both checked against an independent computation from the files.
#[test]
fn raytraced_and_depth_visibility_options() {
    use vapo_synth::dataset::bop::read_scene_gt;
    use vapo_synth::dataset::depth_png::read_depth_png;
    use vapo_synth::geometry::Camera;
    use vapo_synth::objects::source::load_mesh_file;
    use vapo_synth::raytrace::visibility::raytraced_visibility;
    use vapo_synth::raytrace::MeshBvh;
    use vapo_synth::util::npz::read_npz;
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    // Mug (1) and rock (5): asymmetric, so the canonical pose is the annotated one.
    ok(&[
        "fixture",
        "--out",
        root.to_str().unwrap(),
        "--ids",
        "1,5",
        "--images",
        "3",
        "--objects",
        "2",
        "--seed",
        "4",
    ]);
    let r = root.to_str().unwrap();
    ok(&["label", "--dataset", r, "--split", "train"]);
    let scene = root.join("train/000001");
    let default_kp: Vec<_> = (0..3)
        .map(|im| read_npz(&std::fs::read(scene.join(format!("kp/{im:06}.npz"))).unwrap()).unwrap())
        .collect();
    ok(&[
        "label",
        "--dataset",
        r,
        "--split",
        "train",
        "--visibility",
        "raytraced",
        "--external",
        "depth",
        "--depth-tolerance",
        "2",
    ]);
    let gt = read_scene_gt(&scene.join("scene_gt.json")).unwrap();
    let cam = Camera::LINEMOD;
    let mut hidden = 0;
    let mut ex_agree = (0usize, 0usize);
    for (im, insts) in &gt {
        let kp = read_npz(&std::fs::read(scene.join(format!("kp/{im:06}.npz"))).unwrap()).unwrap();
        let v_in = kp["v_in"].to_u8().unwrap();
        let v_ex = kp["v_ex"].to_u8().unwrap();
        let base_ex = default_kp[*im as usize]["v_ex"].to_u8().unwrap();
        let base_in = default_kp[*im as usize]["v_in"].to_u8().unwrap();
        let depth = read_depth_png(&scene.join(format!("depth/{im:06}.png")), 0.1).unwrap();
        for (k, inst) in insts.iter().enumerate() {
            let card = vapo_synth::objects::ObjectCard::load(&root.join("models_kp"), inst.obj_id)
                .unwrap();
            let mesh =
                load_mesh_file(&root.join(format!("models/obj_{:06}.ply", inst.obj_id))).unwrap();
            let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
            let pose = inst.pose();
            let truth = raytraced_visibility(
                &bvh,
                &card.keypoints,
                pose.camera_centre_in_model(),
                1e-3 * card.info.diameter,
            );
            let n = card.n();
            assert_eq!(
                &v_in[k * n..(k + 1) * n],
                &truth[..],
                "image {im} instance {k}: V_in is not the ray-traced one"
            );
            hidden += (0..n)
                .filter(|&i| base_in[k * n + i] == 1 && truth[i] == 0)
                .count();
            for (i, p) in card.keypoints.iter().enumerate() {
                let x = pose.apply(*p);
                let want = match cam.pixel_of(cam.project(x)) {
                    Some((u, v)) if x.z > 0.0 => {
                        let d = depth.mm[(v * cam.width + u) as usize] as f64;
                        if d > 0.0 {
                            (x.z - d).abs() <= 2.0
                        } else {
                            false
                        }
                    }
                    _ => false,
                };
                // Missing depth falls back to the mask, which is empty where depth is missing here.
                assert_eq!(
                    v_ex[k * n + i] == 1,
                    want,
                    "image {im} instance {k} keypoint {i}"
                );
                if v_ex[k * n + i] == 1 {
                    ex_agree.1 += 1;
                    ex_agree.0 += (base_ex[k * n + i] == 1) as usize;
                }
            }
        }
    }
    assert!(
        hidden > 0,
        "the mug's handle should hide some back-face-visible keypoints"
    );
    // Depth-visible keypoints are (but for silhouette edges) inside the visible mask; the converse does not
    // hold, since depth also sees self-occlusion.
    assert!(
        ex_agree.1 > 100 && ex_agree.0 as f64 > 0.95 * ex_agree.1 as f64,
        "{ex_agree:?}"
    );
}

/// Reads a grey 8-bit mask PNG as booleans.
fn mask_pixels(path: &Path) -> Vec<bool> {
    let m = vapo_synth::dataset::mask_png::read_mask_png(path).unwrap();
    m.data.iter().map(|&v| v != 0).collect()
}

#[test]
fn render_gt_never_overwrites_and_reproduces_the_fixture_masks_of_a_dataset_without_them() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    fixture(&root, 1, 6);
    let ds = root.to_str().unwrap();
    let before = snapshot(&root);
    let msg = fail(&["render-gt", "--dataset", ds, "--split", "train"]);
    assert!(msg.contains("--overwrite"), "{msg}");
    assert_eq!(
        snapshot(&root),
        before,
        "a refused render-gt wrote something"
    );

    // A dataset without masks: render-gt makes them (exclusive, from the id buffer) and labels them.
    let scene = root.join("train/000001");
    let cpu: Vec<(PathBuf, Vec<bool>)> = ["mask", "mask_visib"]
        .iter()
        .flat_map(|k| std::fs::read_dir(scene.join(k)).unwrap().flatten())
        .map(|e| (e.path(), mask_pixels(&e.path())))
        .collect();
    std::fs::remove_dir_all(scene.join("mask")).unwrap();
    std::fs::remove_dir_all(scene.join("mask_visib")).unwrap();
    ok(&[
        "render-gt",
        "--dataset",
        ds,
        "--split",
        "train",
        "--ignore-depth",
        "--n",
        "64",
    ]);
    let (mut union, mut differ) = (0usize, 0usize);
    for (path, cpu_mask) in &cpu {
        let gpu_mask = mask_pixels(path);
        union += cpu_mask
            .iter()
            .zip(&gpu_mask)
            .filter(|(a, b)| **a || **b)
            .count();
        differ += cpu_mask
            .iter()
            .zip(&gpu_mask)
            .filter(|(a, b)| a != b)
            .count();
    }
    assert!(union > 10_000, "{union}");
    assert!(
        differ * 1000 <= union,
        "GPU and CPU masks differ on {differ} of {union} pixels"
    );
    assert_eq!(std::fs::read_dir(scene.join("kp")).unwrap().count(), 6);
    assert!(scene.join("scene_kp_info.json").is_file());
    // scene_gt_info agrees with the masks it was computed with.
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(scene.join("scene_gt_info.json")).unwrap()).unwrap();
    for (im, insts) in info.as_object().unwrap() {
        for (gt_id, e) in insts.as_array().unwrap().iter().enumerate() {
            let im: u32 = im.parse().unwrap();
            let visib = mask_pixels(&vapo_synth::dataset::bop::mask_path(
                &scene,
                "mask_visib",
                im,
                gt_id,
            ));
            let n = visib.iter().filter(|v| **v).count() as u64;
            assert_eq!(e["px_count_visib"].as_u64().unwrap(), n);
            assert!(e["px_count_all"].as_u64().unwrap() >= n);
        }
    }
    // The preview of a labelled image: a PNG twice the image size.
    let png = tmp.path().join("preview.png");
    ok(&[
        "preview",
        "--dataset",
        ds,
        "--split",
        "train",
        "--scene",
        "1",
        "--image",
        "0",
        "--out",
        png.to_str().unwrap(),
    ]);
    let p = vapo_synth::util::png_frame::decode_png_frame(
        &std::fs::read(&png).unwrap(),
        png::Transformations::IDENTITY,
    )
    .unwrap()
    .0;
    assert_eq!((p.width, p.height), (1280, 960));
}

#[test]
fn render_gt_with_depth_images_follows_the_bop19_rule() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    fixture(&root, 1, 3);
    let ds = root.to_str().unwrap();
    let scene = root.join("train/000001");
    let gt_info = |scene: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(scene.join("scene_gt_info.json")).unwrap()).unwrap()
    };
    let set_depth = |z_mm: f32| {
        for im in 0..3 {
            let (png, _) = vapo_synth::dataset::depth_png::encode_depth_png(
                640,
                480,
                &vec![z_mm; 640 * 480],
                0.1,
            );
            std::fs::write(scene.join(format!("depth/{im:06}.png")), png).unwrap();
        }
    };
    let render = || {
        ok(&[
            "render-gt",
            "--dataset",
            ds,
            "--split",
            "train",
            "--overwrite",
            "--no-labels",
        ])
    };
    // Missing depth everywhere counts as visible: mask_visib = mask, px_count_valid = 0.
    set_depth(0.0);
    let msg = render();
    assert!(msg.contains("3 with depth"), "{msg}");
    let info = gt_info(&scene);
    for (im, insts) in info.as_object().unwrap() {
        for (gt_id, e) in insts.as_array().unwrap().iter().enumerate() {
            let im: u32 = im.parse().unwrap();
            let m = mask_pixels(&vapo_synth::dataset::bop::mask_path(
                &scene, "mask", im, gt_id,
            ));
            let v = mask_pixels(&vapo_synth::dataset::bop::mask_path(
                &scene,
                "mask_visib",
                im,
                gt_id,
            ));
            assert_eq!(m, v, "image {im} instance {gt_id}");
            assert_eq!(e["px_count_valid"], 0);
        }
    }
    // A measured surface 1 mm from the camera hides everything more than 15 mm behind it.
    set_depth(1.0);
    render();
    let info = gt_info(&scene);
    for insts in info.as_object().unwrap().values() {
        for e in insts.as_array().unwrap() {
            assert_eq!(e["px_count_visib"], 0);
            assert_eq!(e["bbox_visib"], serde_json::json!([-1, -1, -1, -1]));
            assert_eq!(e["bbox_obj"], serde_json::json!([-1, -1, -1, -1]));
            assert!(e["px_count_valid"].as_u64().unwrap() > 0);
        }
    }
}

#[test]
fn render_gt_without_an_adapter_is_a_clear_error_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    fixture(&root, 1, 2);
    std::fs::remove_dir_all(root.join("train/000001/mask")).unwrap();
    std::fs::remove_dir_all(root.join("train/000001/mask_visib")).unwrap();
    let before = snapshot(&root);
    let ds = root.to_str().unwrap();
    let args = ["render-gt", "--dataset", ds, "--split", "train"];
    // No Vulkan driver to load, and only Vulkan allowed.
    let o = Command::new(bin())
        .args(args)
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(msg.contains("no graphics adapter found"), "{msg}");
    assert!(
        msg.contains("apt-get install -y mesa-vulkan-drivers"),
        "{msg}"
    );
    // An adapter name that matches nothing lists the ones there are.
    let o = Command::new(bin())
        .args(args)
        .env("WGPU_ADAPTER_NAME", "no-such-gpu-anywhere")
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        msg.contains("no adapter matches WGPU_ADAPTER_NAME"),
        "{msg}"
    );
    assert!(msg.contains("available: "), "{msg}");
    assert_eq!(snapshot(&root), before);
}
