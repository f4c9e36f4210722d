//! `serve` through the real binary on loopback: a job POSTed, polled to completion and downloaded equals
//! a `batch` run byte for byte (sha256 listed, Range requests); SIGKILL in the middle of a job and a
//! restart give the same bytes; bad requests get their 4xx with a JSON body naming the field and leave
//! nothing behind; tokens are required when configured and non-loopback binds are refused without them.

mod common;

use common::bin;
use common::http::request;
use common::server::{auth, get, start, wait_done, Server};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::Command;

/// 7 images in shards of 2 (4 shards), webdataset layout, 160x120.
const SPEC: &str = r#"{
  "objects": [{"builtin": "mug"}, {"builtin": "brick"}, {"builtin": "rock"}],
  "counts": {"images": 7, "views_per_scene": 3, "objects_per_scene": [2, 3]},
  "camera": {"fx": 200, "fy": 200, "cx": 80, "cy": 60, "width": 160, "height": 120},
  "scene": {"camera_distance": [400, 550]},
  "keypoints": {"n": 64, "k": 8},
  "output": {"chunk_size": 2, "layout": "webdataset"},
  "seed": 21
}"#;

/// Every shard downloaded, checked against its listed sha256, as (name, bytes).
fn download_all(s: &Server, id: &str) -> Vec<(String, Vec<u8>)> {
    let list = get(s, &format!("/v1/jobs/{id}/shards")).json();
    let mut out = Vec::new();
    for sh in list["shards"].as_array().unwrap() {
        let r = get(s, sh["url"].as_str().unwrap());
        assert_eq!(r.status, 200);
        assert_eq!(r.body.len() as u64, sh["size"].as_u64().unwrap());
        assert_eq!(
            format!("{:x}", Sha256::digest(&r.body)),
            sh["sha256"].as_str().unwrap()
        );
        out.push((sh["name"].as_str().unwrap().to_string(), r.body));
    }
    out
}

