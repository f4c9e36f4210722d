//! `render` and `demo` through the real binary: example specs validate, bad specs give their exact errors
//! and write nothing, the same spec gives byte-identical datasets (1 vs 2 threads, two runs), and `label`
//! on the output reproduces its keypoint files.

mod common;

use common::{assert_same_files, bin, render_job as render, snapshot_without_job_json};
use std::path::Path;
use std::process::Command;
use vapo_synth::pipeline::spec::JobSpec;

#[test]
fn every_example_spec_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "json") {
            JobSpec::read(&e.path()).unwrap_or_else(|err| panic!("{err}"));
            n += 1;
        }
    }
    assert!(n >= 2, "{n} example specs");
    assert_eq!(
        JobSpec::from_json(vapo_synth::commands::demo::DEMO_SPEC.as_bytes()).unwrap(),
        JobSpec::read(&dir.join("demo.json")).unwrap()
    );
}

const BASE: &str =
    r#""objects": [{"builtin": "mug"}], "counts": {"images": 2}, "camera": {"preset": "lm"}"#;

#[test]
fn bad_specs_give_their_exact_error_and_write_nothing() {
    let cases: Vec<(String, &str)> = vec![
        ("{".into(), "(spec): EOF while parsing an object at line 1 column 1"),
        (
            format!("{{{BASE}, \"colour\": 1}}"),
            "colour: unknown field `colour`, expected one of `objects`, `distractors`, `counts`, `camera`, \
             `scene`, `lights`, `materials`, `background`, `keypoints`, `output`, `render`, `seed` at line 1 column 95",
        ),
        (
            r#"{"objects": [], "counts": {"images": 2}, "camera": {"preset": "lm"}}"#.into(),
            "objects: must list at least one object",
        ),
        (
            format!("{{{BASE}, \"seed\": -1}}"),
            "seed: invalid value: integer `-1`, expected u64 at line 1 column 97",
        ),
        (
            r#"{"objects": [{"builtin": "teapot"}], "counts": {"images": 2}, "camera": {"preset": "lm"}}"#
                .into(),
            "objects[0].builtin: unknown built-in `teapot` (expected mug, can, brick, sphere, rock or spool)",
        ),
        (
            r#"{"objects": [{"builtin": "mug"}], "counts": {"images": 2, "objects_per_scene": [3, 2]}, "camera": {"preset": "lm"}}"#.into(),
            "counts.objects_per_scene[1]: must be >= objects_per_scene[0] (3), got 2",
        ),
        (
            r#"{"objects": [{"builtin": "mug"}], "counts": {"images": 0}, "camera": {"preset": "lm"}}"#.into(),
            "counts.images: must be in [1, 10000000], got 0",
        ),
        (
            r#"{"objects": [{"builtin": "mug"}], "counts": {"images": 2}, "camera": {"preset": "kinect"}}"#.into(),
            "camera.preset: unknown preset `kinect` (expected lm or ycbv)",
        ),
        (
            r#"{"objects": [{"builtin": "mug"}], "counts": {"images": 2}, "camera": {"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 9000, "height": 480}}"#.into(),
            "camera.width: must be in [1, 4096], got 9000",
        ),
        (
            format!("{{{BASE}, \"scene\": {{\"elevation_deg\": [10, 95]}}}}"),
            "scene.elevation_deg[1]: must be in [1, 90], got 95",
        ),
        (
            format!("{{{BASE}, \"lights\": {{\"key_lights\": [1, 3]}}}}"),
            "lights.key_lights[1]: must be in [1, 2], got 3",
        ),
        (
            format!("{{{BASE}, \"keypoints\": {{\"n\": 4}}}}"),
            "keypoints.n: must be in [8, 4096], got 4",
        ),
        (
            format!("{{{BASE}, \"output\": {{\"rgb\": \"webp\"}}}}"),
            "output.rgb: unknown variant `webp`, expected `jpg` or `png` at line 1 column 111",
        ),
        (
            format!("{{{BASE}, \"output\": {{\"jpeg_quality\": 0}}}}"),
            "output.jpeg_quality: must be in [1, 100], got 0",
        ),
        (
            format!("{{{BASE}, \"materials\": {{\"roughness\": [0.5, 0.2]}}}}"),
            "materials.roughness[1]: must be >= roughness[0] (0.5), got 0.2",
        ),
        (
            r#"{"objects": [{"builtin": "mug"}], "counts": {"images": 2, "distractors_per_scene": [0, 2]}, "camera": {"preset": "lm"}}"#.into(),
            "counts.distractors_per_scene: asks for distractors but `distractors` lists no objects",
        ),
        (
            format!("{{{BASE}, \"render\": {{\"appearance\": \"path\", \"samples\": 0}}}}"),
            "render.samples: must be in [1, 4096], got 0",
        ),
        (
            format!("{{{BASE}, \"render\": {{\"max_bounces\": 17}}}}"),
            "render.max_bounces: must be at most 16, got 17",
        ),
        (
            format!("{{{BASE}, \"render\": {{\"appearance\": \"cycles\"}}}}"),
            "render.appearance: unknown variant `cycles`, expected `raster` or `path` at line 1 column 120",
        ),
        (
            format!("{{{BASE}, \"render\": {{\"tone_curve\": \"filmic\"}}}}"),
            "render.tone_curve: unknown variant `filmic`, expected `aces` or `standard` at line 1 column 120",
        ),
        (
            format!(
                "{{{BASE}, \"scene\": {{\"placement\": \"room\", \"room\": {{\"point_light\": {{\"radius_mm\": -1}}}}}}}}"
            ),
            "scene.room.point_light.radius_mm: must be in [0, 5000], got -1",
        ),
    ];
    let tmp = tempfile::tempdir().unwrap();
    let mut wrong = Vec::new();
    for (i, (json, want)) in cases.iter().enumerate() {
        let spec = tmp.path().join(format!("bad{i}.json"));
        std::fs::write(&spec, json).unwrap();
        let out = tmp.path().join(format!("out{i}"));
        let o = Command::new(bin())
            .args([
                "render",
                spec.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "case {i} succeeded");
        let expected = format!("error: {}: {want}", spec.display());
        if !stderr.lines().any(|l| l == expected) {
            wrong.push(format!("case {i}: expected\n{expected}\ngot\n{stderr}"));
        }
        assert!(!out.exists(), "case {i} wrote {}", out.display());
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

const SMALL: &str = r#"{
  "objects": [{"builtin": "mug"}, {"builtin": "brick"}, {"builtin": "rock"}],
  "distractors": [{"builtin": "sphere"}],
  "counts": {"images": 5, "views_per_scene": 2, "objects_per_scene": [2, 3], "distractors_per_scene": [0, 1]},
  "camera": {"fx": 300, "fy": 300, "cx": 160.5, "cy": 120.5, "width": 320, "height": 240},
  "scene": {"camera_distance": [350, 500]},
  "keypoints": {"n": 64, "k": 8},
  "output": {"chunk_size": 3},
  "seed": 42
}"#;

#[test]
fn the_same_spec_gives_byte_identical_datasets_and_label_reproduces_its_kp_files() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("small.json");
    std::fs::write(&spec, SMALL).unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    render(&spec, &a, "1");
    render(&spec, &b, "2");
    let (fa, fb) = (snapshot_without_job_json(&a), snapshot_without_job_json(&b));
    assert_same_files(&fa, &fb, "1 and 2 threads");
    // Layout: 5 images in chunks of 3 -> 000000 (3 images) and 000001 (2 images).
    let names: Vec<String> = fa.iter().map(|f| f.0.display().to_string()).collect();
    for want in [
        "camera.json",
        "models/models_info.json",
        "models/obj_000001.ply",
        "models_kp/obj_000001.npz",
        "train_pbr/000000/rgb/000002.jpg",
        "train_pbr/000001/rgb/000001.jpg",
        "train_pbr/000001/depth/000001.png",
        "train_pbr/000001/kp/000001.npz",
        "train_pbr/000001/scene_gt_info.json",
        "train_pbr/000001/scene_kp_info.json",
        "tars/train_pbr_000001.tar",
        "manifests/shard-000001.json",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} missing");
    }
    assert!(
        !names.iter().any(|n| n.contains("obj_000004")),
        "a distractor was annotated"
    );
    assert!(!names.iter().any(|n| n.contains(".tmp")));
    // `label` on the output gives the same kp files.
    let kp_before: Vec<_> = fa
        .iter()
        .filter(|(p, _)| p.to_string_lossy().contains("/kp/") || p.ends_with("scene_kp_info.json"))
        .cloned()
        .collect();
    for (p, _) in &kp_before {
        std::fs::remove_file(a.join(p)).unwrap();
    }
    let o = Command::new(bin())
        .args([
            "label",
            "--dataset",
            a.to_str().unwrap(),
            "--split",
            "train_pbr",
            "--n",
            "64",
            "--k",
            "8",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (p, bytes) in &kp_before {
        assert!(
            &std::fs::read(a.join(p)).unwrap() == bytes,
            "{} differs after label",
            p.display()
        );
    }
}

/// `scene.placement: "drop"` through the binary: the sample stage drops as many scenes at once as the
/// pool has threads (`pipeline::sample_stage::lookahead`), and the shards are the same bytes on one
/// thread and on two; a scene straddles the two shards, so a window holds scenes of both.
#[test]
fn a_drop_job_gives_the_same_shards_on_one_and_two_threads() {
    const DROP: &str = r#"{
  "objects": [{"builtin": "mug"}, {"builtin": "brick"}, {"builtin": "rock"}, {"builtin": "can"}],
  "distractors": [{"builtin": "sphere"}],
  "counts": {"images": 6, "views_per_scene": 2, "objects_per_scene": [4, 4], "distractors_per_scene": [1, 1]},
  "camera": {"fx": 200, "fy": 200, "cx": 80, "cy": 60, "width": 160, "height": 120},
  "scene": {"placement": "drop", "collider": "hull", "camera_distance": [500, 700]},
  "keypoints": {"n": 32, "k": 6},
  "output": {"chunk_size": 3},
  "seed": 7
}"#;
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("drop.json");
    std::fs::write(&spec, DROP).unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    render(&spec, &a, "1");
    render(&spec, &b, "2");
    assert_same_files(
        &snapshot_without_job_json(&a),
        &snapshot_without_job_json(&b),
        "the drop on 1 and 2 threads",
    );
    // Three scenes of two views in shards of three images: scene 1 is in both shards.
    for shard in ["000000", "000001"] {
        let gt: serde_json::Value = serde_json::from_slice(
            &std::fs::read(a.join(format!("train_pbr/{shard}/scene_gt.json"))).unwrap(),
        )
        .unwrap();
        let views = gt.as_object().unwrap();
        assert_eq!(views.len(), 3, "shard {shard}");
        for (im, objects) in views {
            assert_eq!(
                objects.as_array().unwrap().len(),
                4,
                "shard {shard} image {im}"
            );
        }
    }
    // The run records how long the renderer waited for its scenes.
    let job: serde_json::Value =
        serde_json::from_slice(&std::fs::read(b.join("job.json")).unwrap()).unwrap();
    let run = &job["last_run"];
    assert!(
        run["first_scene_wait_seconds"].as_f64().unwrap() > 0.0,
        "{run}"
    );
    assert!(run["scene_wait_seconds"].as_f64().unwrap() >= 0.0, "{run}");
}

#[test]
fn an_hdr_environment_map_lights_the_scene() {
    use vapo_synth::render::environment_map::{encode_hdr, EquirectMap};
    let tmp = tempfile::tempdir().unwrap();
    let mean_rgb = |colour: [f32; 3], name: &str| -> [f64; 3] {
        let map = EquirectMap {
            width: 32,
            height: 16,
            rgb: vec![colour; 32 * 16],
        };
        std::fs::write(tmp.path().join(format!("{name}.hdr")), encode_hdr(&map)).unwrap();
        let spec = format!(
            r#"{{"objects": [{{"builtin": "sphere"}}, {{"builtin": "brick"}}], "counts": {{"images": 1, "views_per_scene": 1}},
               "camera": {{"fx": 300, "fy": 300, "cx": 80, "cy": 60, "width": 160, "height": 120}},
               "lights": {{"key_lights": [1, 1], "intensity": [0, 0], "environment": [1, 1], "environment_map": "{name}.hdr"}},
               "keypoints": {{"n": 16, "k": 4}}, "output": {{"rgb": "png"}}}}"#
        );
        let path = tmp.path().join(format!("{name}.json"));
        std::fs::write(&path, spec).unwrap();
        let out = tmp.path().join(name);
        render(&path, &out, "2");
        let img =
            vapo_synth::util::image_file::read_rgba(&out.join("train_pbr/000000/rgb/000000.png"))
                .unwrap();
        let mut m = [0f64; 3];
        for p in img.data.chunks_exact(4) {
            for k in 0..3 {
                m[k] += p[k] as f64;
            }
        }
        m.map(|v| v / (img.data.len() / 4) as f64)
    };
    let red = mean_rgb([1.5, 0.2, 0.1], "red");
    let blue = mean_rgb([0.1, 0.2, 1.5], "blue");
    assert!(red[0] > 2.0 * red[2], "red environment: {red:?}");
    assert!(blue[2] > 2.0 * blue[0], "blue environment: {blue:?}");
    // A missing map is an error naming the field.
    let spec = tmp.path().join("missing.json");
    std::fs::write(
        &spec,
        r#"{"objects": [{"builtin": "mug"}], "counts": {"images": 1}, "camera": {"preset": "lm"}, "lights": {"environment_map": "nope.hdr"}}"#,
    )
    .unwrap();
    let o = Command::new(bin())
        .args([
            "render",
            spec.to_str().unwrap(),
            "--out",
            tmp.path().join("m").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("lights.environment_map: "),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_folder_of_background_images_textures_the_plane() {
    let tmp = tempfile::tempdir().unwrap();
    let bg = tmp.path().join("backgrounds");
    std::fs::create_dir_all(&bg).unwrap();
    let green: Vec<u8> = (0..32 * 32).flat_map(|_| [20u8, 200, 30]).collect();
    std::fs::write(
        bg.join("green.png"),
        vapo_synth::util::png_frame::encode_png(
            32,
            32,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &green,
        ),
    )
    .unwrap();
    let spec = tmp.path().join("bg.json");
    std::fs::write(
        &spec,
        r#"{"objects": [{"builtin": "brick"}], "counts": {"images": 1, "views_per_scene": 1, "objects_per_scene": [1, 1]},
            "camera": {"fx": 300, "fy": 300, "cx": 80, "cy": 60, "width": 160, "height": 120},
            "scene": {"elevation_deg": [60, 60]}, "background": {"images": "backgrounds"},
            "keypoints": {"n": 16, "k": 4}, "output": {"rgb": "png"}}"#,
    )
    .unwrap();
    let out = tmp.path().join("out");
    render(&spec, &out, "2");
    let img = vapo_synth::util::image_file::read_rgba(&out.join("train_pbr/000000/rgb/000000.png"))
        .unwrap();
    let (mut g, mut r) = (0u64, 0u64);
    for p in img.data.chunks_exact(4) {
        r += p[0] as u64;
        g += p[1] as u64;
    }
    assert!(
        g > 2 * r,
        "the plane is not the green background image (r {r}, g {g})"
    );
    // An empty folder is an error naming the field.
    std::fs::remove_file(bg.join("green.png")).unwrap();
    let o = Command::new(bin())
        .args([
            "render",
            spec.to_str().unwrap(),
            "--out",
            tmp.path().join("out2").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && msg.contains("background.images: ")
            && msg.contains("has no .png or .jpg"),
        "{msg}"
    );
}

/// A job with `materials.textures` (sets the test generates in both naming schemes) and the bundled
/// environment maps: the plane shows the sets, and the manifests' inputs hash covers their files and
/// the maps.
#[test]
fn material_sets_and_bundled_maps_render_and_are_hashed_into_the_manifest() {
    use vapo_synth::render::material_set::test_sets::write_test_material_set;
    use vapo_synth::render::material_set::NamingScheme;
    let tmp = tempfile::tempdir().unwrap();
    let sets = tmp.path().join("sets");
    write_test_material_set(&sets, NamingScheme::AmbientCg, "Tiles001", 64, 1).unwrap();
    write_test_material_set(&sets, NamingScheme::PolyHaven, "stone_floor", 64, 2).unwrap();
    let spec = |materials: &str| {
        format!(
            r#"{{"objects": [{{"builtin": "brick"}}], "counts": {{"images": 2, "views_per_scene": 1}},
               "camera": {{"fx": 300, "fy": 300, "cx": 80, "cy": 60, "width": 160, "height": 120}},
               "lights": {{"environment_map": "bundled"}}, {materials}
               "keypoints": {{"n": 16, "k": 4}}, "output": {{"rgb": "png"}}, "seed": 3}}"#
        )
    };
    let run = |name: &str, text: String| {
        let path = tmp.path().join(format!("{name}.json"));
        std::fs::write(&path, text).unwrap();
        let out = tmp.path().join(name);
        render(&path, &out, "2");
        let manifest: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join("manifests/shard-000000.json")).unwrap(),
        )
        .unwrap();
        let img = |i: u32| {
            vapo_synth::util::image_file::read_rgba(
                &out.join(format!("train_pbr/000000/rgb/{i:06}.png")),
            )
            .unwrap()
        };
        (
            manifest["inputs_sha256"].as_str().unwrap().to_string(),
            img(0),
            img(1),
        )
    };
    let with = run("with", spec(r#""materials": {"textures": "sets"},"#));
    // Every manifest lists the maps and the sets' files with their sha256.
    let listed: serde_json::Value = serde_json::from_slice(
        &std::fs::read(tmp.path().join("with/manifests/shard-000000.json")).unwrap(),
    )
    .unwrap();
    let inputs = listed["inputs"].as_array().unwrap();
    let bundled = vapo_synth::assets::bundled::BUNDLED_HDRIS;
    assert_eq!(
        inputs
            .iter()
            .filter(|i| i["kind"] == "environment_map")
            .count(),
        bundled.len()
    );
    let first = inputs
        .iter()
        .find(|i| i["name"] == bundled[0].name)
        .unwrap();
    assert_eq!(
        first["sha256"].as_str().unwrap(),
        vapo_synth::objects::source::sha256_hex(bundled[0].bytes)
    );
    assert!(inputs
        .iter()
        .any(|i| i["kind"] == "material" && i["name"].as_str().unwrap().starts_with("Tiles001/")));
    let without = run("without", spec(""));
    assert_ne!(with.0, without.0, "the sets' files are inputs");
    // Same scenes (the sets draw in place of the procedural texture's seed), different plane.
    assert_ne!(with.1.data, without.1.data);
    // A changed map file changes the inputs hash.
    let rough = std::fs::read_dir(sets.join("Tiles001"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().contains("_Roughness"))
        .expect("a roughness map");
    let mut bytes = std::fs::read(&rough).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&rough, bytes).unwrap();
    let changed = run("changed", spec(r#""materials": {"textures": "sets"},"#));
    assert_ne!(changed.0, with.0);
}

/// `scene.placement: "room"`: the job renders, the room's floor and walls fill the depth image wherever
/// no object is (every camera is inside the walls, so every pixel's ray meets the floor or a wall, or
/// leaves through the open top), and the walls show in the image.
#[test]
fn a_room_job_fills_the_depth_image_with_its_floor_and_walls() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("room.json");
    std::fs::write(
        &spec,
        r#"{"objects": [{"builtin": "brick"}, {"builtin": "mug"}], "counts": {"images": 3, "views_per_scene": 3},
            "camera": {"fx": 300, "fy": 300, "cx": 80, "cy": 60, "width": 160, "height": 120},
            "scene": {"placement": "room", "elevation_deg": [10, 30]},
            "lights": {"environment_map": "bundled"},
            "keypoints": {"n": 16, "k": 4}, "output": {"rgb": "png", "depth_scale": 1.0}, "seed": 5}"#,
    )
    .unwrap();
    let out = tmp.path().join("out");
    render(&spec, &out, "2");
    for i in 0..3 {
        let d = vapo_synth::dataset::depth_png::read_depth_png(
            &out.join(format!("train_pbr/000000/depth/{i:06}.png")),
            1.0,
        )
        .unwrap();
        let filled = d.mm.iter().filter(|&&v| v > 0.0).count();
        // Low cameras (10-30 degrees) look at the walls: most pixels hold the floor or a wall.
        assert!(
            filled as f64 > 0.9 * d.mm.len() as f64,
            "image {i}: {filled} of {} pixels have depth",
            d.mm.len()
        );
    }
}
