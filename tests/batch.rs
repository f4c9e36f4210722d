//! `batch` through the real binary: byte-identical shards with 1 and 2 threads, in one process versus two
//! concurrent worker processes (index from `--worker` and from `JOB_COMPLETION_INDEX` / Slurm), after the
//! fault hook aborts mid-shard, after SIGKILL, and after a tampered file; the BOP chunk tar holds exactly
//! the chunk folder; another spec is refused in a used folder.

mod common;

use common::{assert_same_files, bin, snapshot, snapshot_without_job_json};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use vapo_synth::util::tar::read_tar;

/// 7 images, 2 views per scene, 2 images per shard: 4 shards, scenes straddling shard boundaries.
fn spec(layout: &str) -> String {
    format!(
        r#"{{
  "objects": [{{"builtin": "mug"}}, {{"builtin": "brick"}}, {{"builtin": "rock"}}],
  "distractors": [{{"builtin": "sphere"}}],
  "counts": {{"images": 7, "views_per_scene": 3, "objects_per_scene": [2, 3], "distractors_per_scene": [0, 1]}},
  "camera": {{"fx": 200, "fy": 200, "cx": 80, "cy": 60, "width": 160, "height": 120}},
  "scene": {{"camera_distance": [400, 550]}},
  "keypoints": {{"n": 64, "k": 8}},
  "output": {{"chunk_size": 2, "layout": "{layout}"}},
  "seed": 11
}}"#
    )
}