fn batch_reference(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let spec = dir.join("spec.json");
    std::fs::write(&spec, SPEC).unwrap();
    let out = dir.join("ref");
    let o = Command::new(bin())
        .args([
            "batch",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .env("RAYON_NUM_THREADS", "1")
        .env_remove("VAPO_FAULT_AFTER_IMAGES")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (0..4)
        .map(|n| {
            let name = format!("shard-{n:06}.tar");
            let bytes = std::fs::read(out.join(&name)).unwrap();
            (name, bytes)
        })
        .collect()
}

/// `GET /v1/jobs/{id}/files`: the shared files, each downloaded with its listed sha256 and equal to the
/// `batch` run's file (`job.json` aside: it records its own run); a Range slice; nothing outside them.
fn check_job_files(s: &Server, id: &str, reference: &Path, data: &Path) {
    let list = get(s, &format!("/v1/jobs/{id}/files")).json();
    let files = list["files"].as_array().unwrap();
    let paths: Vec<&str> = files.iter().map(|f| f["path"].as_str().unwrap()).collect();
    for want in [
        "camera.json",
        "job.json",
        "key_to_shard.json",
        "manifests/shard-000003.json",
        "models_kp/obj_000001.npz",
        "models_kp/obj_000003.json",
    ] {
        assert!(paths.contains(&want), "{want} not in {paths:?}");
    }
    for f in files {
        let (path, url) = (f["path"].as_str().unwrap(), f["url"].as_str().unwrap());
        assert_eq!(url, format!("/v1/jobs/{id}/files/{path}"));
        let r = get(s, url);
        assert_eq!(r.status, 200, "{path}");
        assert_eq!(r.body.len() as u64, f["size"].as_u64().unwrap(), "{path}");
        assert_eq!(
            format!("{:x}", Sha256::digest(&r.body)),
            f["sha256"].as_str().unwrap(),
            "{path}"
        );
        if path != "job.json" {
            assert_eq!(
                r.body,
                std::fs::read(reference.join(path)).unwrap(),
                "{path}"
            );
        }
    }
    let card = format!("/v1/jobs/{id}/files/models_kp/obj_000001.npz");
    let whole = get(s, &card).body;
    let mut h = auth().to_vec();
    h.push(("Range", "bytes=100-"));
    let r = request(&s.addr, "GET", &card, &h, b"");
    assert_eq!((r.status, &r.body[..]), (206, &whole[100..]));
    // Confined: the database, a chunk of the job, traversal (raw and encoded), another job's id.
    std::fs::write(data.join("jobs").join(id).join("secret.txt"), b"s").unwrap();
    for bad in [
        "../../vapo.sqlite",
        "..%2F..%2Fvapo.sqlite",
        "secret.txt",
        "models_kp/..%2F..%2F..%2Fvapo.sqlite",
        "%2Fetc%2Fpasswd",
        "manifests/.shard-000000.json.tmp-1",
    ] {
        let r = get(s, &format!("/v1/jobs/{id}/files/{bad}"));
        assert_eq!(r.status, 404, "{bad}");
        assert_eq!(r.json()["code"], "not_found", "{bad}");
    }
    assert_eq!(get(s, "/v1/jobs/j-none/files").status, 404);
    assert_eq!(get(s, "/v1/jobs/j-none/files/job.json").status, 404);
}

#[test]
fn a_posted_job_downloads_as_the_batch_bytes_and_survives_sigkill() {
    let tmp = tempfile::tempdir().unwrap();
    let want = batch_reference(tmp.path());
    let data = tmp.path().join("data");
    let s = start(&data, &[], &[]);
    assert_eq!(request(&s.addr, "GET", "/healthz", &[], b"").status, 200);
    let r = request(&s.addr, "POST", "/v1/jobs", &auth(), SPEC.as_bytes());
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    let job = r.json();
    let id = job["id"].as_str().unwrap().to_string();
    assert_eq!(
        r.header("location"),
        Some(format!("/v1/jobs/{id}").as_str())
    );
    assert_eq!(job["images_total"], 7);
    assert_eq!(job["shards_total"], 4);
    let done = wait_done(&s, &id);
    assert_eq!(done["images_done"], 7);
    assert!(done["adapter"].as_str().is_some());
    assert_eq!(download_all(&s, &id), want);
    // Range: a middle slice, a suffix, and an unsatisfiable one.
    let url = format!("/v1/jobs/{id}/shards/1");
    let full = &want[1].1;
    let mut h = auth().to_vec();
    h.push(("Range", "bytes=1000-1999"));
    let r = request(&s.addr, "GET", &url, &h, b"");
    assert_eq!(r.status, 206);
    assert_eq!(r.body, full[1000..2000]);
    assert_eq!(
        r.header("content-range").unwrap(),
        format!("bytes 1000-1999/{}", full.len())
    );
    h.pop();
    h.push(("Range", "bytes=-512"));
    assert_eq!(
        request(&s.addr, "GET", &url, &h, b"").body,
        full[full.len() - 512..]
    );
    h.pop();
    let far = format!("bytes={}-", full.len());
    h.push(("Range", &far));
    assert_eq!(request(&s.addr, "GET", &url, &h, b"").status, 416);
    // Metrics and the listing.
    let m = String::from_utf8(get(&s, "/metrics").body).unwrap();
    assert!(m.contains("vapo_jobs{state=\"done\"} 1"), "{m}");
    assert!(m.contains("vapo_images_rendered_total 7"), "{m}");
    let list = get(&s, "/v1/jobs?limit=10").json();
    assert_eq!(list["jobs"].as_array().unwrap().len(), 1);
    check_job_files(&s, &id, &tmp.path().join("ref"), &data);
    let doc = get(&s, "/openapi.json").json();
    assert_eq!(doc["openapi"], "3.1.0");
    assert!(doc["paths"]["/v1/jobs/{id}/files/{path}"]["get"].is_object());
    assert_eq!(
        doc["info"]["x-limits"]["max_images"], 1000,
        "this server's --max-images"
    );

    // SIGKILL in the middle of a second job, then a restart: the job completes with the same bytes.
    let r = request(&s.addr, "POST", "/v1/jobs", &auth(), SPEC.as_bytes());
    let id2 = r.json()["id"].as_str().unwrap().to_string();
    let t0 = std::time::Instant::now();
    loop {
        let j = get(&s, &format!("/v1/jobs/{id2}")).json();
        if j["shards_done"].as_u64().unwrap() >= 1 || j["state"] == "done" {
            break;
        }
        assert!(t0.elapsed().as_secs() < 600);
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let before = get(&s, &format!("/v1/jobs/{id2}")).json();
    drop(s); // SIGKILL
    eprintln!("killed with {} of 4 shards done", before["shards_done"]);
    let s = start(&data, &[], &[]);
    wait_done(&s, &id2);
    assert_eq!(download_all(&s, &id2), want);
    drop(s);

    // The fault hook aborts the server after 3 images of a third job; a restart completes it.
    let mut s = start(&data, &[], &[("VAPO_FAULT_AFTER_IMAGES", "3")]);
    let r = request(&s.addr, "POST", "/v1/jobs", &auth(), SPEC.as_bytes());
    let id3 = r.json()["id"].as_str().unwrap().to_string();
    let status = s.child.wait().unwrap();
    assert!(!status.success(), "the fault hook did not abort the server");
    let s = start(&data, &[], &[]);
    wait_done(&s, &id3);
    assert_eq!(download_all(&s, &id3), want);
}

#[test]
fn bad_requests_get_their_4xx_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("models");
    std::fs::create_dir_all(&root).unwrap();
    let outside = tmp.path().join("secret.ply");
    std::fs::write(&outside, b"ply\n").unwrap();
    std::os::unix::fs::symlink(&outside, root.join("link.ply")).unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[&root], &[]);
    let spec_with = |objects: &str| {
        SPEC.replace(
            r#"[{"builtin": "mug"}, {"builtin": "brick"}, {"builtin": "rock"}]"#,
            objects,
        )
    };
    let cases: Vec<(String, u16, &str)> = vec![
        ("{".into(), 422, "(spec)"),
        (
            SPEC.replace("\"seed\": 21", "\"seed\": 21, \"colour\": 1"),
            422,
            "",
        ),
        (
            SPEC.replace("\"chunk_size\": 2", "\"chunk_size\": 0"),
            422,
            "output.chunk_size",
        ),
        (
            SPEC.replace("\"images\": 7", "\"images\": 5000"),
            422,
            "counts.images",
        ),
        (
            spec_with(r#"[{"mesh": "../secret.ply", "obj_id": 1}]"#),
            403,
            "objects[0].mesh",
        ),
        (
            spec_with(&format!(
                r#"[{{"mesh": "{}", "obj_id": 1}}]"#,
                outside.display()
            )),
            403,
            "objects[0].mesh",
        ),
        (
            spec_with(r#"[{"mesh": "link.ply", "obj_id": 1}]"#),
            403,
            "objects[0].mesh",
        ),
        (" ".repeat(70_000), 413, "(body)"),
    ];
    for (body, status, field) in &cases {
        let r = request(&s.addr, "POST", "/v1/jobs", &auth(), body.as_bytes());
        assert_eq!(r.status, *status, "{}", String::from_utf8_lossy(&r.body));
        let j = r.json();
        assert!(j["error"].as_str().is_some_and(|e| !e.is_empty()));
        if !field.is_empty() {
            assert_eq!(j["field"], *field, "{j}");
        }
    }
    // Tokens: none, wrong, and the right one on a read.
    let no = request(&s.addr, "GET", "/v1/jobs", &[], b"");
    assert_eq!(no.status, 401);
    assert!(no.json()["error"]
        .as_str()
        .unwrap()
        .contains("bearer token"));
    let wrong = request(
        &s.addr,
        "GET",
        "/v1/jobs",
        &[("Authorization", "Bearer nope")],
        b"",
    );
    assert_eq!(wrong.status, 401);
    assert_eq!(get(&s, "/v1/jobs/j999").status, 404);
    assert_eq!(get(&s, "/v1/jobs?limit=0").status, 422);
    assert_eq!(get(&s, "/v1/jobs?limt=3").status, 422);
    // Nothing was queued or written.
    assert_eq!(
        get(&s, "/v1/jobs").json()["jobs"].as_array().unwrap().len(),
        0
    );
    assert_eq!(std::fs::read_dir(data.join("jobs")).unwrap().count(), 0);
    drop(s);
    // Without tokens a non-loopback bind is refused, saying why.
    let o = Command::new(bin())
        .args([
            "serve",
            "--data",
            data.to_str().unwrap(),
            "--addr",
            "0.0.0.0:0",
        ])
        .env_remove("VAPO_TOKENS")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("refusing to serve 0.0.0.0:0 without authentication"));
}

#[test]
fn uploaded_objects_are_content_addressed_checked_and_render() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[], &[]);
    let mesh = vapo_synth::objects::Builtin::Mug.mesh();
    let mut ply = Vec::new();
    vapo_synth::objects::ply::write_ply_binary(&mesh, &mut ply);
    let octet = [
        ("Authorization", "Bearer test-token-123"),
        ("Content-Type", "application/octet-stream"),
    ];
    let r = request(
        &s.addr,
        "POST",
        "/v1/objects?filename=mug.ply",
        &octet,
        &ply,
    );
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    let id = r.json()["id"].as_str().unwrap().to_string();
    let again = request(
        &s.addr,
        "POST",
        "/v1/objects?filename=mug.ply",
        &octet,
        &ply,
    );
    assert_eq!(
        (again.status, again.json()["id"].as_str().unwrap()),
        (200, id.as_str())
    );
    // A bundle: OBJ + MTL in a tar.
    let dir = tmp.path().join("bundle");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("tet.obj"),
        "mtllib tet.mtl\nv 0 0 0\nv 40 0 0\nv 0 40 0\nv 0 0 40\nusemtl red\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    std::fs::write(dir.join("tet.mtl"), "newmtl red\nKd 0.8 0.1 0.1\n").unwrap();
    let bundle = |names: &[&str]| {
        let mut tar = Vec::new();
        let paths: Vec<PathBuf> = names.iter().map(|n| dir.join(n)).collect();
        let members: Vec<(String, &Path)> = names
            .iter()
            .zip(&paths)
            .map(|(n, p)| (n.to_string(), p.as_path()))
            .collect();
        vapo_synth::util::tar::write_tar(&mut tar, members.iter().map(|(n, p)| (n, p))).unwrap();
        tar
    };
    let tar = bundle(&["tet.mtl", "tet.obj"]);
    let tar_h = [
        ("Authorization", "Bearer test-token-123"),
        ("Content-Type", "application/x-tar"),
    ];
    let b = request(&s.addr, "POST", "/v1/objects", &tar_h, &tar);
    assert_eq!(b.status, 201, "{}", String::from_utf8_lossy(&b.body));
    assert_eq!(b.json()["mesh"], "tet.obj");
    // The same files archived by GNU tar from the folder (`./` entries and prefixes): the same object.
    let gnu = Command::new("tar")
        .args(["-C", dir.to_str().unwrap(), "-cf", "-", "."])
        .output()
        .unwrap();
    assert!(gnu.status.success());
    let g = request(&s.addr, "POST", "/v1/objects", &tar_h, &gnu.stdout);
    assert_eq!(
        (g.status, g.json()["id"].clone()),
        (200, b.json()["id"].clone())
    );
    // Refused uploads leave nothing behind.
    let stored = || std::fs::read_dir(data.join("objects")).unwrap().count();
    let before = stored();
    let truncated = &ply[..ply.len() / 2];
    let bad = request(
        &s.addr,
        "POST",
        "/v1/objects?filename=mug2.ply",
        &octet,
        truncated,
    );
    assert_eq!(bad.status, 422);
    assert_eq!(bad.json()["field"], "mug2.ply");
    let trav = request(
        &s.addr,
        "POST",
        "/v1/objects?filename=../x.ply",
        &octet,
        &ply,
    );
    assert_eq!(
        (trav.status, trav.json()["field"].as_str().unwrap()),
        (422, "../x.ply")
    );
    let none = request(&s.addr, "POST", "/v1/objects", &octet, &ply);
    assert_eq!(
        (none.status, none.json()["field"].as_str().unwrap()),
        (422, "filename")
    );
    let big = vec![0u8; 4_100_000];
    let r = request(
        &s.addr,
        "POST",
        "/v1/objects?filename=big.ply",
        &octet,
        &big,
    );
    assert_eq!(r.status, 413, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(stored(), before);
    // A job using the uploaded objects, and one naming an unknown object.
    let spec = SPEC
        .replace(
            r#"[{"builtin": "mug"}, {"builtin": "brick"}, {"builtin": "rock"}]"#,
            &format!(
                r#"[{{"object": "{id}", "obj_id": 1}}, {{"builtin": "brick"}}],
  "distractors": [{{"object": "{}", "obj_id": 9}}]"#,
                b.json()["id"].as_str().unwrap()
            ),
        )
        .replace(
            r#""objects_per_scene": [2, 3]"#,
            r#""objects_per_scene": [2, 3], "distractors_per_scene": [1, 1]"#,
        );
    let r = request(&s.addr, "POST", "/v1/jobs", &auth(), spec.as_bytes());
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    let done = wait_done(&s, r.json()["id"].as_str().unwrap());
    assert_eq!(done["images_done"], 7);
    // A bundle with model info: its symmetry reaches the job's models_info.json; bad info is refused.
    std::fs::write(dir.join("mug.ply"), &ply).unwrap();
    let info = r#"{"1": {"diameter": 150.0, "min_x": -60, "min_y": -60, "min_z": 0, "size_x": 120, "size_y": 120, "size_z": 100, "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}}"#;
    std::fs::write(dir.join("models_info.json"), info).unwrap();
    let with_info = request(
        &s.addr,
        "POST",
        "/v1/objects",
        &tar_h,
        &bundle(&["models_info.json", "mug.ply"]),
    );
    assert_eq!(
        with_info.status,
        201,
        "{}",
        String::from_utf8_lossy(&with_info.body)
    );
    let info_id = with_info.json()["id"].as_str().unwrap().to_string();
    let sym_spec = SPEC.replace(
        r#"[{"builtin": "mug"}, {"builtin": "brick"}, {"builtin": "rock"}]"#,
        &format!(r#"[{{"object": "{info_id}", "obj_id": 1}}, {{"builtin": "brick"}}]"#),
    );
    let r = request(&s.addr, "POST", "/v1/jobs", &auth(), sym_spec.as_bytes());
    let sym_job = r.json()["id"].as_str().unwrap().to_string();
    wait_done(&s, &sym_job);
    let written: serde_json::Value = serde_json::from_slice(
        &std::fs::read(
            data.join("jobs")
                .join(&sym_job)
                .join("models/models_info.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(written["1"]["diameter"], 150.0);
    assert!(
        written["1"]["symmetries_continuous"].is_array(),
        "{written}"
    );
    std::fs::write(dir.join("models_info.json"), "{\"1\": {\"diameter\": -1}}").unwrap();
    let bad_info = request(
        &s.addr,
        "POST",
        "/v1/objects",
        &tar_h,
        &bundle(&["models_info.json", "mug.ply"]),
    );
    assert_eq!(
        (bad_info.status, bad_info.json()["field"].as_str().unwrap()),
        (422, "models_info.json")
    );
    let unknown = spec.replace(&id, "o0000000000000000");
    let r = request(&s.addr, "POST", "/v1/jobs", &auth(), unknown.as_bytes());
    assert_eq!(
        (r.status, r.json()["field"].as_str().unwrap()),
        (404, "objects[0].object")
    );
}

#[test]
fn visibility_reports_run_from_the_model_roots_in_three_formats() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("root");
    let models = root.join("models");
    std::fs::create_dir_all(&models).unwrap();
    for (id, b) in [
        (1, vapo_synth::objects::Builtin::Mug),
        (2, vapo_synth::objects::Builtin::Brick),
    ] {
        let mut ply = Vec::new();
        vapo_synth::objects::ply::write_ply_binary(&b.mesh(), &mut ply);
        std::fs::write(models.join(format!("obj_{id:06}.ply")), ply).unwrap();
    }
    let data = tmp.path().join("data");
    let s = start(&data, &[&root], &[]);
    let body = br#"{"models": "models", "views": 4, "n": 64, "k": 8}"#;
    // Computed off the request path: 202 with a Location, polled until done.
    let r = request(&s.addr, "POST", "/v1/reports/visibility", &auth(), body);
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let id = r.json()["id"].as_str().unwrap().to_string();
    assert_eq!(
        r.header("location"),
        Some(format!("/v1/reports/{id}").as_str())
    );
    let t0 = std::time::Instant::now();
    loop {
        let g = get(&s, &format!("/v1/reports/{id}"));
        match g.status {
            200 => break,
            202 => assert_eq!(g.json()["state"], "running"),
            other => panic!("report: {other} {}", String::from_utf8_lossy(&g.body)),
        }
        assert!(t0.elapsed().as_secs() < 300, "the report did not finish");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let again = request(&s.addr, "POST", "/v1/reports/visibility", &auth(), body);
    assert_eq!(
        (again.status, again.json()["state"].as_str()),
        (200, Some("done"))
    );
    let j = get(&s, &format!("/v1/reports/{id}?format=json"));
    assert_eq!(j.header("content-type"), Some("application/json"));
    let report = j.json();
    assert_eq!(report["objects"].as_array().unwrap().len(), 2, "{report}");
    let md = get(&s, &format!("/v1/reports/{id}?format=md"));
    assert!(String::from_utf8_lossy(&md.body).contains('|'));
    let svg = get(&s, &format!("/v1/reports/{id}?format=svg"));
    assert_eq!(svg.header("content-type"), Some("image/svg+xml"));
    assert!(String::from_utf8_lossy(&svg.body).contains("<svg"));
    // Bad requests.
    let bad = |b: &[u8]| request(&s.addr, "POST", "/v1/reports/visibility", &auth(), b);
    let r = bad(br#"{"models": "../root/models"}"#);
    assert_eq!(
        (r.status, r.json()["field"].as_str().unwrap()),
        (403, "models")
    );
    let r = bad(br#"{"models": "models", "views": 0}"#);
    assert_eq!(
        (r.status, r.json()["field"].as_str().unwrap()),
        (422, "views")
    );
    let r = bad(br#"{"models": "models", "colour": 1}"#);
    assert_eq!(r.status, 422);
    assert_eq!(get(&s, "/v1/reports/r0000000000000000").status, 404);
    assert_eq!(get(&s, &format!("/v1/reports/{id}?format=pdf")).status, 422);
}

#[test]
fn cancelled_jobs_stop_and_queued_ones_never_start() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[], &[]);
    let long = SPEC.replace("\"images\": 7", "\"images\": 400");
    let a = request(&s.addr, "POST", "/v1/jobs", &auth(), long.as_bytes()).json();
    let b = request(&s.addr, "POST", "/v1/jobs", &auth(), SPEC.as_bytes()).json();
    let (a, b) = (a["id"].as_str().unwrap(), b["id"].as_str().unwrap());
    // b waits behind a: cancel it while queued.
    let r = request(&s.addr, "DELETE", &format!("/v1/jobs/{b}"), &auth(), b"");
    assert_eq!(
        (r.status, r.json()["state"].as_str().unwrap()),
        (200, "cancelled")
    );
    // a: cancel once it has a complete shard; it stops well before its 200 shards.
    let t0 = std::time::Instant::now();
    while get(&s, &format!("/v1/jobs/{a}")).json()["shards_done"]
        .as_u64()
        .unwrap()
        < 1
    {
        assert!(t0.elapsed().as_secs() < 300);
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let r = request(&s.addr, "DELETE", &format!("/v1/jobs/{a}"), &auth(), b"");
    assert_eq!(r.json()["state"], "cancelled");
    std::thread::sleep(std::time::Duration::from_secs(2));
    let ja = get(&s, &format!("/v1/jobs/{a}")).json();
    assert_eq!(ja["state"], "cancelled");
    let done_then = ja["shards_done"].as_u64().unwrap();
    std::thread::sleep(std::time::Duration::from_secs(1));
    let ja = get(&s, &format!("/v1/jobs/{a}")).json();
    assert_eq!(
        ja["shards_done"].as_u64().unwrap(),
        done_then,
        "the cancelled job kept rendering"
    );
    assert!(done_then < 200);
    // Its complete shards stay downloadable; the queued job never ran.
    assert_eq!(
        get(&s, &format!("/v1/jobs/{a}/shards")).json()["shards"]
            .as_array()
            .unwrap()
            .len() as u64,
        done_then
    );
    let jb = get(&s, &format!("/v1/jobs/{b}")).json();
    assert_eq!(
        (
            jb["state"].as_str().unwrap(),
            jb["shards_done"].as_u64().unwrap()
        ),
        ("cancelled", 0)
    );
    assert!(!data.join("jobs").join(b).exists());
}

#[test]
fn reconstruction_sets_render_from_the_model_roots_and_as_uploads() {
    use vapo_synth::commands::recon_fixture::{write_recon_fixture, FixtureFrame};
    let tmp = tempfile::tempdir().unwrap();
    let roots = tmp.path().join("roots");
    let set_dir = roots.join("mugset");
    std::fs::create_dir_all(&set_dir).unwrap();
    let mug = vapo_synth::objects::Builtin::Mug.mesh();
    write_recon_fixture(&mug, &set_dir, 4, 0.05, FixtureFrame::Wonder3d, 0).unwrap();
    // A set whose manifest names a mesh outside its folder.
    let evil = roots.join("evil");
    std::fs::create_dir_all(&evil).unwrap();
    std::fs::write(
        evil.join("set.json"),
        r#"{"preset": "wonder3d", "diameter": 100, "views": [{"mesh": "../mugset/view_0.ply", "cam_R_m2c": [1,0,0,0,1,0,0,0,1]}]}"#,
    )
    .unwrap();
    let data = tmp.path().join("data");
    let s = start(&data, &[&roots], &[]);
    let spec = |object: &str| {
        format!(
            r#"{{"objects": [{object}], "counts": {{"images": 2, "views_per_scene": 2, "objects_per_scene": [1, 1]}},
               "camera": {{"fx": 200, "fy": 200, "cx": 80, "cy": 60, "width": 160, "height": 120}},
               "keypoints": {{"n": 64, "k": 8}}, "output": {{"layout": "webdataset"}}, "seed": 3}}"#
        )
    };
    let recon_views = |files: &[(String, Vec<u8>)]| -> Vec<serde_json::Value> {
        let members = vapo_synth::util::tar::read_tar(&files[0].1).unwrap();
        members
            .iter()
            .filter(|(n, _)| n.ends_with(".recon_view.json"))
            .map(|(_, b)| serde_json::from_slice(b).unwrap())
            .collect()
    };
    // From the model roots.
    let r = request(
        &s.addr,
        "POST",
        "/v1/jobs",
        &auth(),
        spec(r#"{"recon": "mugset/set.json", "obj_id": 1}"#).as_bytes(),
    );
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    let id = r.json()["id"].as_str().unwrap().to_string();
    wait_done(&s, &id);
    let from_roots = download_all(&s, &id);
    let views = recon_views(&from_roots);
    assert_eq!(views.len(), 2);
    assert!(views
        .iter()
        .all(|v| v[0]["obj_id"] == 1 && v[0]["view"].is_u64()));
    // A manifest pointing outside its folder is refused before anything runs.
    let r = request(
        &s.addr,
        "POST",
        "/v1/jobs",
        &auth(),
        spec(r#"{"recon": "evil/set.json", "obj_id": 1}"#).as_bytes(),
    );
    assert_eq!(r.status, 403, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.json()["field"], "objects[0].recon");
    // Uploaded as a bundle (manifest as recon_set.json + its meshes): the same dataset.
    std::fs::rename(set_dir.join("set.json"), set_dir.join("recon_set.json")).unwrap();
    let names = [
        "recon_set.json",
        "view_0.ply",
        "view_1.ply",
        "view_2.ply",
        "view_3.ply",
    ];
    let paths: Vec<PathBuf> = names.iter().map(|n| set_dir.join(n)).collect();
    let members: Vec<(String, &Path)> = names
        .iter()
        .zip(&paths)
        .map(|(n, p)| (n.to_string(), p.as_path()))
        .collect();
    let mut tar = Vec::new();
    vapo_synth::util::tar::write_tar(&mut tar, members.iter().map(|(n, p)| (n, p))).unwrap();
    let tar_h = [
        ("Authorization", "Bearer test-token-123"),
        ("Content-Type", "application/x-tar"),
    ];
    let up = request(&s.addr, "POST", "/v1/objects", &tar_h, &tar);
    assert_eq!(up.status, 201, "{}", String::from_utf8_lossy(&up.body));
    assert_eq!(up.json()["mesh"], "recon_set.json");
    let obj = up.json()["id"].as_str().unwrap().to_string();
    let r = request(
        &s.addr,
        "POST",
        "/v1/jobs",
        &auth(),
        spec(&format!(r#"{{"object": "{obj}", "obj_id": 1}}"#)).as_bytes(),
    );
    assert_eq!(r.status, 201, "{}", String::from_utf8_lossy(&r.body));
    let id = r.json()["id"].as_str().unwrap().to_string();
    wait_done(&s, &id);
    let uploaded = download_all(&s, &id);
    assert_eq!(recon_views(&uploaded), views);
    // A bundle whose manifest names a mesh it does not hold is refused, naming the manifest.
    let mut short = Vec::new();
    vapo_synth::util::tar::write_tar(&mut short, members[..3].iter().map(|(n, p)| (n, p))).unwrap();
    let bad = request(&s.addr, "POST", "/v1/objects", &tar_h, &short);
    assert_eq!(bad.status, 422, "{}", String::from_utf8_lossy(&bad.body));
    assert_eq!(bad.json()["field"], "recon_set.json");
}
