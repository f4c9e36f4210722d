//! CAD-free objects (DESIGN section 11) through the library and the real binary: a reconstruction set
//! made from a real Linemod model by corrupting, per view, what that view cannot see; the Chamfer report;
//! visible-part keypoints checked by brute-force ray casting; and a rendered CAD-free dataset that
//! records the nearest view per instance, labels and previews like a CAD one.

mod common;

use common::{bin, snapshot, snapshot_without_job_json, test_data};
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::process::Command;
use vapo_synth::commands::recon_fixture::{write_recon_fixture, FixtureFrame};
use vapo_synth::geometry::nearest_view::nearest_view;
use vapo_synth::geometry::sphere::fibonacci_sphere;
use vapo_synth::geometry::Pose;
use vapo_synth::objects::card::{CardParams, CardSource};
use vapo_synth::objects::mesh::bbox_of;
use vapo_synth::objects::model_info::exact_diameter;
use vapo_synth::objects::recon_set::load_recon_set;
use vapo_synth::objects::Builtin;
use vapo_synth::pipeline::recon::ReconObject;
use vapo_synth::raytrace::triangle::occluded_brute_force;

#[test]
fn linemod_recon_set_combined_parts_beat_every_view_and_keypoints_are_visible_from_their_source() {
    let Some(data) = test_data("linemod_recon_set") else {
        return;
    };
    let cad_path = data.join("lm/models/obj_000001.ply");
    let tmp = tempfile::tempdir().unwrap();
    // Through the binary: 8 views, unseen vertices displaced by up to 15% of the diameter.
    run_ok(
        Command::new(bin())
            .args([
                "recon-fixture",
                "--views",
                "8",
                "--corrupt",
                "0.15",
                "--mesh",
            ])
            .arg(&cad_path)
            .arg("--out")
            .arg(tmp.path()),
    );
    let set_path = tmp.path().join("set.json");
    if let Ok(keep) = std::env::var("VAPO_KEEP_SET") {
        let _ = std::fs::remove_dir_all(&keep);
        copy_dir(tmp.path(), Path::new(&keep));
    }

    // The report through the binary.
    let out = tmp.path().join("report");
    run_ok(
        Command::new(bin())
            .args(["report", "recon", "--name", "ape", "--set"])
            .arg(&set_path)
            .arg("--cad")
            .arg(&cad_path)
            .arg("--out")
            .arg(&out),
    );
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report_recon.json")).unwrap()).unwrap();
    let combined = r["combined"]["chamfer_percent"].as_f64().unwrap();
    let views: Vec<f64> = r["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["chamfer_percent"].as_f64().unwrap())
        .collect();
    assert_eq!(views.len(), 8);
    let best = views.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!("views {views:?}, combined {combined}");
    assert!(
        combined < best,
        "combined {combined} >= best single view {best}"
    );
    // The corruption is real: every single view is clearly off; the combination is close.
    assert!(combined < 0.5 * best, "{views:?} {combined}");
    let md = std::fs::read_to_string(out.join("report_recon.md")).unwrap();
    assert!(
        md.contains("| View | 1 | 2 | 3 | 4 | 5 | 6 | 7 | 8 | Combined |"),
        "{md}"
    );
    assert!(md.contains(&format!("**{combined:.1}**")), "{md}");

    // Every keypoint is visible from its source view: faces that view's camera and no triangle of its
    // mesh lies on the segment (brute force over all triangles).
    let set = load_recon_set(&set_path).unwrap();
    let recon = ReconObject::new(set.clone()).unwrap();
    let params = CardParams::default();
    let source = CardSource {
        file: "set.json".into(),
        sha256: set.sha256.clone(),
    };
    let card = recon.card(1, params, source, "set.json").unwrap();
    let rc = card.recon.as_ref().unwrap();
    assert_eq!(rc.keypoints_per_view, vec![64; 8]);
    let all: Vec<DVec3> = set
        .views
        .iter()
        .flat_map(|v| v.mesh.positions.clone())
        .collect();
    let (lo, hi) = bbox_of(&all);
    let d = exact_diameter(&all);
    for j in 0..card.n() {
        let i = rc.source_mesh[j] as usize;
        let mesh = &set.views[i].mesh;
        let v = card.vertex_ids[j] as usize;
        let p = mesh.positions[v];
        assert!((card.keypoints[j] - p).length() < 1e-4);
        let cam = 0.5 * (lo + hi) - 2.0 * d * (set.views[i].cam_r_m2c.transpose() * DVec3::Z);
        assert!(
            (cam - p).dot(mesh.normals[v]) > 0.0,
            "keypoint {j} faces away"
        );
        let dir = p - cam;
        let eps = 1e-3 * d / dir.length();
        assert!(
            !occluded_brute_force(&mesh.positions, &mesh.triangles, cam, dir, 0.0, 1.0 - eps),
            "keypoint {j} (view {i}, vertex {v}) is occluded in its source view"
        );
    }
    // The union is in FPS order: the first keypoints spread over several source meshes.
    let first: std::collections::BTreeSet<u32> = rc.source_mesh[..16].iter().copied().collect();
    assert!(first.len() >= 4, "{first:?}");
}

/// The spec of the CAD-free render test: the reconstruction set of the mug (id 1) and a CAD brick.
fn recon_spec(dir: &Path) -> PathBuf {
    let spec = serde_json::json!({
        "objects": [{"recon": "mug/set.json", "obj_id": 1}, {"builtin": "brick"}],
        "counts": {"images": 9, "views_per_scene": 3, "objects_per_scene": [2, 2]},
        "camera": {"fx": 300, "fy": 300, "cx": 160.5, "cy": 120.5, "width": 320, "height": 240},
        "scene": {"camera_distance": [350, 450]},
        "keypoints": {"n": 64, "k": 8},
        "seed": 5
    });
    let p = dir.join("recon_job.json");
    std::fs::write(&p, serde_json::to_string_pretty(&spec).unwrap()).unwrap();
    p
}

#[test]
fn a_cad_free_dataset_records_the_nearest_view_and_labels_and_previews_like_a_cad_one() {
    let tmp = tempfile::tempdir().unwrap();
    let mug_dir = tmp.path().join("mug");
    std::fs::create_dir_all(&mug_dir).unwrap();
    let mug = Builtin::Mug.mesh();
    write_recon_fixture(&mug, &mug_dir, 6, 0.05, FixtureFrame::Wonder3d, 0).unwrap();
    let spec = recon_spec(tmp.path());
    let out = tmp.path().join("out");
    run_ok(
        Command::new(bin())
            .arg("render")
            .arg(&spec)
            .arg("--out")
            .arg(&out),
    );
    // `batch` of the same spec writes the same bytes.
    let out2 = tmp.path().join("out2");
    run_ok(
        Command::new(bin())
            .arg("batch")
            .arg(&spec)
            .args(["--shards", "0", "--out"])
            .arg(&out2),
    );
    let (a, b) = (
        snapshot_without_job_json(&out),
        snapshot_without_job_json(&out2),
    );
    assert!(a.iter().any(|(p, _)| p.ends_with("scene_recon_view.json")));
    assert!(a == b, "batch and render differ");
    let a_rgb3 = std::fs::read(chunk_rgb3(&out)).unwrap();

    // The nearest view of every instance, recomputed from scene_gt and the directions the test chose.
    let chunk = out.join("train_pbr/000000");
    let read = |name: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(chunk.join(name)).unwrap()).unwrap()
    };
    let (gt, rv) = (read("scene_gt.json"), read("scene_recon_view.json"));
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("models/models_info.json")).unwrap())
            .unwrap();
    let i1 = &info["1"];
    let centre = DVec3::new(
        i1["min_x"].as_f64().unwrap() + 0.5 * i1["size_x"].as_f64().unwrap(),
        i1["min_y"].as_f64().unwrap() + 0.5 * i1["size_y"].as_f64().unwrap(),
        i1["min_z"].as_f64().unwrap() + 0.5 * i1["size_z"].as_f64().unwrap(),
    );
    let dirs = fibonacci_sphere(6);
    let (mut recon_instances, mut used_views) = (0, std::collections::BTreeSet::new());
    for (im, insts) in gt.as_object().unwrap() {
        let entries = rv[im].as_array().unwrap();
        assert_eq!(entries.len(), insts.as_array().unwrap().len());
        for (g, e) in insts.as_array().unwrap().iter().zip(entries) {
            assert_eq!(g["obj_id"], e["obj_id"]);
            if g["obj_id"] == 1 {
                let pose = pose_of(g);
                let want = nearest_view(&dirs, &pose, centre).unwrap();
                assert_eq!(e["view"].as_u64().unwrap() as usize, want, "image {im}");
                used_views.insert(want);
                recon_instances += 1;
            } else {
                assert!(e["view"].is_null() && e["angle_deg"].is_null());
            }
        }
    }
    assert!(recon_instances >= 3, "{recon_instances}");

    // The mesh drawn is the recorded view's: each instance's full silhouette (`mask/`) matches a CPU
    // rasterisation of that view's reconstruction at the pose better than any other view's.
    let set = load_recon_set(&mug_dir.join("set.json")).unwrap();
    let camera = vapo_synth::geometry::Camera {
        fx: 300.0,
        fy: 300.0,
        cx: 160.5,
        cy: 120.5,
        width: 320,
        height: 240,
    };
    for (im, insts) in gt.as_object().unwrap() {
        for (k, (g, e)) in insts
            .as_array()
            .unwrap()
            .iter()
            .zip(rv[im].as_array().unwrap())
            .enumerate()
        {
            if g["obj_id"] != 1 {
                continue;
            }
            let pose = pose_of(g);
            let im_id: u32 = im.parse().unwrap();
            let mask = vapo_synth::dataset::mask_png::read_mask_png(
                &chunk.join(format!("mask/{im_id:06}_{k:06}.png")),
            )
            .unwrap();
            let iou: Vec<f64> = set
                .views
                .iter()
                .map(|v| {
                    let r = vapo_synth::render::cpu_raster::rasterise(
                        &camera,
                        &[vapo_synth::render::cpu_raster::RasterInstance {
                            positions: &v.mesh.positions,
                            triangles: &v.mesh.triangles,
                            pose,
                        }],
                    );
                    let (mut inter, mut union) = (0usize, 0usize);
                    for (a, b) in r.silhouettes[0].iter().zip(&mask.data) {
                        inter += (*a != 0 && *b != 0) as usize;
                        union += (*a != 0 || *b != 0) as usize;
                    }
                    inter as f64 / union.max(1) as f64
                })
                .collect();
            let chosen = e["view"].as_u64().unwrap() as usize;
            eprintln!("image {im} instance {k}: view {chosen}, IoU per view {iou:.3?}");
            let best = (0..iou.len())
                .max_by(|&a, &b| iou[a].total_cmp(&iou[b]))
                .unwrap();
            assert_eq!(best, chosen, "image {im}: IoU per view {iou:?}");
            assert!(iou[chosen] > 0.97, "image {im}: IoU per view {iou:?}");
        }
    }
    assert!(used_views.len() >= 2, "{used_views:?}");

    // The card is the set's: source meshes recorded; the model is the combined visible parts.
    let card = vapo_synth::objects::card::ObjectCard::load(&out.join("models_kp"), 1).unwrap();
    let rc = card.recon.as_ref().expect("a reconstruction card");
    assert_eq!(rc.views, 6);
    assert_eq!(rc.source_mesh.len(), 64);

    // `prepare --recon` builds the same card (the npz; the JSON names its source differently).
    let cards = tmp.path().join("cards");
    run_ok(
        Command::new(bin())
            .args(["prepare", "--n", "64", "--k", "8", "--recon"])
            .arg(format!("1={}", mug_dir.join("set.json").display()))
            .arg("--out")
            .arg(&cards),
    );
    assert!(
        std::fs::read(cards.join("obj_000001.npz")).unwrap()
            == std::fs::read(out.join("models_kp/obj_000001.npz")).unwrap()
    );

    // `label` on the output reproduces the kp files (it finds the set's card current).
    let files = snapshot(&out);
    let kp: Vec<_> = files
        .iter()
        .filter(|(p, _)| p.to_string_lossy().contains("/kp/") || p.ends_with("scene_kp_info.json"))
        .cloned()
        .collect();
    assert!(kp.len() >= 2);
    for (p, _) in &kp {
        std::fs::remove_file(out.join(p)).unwrap();
    }
    // `label` with `extra` arguments reproduces every kp file.
    let label_reproduces = |extra: &[String]| {
        run_ok(
            Command::new(bin())
                .args(["label", "--split", "train_pbr", "--n", "64", "--k", "8"])
                .args(extra)
                .arg("--dataset")
                .arg(&out),
        );
        for (p, bytes) in &kp {
            assert!(
                &std::fs::read(out.join(p)).unwrap() == bytes,
                "{} differs after label {extra:?}",
                p.display()
            );
        }
    };
    label_reproduces(&[]);
    // ... and with the set named explicitly (`--recon`), the same card and labels.
    label_reproduces(&[
        "--recon".into(),
        format!("1={}", mug_dir.join("set.json").display()),
    ]);
    // A set for an object the split does not hold is a mistake, not something to ignore.
    let o = Command::new(bin())
        .args([
            "label",
            "--split",
            "train_pbr",
            "--n",
            "64",
            "--k",
            "8",
            "--recon",
        ])
        .arg(format!("9={}", mug_dir.join("set.json").display()))
        .arg("--dataset")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("--recon 9: object 9 appears in no scene_gt.json of this split"),
        "{stderr}"
    );
    let again = vapo_synth::objects::card::ObjectCard::load(&out.join("models_kp"), 1).unwrap();
    assert_eq!(again.keypoints, card.keypoints);

    // Resume: the same inputs skip the shard; a changed set (other corruption) renders it again.
    let run = |expect_skipped: u64| {
        run_ok(
            Command::new(bin())
                .arg("render")
                .arg(&spec)
                .arg("--out")
                .arg(&out),
        );
        let job: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("job.json")).unwrap()).unwrap();
        assert_eq!(job["last_run"]["shards_skipped"], expect_skipped, "{job}");
    };
    run(1);
    write_recon_fixture(&mug, &mug_dir, 6, 0.05, FixtureFrame::Wonder3d, 1).unwrap();
    run(0);
    assert!(
        std::fs::read(chunk.join("rgb/000003.jpg")).unwrap() != a_rgb3,
        "not rendered again"
    );

    // `preview` draws it.
    let png = tmp.path().join("preview.png");
    run_ok(
        Command::new(bin())
            .args([
                "preview",
                "--split",
                "train_pbr",
                "--scene",
                "0",
                "--image",
                "1",
                "--dataset",
            ])
            .arg(&out)
            .arg("--out")
            .arg(&png),
    );
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    if let Ok(keep) = std::env::var("VAPO_KEEP_OUTPUT") {
        // For looking at: the dataset and the preview.
        let _ = std::fs::remove_dir_all(&keep);
        std::fs::rename(tmp.keep(), &keep).unwrap();
    }
}

/// Copies the files of `from` into a new folder `to` (for looking at a fixture).
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        if e.path().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

fn chunk_rgb3(out: &Path) -> PathBuf {
    out.join("train_pbr/000000/rgb/000003.jpg")
}

/// Runs the binary's command and asserts it succeeded (showing its stderr otherwise).
fn run_ok(cmd: &mut Command) {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The pose of one scene_gt entry.
fn pose_of(g: &serde_json::Value) -> Pose {
    let f = |key: &str| -> Vec<f64> {
        g[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    Pose::from_bop(
        &f("cam_R_m2c").try_into().unwrap(),
        &f("cam_t_m2c").try_into().unwrap(),
    )
}