fn batch_cmd(spec: &Path, out: &Path, threads: &str, extra: &[&str]) -> Command {
    let mut c = Command::new(bin());
    c.args([
        "batch",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .args(extra)
    .env("RAYON_NUM_THREADS", threads)
    .env_remove("VAPO_FAULT_AFTER_IMAGES")
    .env_remove("JOB_COMPLETION_INDEX")
    .env_remove("SLURM_ARRAY_TASK_ID")
    .env_remove("SLURM_ARRAY_TASK_MIN");
    c
}

fn ok(o: Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{e}");
    e
}

/// Every file but job.json (which holds the run's timings).
fn shards_of(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let s = snapshot_without_job_json(dir);
    for (p, _) in &s {
        let name = p.to_string_lossy();
        assert!(!name.contains(".tmp-"), "temporary left behind: {name}");
    }
    s
}

#[test]
fn webdataset_shards_are_identical_across_threads_workers_faults_and_kills() {
    let tmp = tempfile::tempdir().unwrap();
    let spec_path = tmp.path().join("wds.json");
    std::fs::write(&spec_path, spec("webdataset")).unwrap();
    let reference = tmp.path().join("ref");
    ok(batch_cmd(&spec_path, &reference, "1", &[])
        .output()
        .unwrap());
    let want = shards_of(&reference);
    let names: Vec<String> = want.iter().map(|f| f.0.display().to_string()).collect();
    for n in 0..4 {
        assert!(names.contains(&format!("shard-{n:06}.tar")));
        assert!(names.contains(&format!("manifests/shard-{n:06}.json")));
    }
    assert!(!names.iter().any(|n| n.starts_with("train_pbr")));
    // Keys and members: 7 images, 10 members each (the last shard holds one image).
    let tar = std::fs::read(reference.join("shard-000003.tar")).unwrap();
    let members = read_tar(&tar).unwrap();
    let member_names: Vec<&str> = members.iter().map(|m| m.0.as_str()).collect();
    assert_eq!(
        member_names,
        [
            "000003_000000.camera.json",
            "000003_000000.depth.png",
            "000003_000000.gt.json",
            "000003_000000.gt_info.json",
            "000003_000000.kp.npz",
            "000003_000000.kp_info.json",
            "000003_000000.mask.json",
            "000003_000000.mask_visib.json",
            "000003_000000.rgb.jpg",
        ]
    );
    let keys: serde_json::Value =
        serde_json::from_slice(&std::fs::read(reference.join("key_to_shard.json")).unwrap())
            .unwrap();
    assert_eq!(keys.as_object().unwrap().len(), 7);
    assert_eq!(keys["000001_000001"], "shard-000001.tar");

    // Two worker processes at once, 2 threads each: one by --worker, one by JOB_COMPLETION_INDEX.
    let split = tmp.path().join("split");
    let mut w0 = batch_cmd(
        &spec_path,
        &split,
        "2",
        &["--worker", "0", "--workers", "2"],
    )
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    let w1 = batch_cmd(&spec_path, &split, "2", &["--workers", "2"])
        .env("JOB_COMPLETION_INDEX", "1")
        .output()
        .unwrap();
    let e1 = ok(w1);
    assert!(e1.contains("worker 1 of 2: shards [1, 3]"), "{e1}");
    assert!(w0.wait().unwrap().success());
    assert_same_files(&want, &shards_of(&split), "two workers");

    // The fault hook aborts in the middle of shard 1 (one encoder thread: images in order).
    let faulted = tmp.path().join("faulted");
    let o = batch_cmd(&spec_path, &faulted, "1", &[])
        .env("VAPO_FAULT_AFTER_IMAGES", "3")
        .output()
        .unwrap();
    assert!(!o.status.success(), "the fault hook did not abort");
    assert!(faulted.join("manifests/shard-000000.json").is_file());
    assert!(!faulted.join("manifests/shard-000001.json").exists());
    assert!(!faulted.join("shard-000001.tar").exists());
    let e = ok(batch_cmd(&spec_path, &faulted, "2", &[]).output().unwrap());
    assert!(e.contains("1 complete shards skipped"), "{e}");
    assert_same_files(&want, &shards_of(&faulted), "resumed after the fault hook");

    // SIGKILL once the first shard is complete, then rerun.
    let killed = tmp.path().join("killed");
    let mut child = batch_cmd(&spec_path, &killed, "2", &[])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !killed.join("manifests/shard-000000.json").exists()
        && t0.elapsed() < std::time::Duration::from_secs(300)
    {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    let finished = killed.join("manifests/shard-000003.json").exists();
    eprintln!("killed: status {status}, all shards already complete: {finished}");
    ok(batch_cmd(&spec_path, &killed, "2", &[]).output().unwrap());
    assert_same_files(&want, &shards_of(&killed), "resumed after SIGKILL");
}

#[test]
fn bop_chunks_have_their_tar_resume_per_shard_and_refuse_another_spec() {
    let tmp = tempfile::tempdir().unwrap();
    let spec_path = tmp.path().join("bop.json");
    std::fs::write(&spec_path, spec("bop")).unwrap();
    let out = tmp.path().join("out");
    // Slurm array 1-4, task 3: worker index 2 of 4 -> shard 2 alone.
    let e = ok(batch_cmd(&spec_path, &out, "2", &["--workers", "4"])
        .env("SLURM_ARRAY_TASK_ID", "3")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .output()
        .unwrap());
    assert!(e.contains("worker 2 of 4: shards [2]"), "{e}");
    let chunks: Vec<String> = std::fs::read_dir(out.join("train_pbr"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(chunks, ["000002"]);
    // The rest, then the chunk tar against the chunk folder.
    let e = ok(batch_cmd(&spec_path, &out, "2", &["--shards", "0-3"])
        .output()
        .unwrap());
    assert!(e.contains("3 shards, 1 complete shards skipped"), "{e}");
    for n in 0..4u64 {
        let chunk = out.join(format!("train_pbr/{n:06}"));
        let tar = std::fs::read(out.join(format!("tars/train_pbr_{n:06}.tar"))).unwrap();
        let members = read_tar(&tar).unwrap();
        let files: Vec<(String, Vec<u8>)> = snapshot(&chunk)
            .into_iter()
            .map(|(p, b)| (format!("train_pbr/{n:06}/{}", p.display()), b))
            .collect();
        assert_eq!(members, files, "tar of chunk {n}");
        let manifest: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join(format!("manifests/shard-{n:06}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(
            manifest["files"].as_array().unwrap().len(),
            files.len() + 1,
            "manifest of chunk {n} lists every file and the tar"
        );
    }
    let want = shards_of(&out);
    // One changed byte: that shard alone is redone, and the bytes come back.
    let victim = out.join("train_pbr/000001/rgb/000000.jpg");
    let mut bytes = std::fs::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    std::fs::write(&victim, &bytes).unwrap();
    let e = ok(batch_cmd(&spec_path, &out, "2", &[]).output().unwrap());
    assert!(e.contains("1 shards, 3 complete shards skipped"), "{e}");
    assert_same_files(&want, &shards_of(&out), "after redoing a tampered shard");
    // Another spec in the same folder is refused, naming job.json; nothing changes.
    let other = tmp.path().join("other.json");
    std::fs::write(&other, spec("bop").replace("\"seed\": 11", "\"seed\": 12")).unwrap();
    let o = batch_cmd(&other, &out, "2", &[]).output().unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("job.json: the folder holds the output of another job spec"),
        "{e}"
    );
    assert_same_files(&want, &shards_of(&out), "after a refused spec");
    // Bad shard lists name the flag.
    let o = batch_cmd(&spec_path, &out, "2", &["--shards", "2-9"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("--shards: shard 9 does not exist; the job has 4 shards (0-3)"));
}
