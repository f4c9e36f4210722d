//! `bench pipeline`'s record and replay (issue 20): a run's views replayed with its own spec write the
//! same shard files byte for byte; replayed into a larger job, image g is recorded view g % views
//! (its RGB bytes equal that view's in the recorded run) and every shard's manifest verifies; the
//! command prints the check and one JSON line per run with the stage times; a rendered job's JPEGs are
//! the same with libjpeg-turbo's SIMD code off.

mod common;

use std::path::{Path, PathBuf};
use vapo_synth::dataset::manifest::Manifest;
use vapo_synth::dataset::shards::manifest_path;
use vapo_synth::pipeline::replay::{record_job, replay_job};
use vapo_synth::pipeline::spec::JobSpec;
use vapo_synth::pipeline::ValidSpec;

fn spec_json(images: u64) -> String {
    format!(
        r#"{{
  "objects": [{{"builtin": "mug"}}, {{"builtin": "brick"}}, {{"builtin": "rock"}}],
  "counts": {{"images": {images}, "views_per_scene": 2, "objects_per_scene": [2, 3]}},
  "camera": {{"fx": 200, "fy": 200, "cx": 80, "cy": 60, "width": 160, "height": 120}},
  "scene": {{"camera_distance": [400, 550]}},
  "keypoints": {{"n": 48, "k": 6}},
  "output": {{"chunk_size": 3}},
  "seed": 5
}}"#
    )
}

fn job(images: u64) -> ValidSpec {
    let spec = JobSpec::from_json(spec_json(images).as_bytes()).unwrap();
    ValidSpec::new(spec, Path::new(".")).unwrap()
}

/// Every file of the shards (chunk folders, tars, manifests) under `dir`, relative and sorted.
fn shard_files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    common::snapshot(dir)
        .into_iter()
        .filter(|(p, _)| {
            ["train_pbr", "tars", "manifests"]
                .iter()
                .any(|s| p.starts_with(s))
        })
        .collect()
}

#[test]
fn replayed_views_write_the_recorded_shards_and_cycle_into_larger_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let recorded = tmp.path().join("recorded");
    let (summary, rec) = record_job(&job(5), Path::new("."), &recorded).unwrap();
    assert_eq!((summary.images, rec.views.len()), (5, 5));
    let same = tmp.path().join("same");
    let run = replay_job(&job(5), Path::new("."), &same, &rec, 2, None, None).unwrap();
    assert_eq!(run.images, 5);
    let (want, got) = (shard_files(&recorded), shard_files(&same));
    assert!(want.len() > 10, "{} files", want.len());
    assert_eq!(
        want.iter().map(|f| &f.0).collect::<Vec<_>>(),
        got.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((path, a), (_, b)) in want.iter().zip(&got) {
        assert!(a == b, "{} differs", path.display());
    }

    // 11 images from 5 views on 1 thread: 4 shards of 3, 3, 3 and 2 images.
    let big = tmp.path().join("big");
    let job11 = job(11);
    let run = replay_job(&job11, Path::new("."), &big, &rec, 1, None, None).unwrap();
    assert_eq!(run.images, 11);
    assert!(run.cpu_seconds > 0.0);
    let labelled: u64 = run
        .stage_nanos
        .iter()
        .filter(|(s, _)| s.name() == "labels" || s.name() == "rgb_encode")
        .map(|s| s.1)
        .sum();
    assert!(labelled > 0, "{:?}", run.stage_nanos);
    for n in 0..4u64 {
        let m = Manifest::read(&big.join(manifest_path(n))).unwrap();
        let first = Manifest::read(&big.join(manifest_path(0))).unwrap();
        m.verify(&big, &job11.sha256(), &first.inputs_sha256)
            .unwrap();
        for im in 0..m.images {
            let g = n * 3 + im;
            let (vs, vi) = ((g % 5) / 3, (g % 5) % 3);
            let rgb = |root: &Path, s: u64, i: u64| {
                std::fs::read(root.join(format!("train_pbr/{s:06}/rgb/{i:06}.jpg"))).unwrap()
            };
            assert_eq!(rgb(&big, n, im), rgb(&recorded, vs, vi), "image {g}");
        }
    }
}

#[test]
fn the_command_checks_the_replay_and_prints_stage_times() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("spec.json");
    std::fs::write(&spec, spec_json(4)).unwrap();
    let out = std::process::Command::new(common::bin())
        .args(["bench", "pipeline", "--spec"])
        .arg(&spec)
        .args([
            "--record",
            "4",
            "--images",
            "7",
            "--threads",
            "1,2",
            "--out",
        ])
        .arg(tmp.path().join("work"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[0]["equal"], true);
    for (line, threads) in lines[1..].iter().zip([1, 2]) {
        assert_eq!(line["threads"], threads);
        assert_eq!(line["images"], 7);
        assert!(line["ms_per_image_per_core"].as_f64().unwrap() > 0.0);
        let stages = line["stage_cpu_ms_per_image"].as_object().unwrap();
        for s in [
            "rgb_encode",
            "depth_encode",
            "masks_gt_info",
            "labels",
            "sha256",
        ] {
            assert!(stages[s].as_f64().unwrap() > 0.0, "{s}: {line}");
        }
    }
    // Replayed shards are removed as they complete (without --keep): nothing but the job files stay.
    assert!(!tmp
        .path()
        .join("work/replay/tars/train_pbr_000000.tar")
        .exists());
}

#[test]
fn rendered_jpegs_do_not_depend_on_libjpeg_turbos_simd_code() {
    // The same job rendered twice, the second time with libjpeg-turbo's SIMD code off (its C code):
    // every file of the shards equal, the JPEGs included.
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("spec.json");
    std::fs::write(&spec, spec_json(3)).unwrap();
    let render = |name: &str, scalar: bool| {
        let out = tmp.path().join(name);
        let mut c = std::process::Command::new(common::bin());
        c.arg("render").arg(&spec).arg("--out").arg(&out);
        if scalar {
            c.env("JSIMD_FORCENONE", "1");
        } else {
            c.env_remove("JSIMD_FORCENONE");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        shard_files(&out)
    };
    let (simd, scalar) = (render("simd", false), render("scalar", true));
    let jpegs = simd
        .iter()
        .filter(|(p, _)| p.extension().is_some_and(|e| e == "jpg"))
        .count();
    assert!(jpegs >= 3, "{jpegs} JPEGs");
    assert_eq!(simd, scalar);
}
