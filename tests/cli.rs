//! The real binary on temporary folders: `fixture`, `prepare`, `label`, and bad datasets.

mod common;

use common::bin;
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

/// All files under `dir`, relative, with their bytes.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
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
